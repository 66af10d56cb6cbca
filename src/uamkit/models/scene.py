"""The scene types every layer shares: an object model placed in the world, a static obstacle,
and a world description (what the planner plans around and the simulator builds).

An object's links are named ``<object>__<link>`` wherever objects and the robot share one model
(a chain, the simulated world): :func:`object_link`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import pinocchio as pin

from uamkit.errors import ModelError, renamed, unknown_name
from uamkit.models.affordances import NONE, Affordances
from uamkit.models.tree import Geometry, KinematicTree

SEP = "__"


def object_link(obj: str, link: str) -> str:
    """Name of an object's link inside a shared model (``<object>__<link>``)."""
    return f"{obj}{SEP}{link}"


@dataclass(frozen=True, eq=False)
class Obstacle:
    """A static shape in the world."""

    name: str
    geometry: Geometry
    X_W: pin.SE3 = field(default_factory=pin.SE3.Identity)


@dataclass(frozen=True, eq=False)
class SceneObject:
    """An object model placed in the world with its joint values (rad / m).

    ``movable``: a free object the gripper can carry (a toy, a bulb); otherwise its root is
    fixed to the world and only its joints move. ``source`` says where the model came from (a
    built-in model's name or a URDF path); ``affordances``, how it may be grasped and where
    things may be put on it (:mod:`uamkit.models.affordances`)."""

    name: str
    tree: KinematicTree
    X_W_root: pin.SE3
    q: dict[str, float] = field(default_factory=dict)
    movable: bool = False
    source: str = ""
    affordances: Affordances = NONE
    notes: tuple[str, ...] = ()  # what loading it filled in (masses from shapes, say)

    def __post_init__(self) -> None:
        known = {j.name for j in self.tree.moving_joints}
        for k in self.q:
            if k not in known:
                raise ModelError(unknown_name("joint", k, self.name, sorted(known)))

    def link_poses(self) -> dict[str, pin.SE3]:
        """World pose of every link at the current joint values."""
        return self.tree.link_poses(self.q, self.X_W_root)

    def static_obstacles(self, skip: Sequence[str] = ()) -> list[Obstacle]:
        """Every collision shape of the object, as world-fixed obstacles (links in ``skip`` left out)."""
        poses = self.link_poses()
        out = []
        for link in self.tree.links:
            if link.name in skip:
                continue
            for k, g in enumerate(link.collisions):
                out.append(
                    Obstacle(f"{object_link(self.name, link.name)}_{k}", g, poses[link.name])
                )
        return out


@dataclass(frozen=True, eq=False)
class SceneSpec:
    """The scene: what is in the world besides the robot, object models and static obstacles
    (``WorldSpec`` before 0.2; the simulated world built from it is
    :class:`uamkit.sim.world.SimWorld`, the disturbances it is flown in are
    :class:`uamkit.sim.config.SimConfig`'s presets)."""

    objects: tuple[SceneObject, ...] = ()
    obstacles: tuple[Obstacle, ...] = ()
    name: str = "world"

    def object(self, name: str) -> SceneObject:
        """The object called ``name``."""
        for o in self.objects:
            if o.name == name:
                return o
        raise ModelError(unknown_name("object", name, self.name, [o.name for o in self.objects]))


def __getattr__(name: str) -> Any:
    if name == "WorldSpec":  # the name before 0.2
        return renamed(f"{__name__}.WorldSpec", f"{__name__}.SceneSpec", SceneSpec)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
