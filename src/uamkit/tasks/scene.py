"""The scene state that carries over from step to step.

Held objects move with the gripper, articulated joints keep their new values, released objects
stay where they were left, and each step starts exactly where the previous one ended.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from uamkit.models.params import GRIPPER_JOINT
from uamkit.models.platform import PlatformModel
from uamkit.models.scene import Obstacle, SceneObject
from uamkit.tasks.steps import TaskSpec
from uamkit.vkc.chain import Grasp, Held, Rider


@dataclass(frozen=True, eq=False)
class Scene:
    """Robot state (virtual base + q_M), objects, obstacles and what the gripper holds."""

    joint_names: tuple[str, ...]  # the robot's planning joints: virtual base, then q_M
    q: np.ndarray
    objects: dict[str, SceneObject]
    movable: frozenset[str]
    obstacles: tuple[Obstacle, ...]
    grasp: Grasp | None = None  # an articulated object held at a link
    held: Held | None = None  # a free object carried
    supports: dict[str, tuple[str, str, pin.SE3]] = dataclasses.field(default_factory=dict)
    # object -> (supporting object, its link, X_link_root): released objects ride along

    def riders(self) -> list[Rider]:
        """Objects resting on the grasped object (they move with its joints)."""
        if self.grasp is None:
            return []
        name = self.grasp.obj.name
        return [
            Rider(self.objects[o], link, X)
            for o, (s, link, X) in self.supports.items()
            if s == name
        ]

    def after_articulation(self) -> Scene:
        """Riders moved to where their supporting links now are."""
        scene = self
        for o, (s, link, X) in self.supports.items():
            X_W_link = self.objects[s].link_poses()[link]
            scene = scene.with_object(dataclasses.replace(self.objects[o], X_W_root=X_W_link * X))
        return scene

    @property
    def holding(self) -> str | None:
        """Name of whatever the gripper holds, if anything."""
        if self.grasp is not None:
            return self.grasp.obj.name
        if self.held is not None:
            return self.held.obj.name
        return None

    def static_objects(self) -> list[SceneObject]:
        """Objects that do not move in the next motion (riders of the grasped object move)."""
        busy = {self.holding}
        if self.grasp is not None:
            moving = {
                j.child for j in self.grasp.obj.tree.path_from_root(self.grasp.link) if j.is_moving
            }
            below = (
                set().union(*(self.grasp.obj.tree.subtree_links(l) for l in moving))
                if moving
                else set()
            )
            busy |= {
                o
                for o, (s, link, _) in self.supports.items()
                if s == self.grasp.obj.name and link in below
            }
        return [o for n, o in self.objects.items() if n not in busy]

    def with_object(self, obj: SceneObject) -> Scene:
        """The scene with ``obj`` replaced (by name)."""
        return dataclasses.replace(self, objects={**self.objects, obj.name: obj})

    def value(self, joint: str) -> float:
        """Current value of a robot joint."""
        return float(self.q[self.joint_names.index(joint)])


def initial_scene(task: TaskSpec, platform: PlatformModel) -> Scene:
    """The scene before the first step (start state validated by the runner)."""
    names = platform.robot_joint_names
    q = np.zeros(len(names))
    q[names.index(GRIPPER_JOINT)] = platform.neutral_arm()[-1]  # half open
    for k, v in task.start.items():
        if k in names:
            q[names.index(k)] = v
    objects = {o.name: o for o in task.objects}
    movable = frozenset(o.name for o in task.objects if o.movable)
    return Scene(names, q, objects, movable, tuple(task.obstacles))


def released(scene: Scene, X_W_tcp: pin.SE3, on: tuple[str, str] | None = None) -> Scene:
    """The scene after opening the gripper at TCP pose ``X_W_tcp``: a carried object stays
    where it is (resting on ``on`` = (object, link) if given, and then moving with it), an
    articulated object keeps its joint values."""
    if scene.held is not None:
        obj = scene.held.obj
        placed = dataclasses.replace(obj, X_W_root=X_W_tcp * scene.held.X_tcp_root)
        supports = {k: v for k, v in scene.supports.items() if k != obj.name}
        if on is not None:
            X_W_link = scene.objects[on[0]].link_poses()[on[1]]
            supports[obj.name] = (on[0], on[1], X_W_link.actInv(placed.X_W_root))
        return dataclasses.replace(scene.with_object(placed), held=None, supports=supports)
    return dataclasses.replace(scene, grasp=None)
