"""What every action shares: building the step's VKC from the scene, planning one motion
segment, and the results."""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from uamkit.errors import PlanningError
from uamkit.models.platform import TCP_FRAME, PlatformModel
from uamkit.planning.collision import CollisionModel
from uamkit.planning.goals import Goal
from uamkit.planning.problem import PlannerOptions, TrajOptProblem
from uamkit.planning.result import PlanResult
from uamkit.planning.solver import plan
from uamkit.tasks.scene import Scene
from uamkit.vkc.chain import VirtualKinematicChain, build_vkc, object_link

NEAR_CONTACT_MARGIN_M = (
    1e-3  # pairs closer than the safety distance at a step's start keep this much
)


@dataclass(frozen=True)
class ActionContext:
    """Everything an action needs besides the scene and its step."""

    platform: PlatformModel
    options: PlannerOptions


@dataclass(frozen=True, eq=False)
class Segment:
    """One planned motion of a step, with what the gripper held during it."""

    name: str
    joint_names: tuple[str, ...]
    waypoints: np.ndarray  # (T, n)
    result: PlanResult
    attachment: dict[str, object] = field(default_factory=dict)
    problem: TrajOptProblem | None = None  # the chain and per-pair safety, for re-checks

    @property
    def robot_waypoints(self) -> np.ndarray:
        """The robot's 10 planning joints (virtual base + q_M) of every waypoint."""
        return self.waypoints[:, :10]


@dataclass(frozen=True, eq=False)
class StepOutcome:
    """What an action returns: its motion segments and the scene after it."""

    segments: tuple[Segment, ...]
    scene: Scene
    events: tuple[str, ...] = ()  # e.g. "gripper closed on cabinet/handle_grasp"


def step_vkc(
    ctx: ActionContext, scene: Scene, *, touch: Sequence[tuple[str, str]] = (), name: str = "step"
) -> VirtualKinematicChain:
    """The chain of the scene as it is: holding what it holds, everything else static."""
    return build_vkc(
        ctx.platform,
        grasp=scene.grasp,
        held=scene.held,
        objects=scene.static_objects(),
        obstacles=scene.obstacles,
        touch=touch,
        riders=scene.riders(),
        name=name,
    )


def start_state(vkc: VirtualKinematicChain, scene: Scene) -> np.ndarray:
    """The chain's state at the scene: the robot's joints, and a grasped object's joint values."""
    q = vkc.state(dict(zip(scene.joint_names, scene.q, strict=True)))
    if scene.grasp is not None:
        obj = scene.grasp.obj
        for j in vkc.joint_names[len(scene.joint_names) :]:
            q[vkc.index(j)] = obj.q.get(j.removeprefix(obj.name + "__"), 0.0)
    return q


def near_contact_safety(
    vkc: VirtualKinematicChain,
    q: np.ndarray,
    safety: float,
    extra: dict[frozenset[str], float] | None = None,
) -> dict[frozenset[str], float]:
    """Per-pair safety distances: pairs that start closer than ``safety`` (a step that starts
    where the last one ended, next to a handle or a shelf) keep their starting distance less a
    millimetre, never less than zero. Raises if the start penetrates."""
    out = dict(extra or {})
    col = CollisionModel(vkc, safety, out)
    data = vkc.model.createData()
    pin.forwardKinematics(vkc.model, data, q)
    col.update(data)
    for pd in col.near(0.0):
        a, b = col.pair_links[pd.pair]
        if pd.distance < -1e-4:
            raise PlanningError(
                f"the step starts in collision: {a} / {b} penetrate by {-pd.distance * 1000:.1f} mm"
            )
        key = frozenset((a, b))
        out[key] = min(out.get(key, safety), max(0.0, pd.distance - NEAR_CONTACT_MARGIN_M))
    return out


def plan_segment(
    ctx: ActionContext,
    scene: Scene,
    goals: Sequence[Goal],
    *,
    name: str,
    touch: Sequence[tuple[str, str]] = (),
    pair_safety: dict[frozenset[str], float] | None = None,
) -> tuple[Segment, Scene]:
    """Plan one motion from the scene to ``goals``; the scene after it (robot moved, grasped
    object's joints at their new values)."""
    vkc = step_vkc(ctx, scene, touch=touch, name=name)
    q0 = start_state(vkc, scene)
    safety = near_contact_safety(vkc, q0, ctx.options.safety_distance_m, pair_safety)
    problem = TrajOptProblem(
        vkc, q0, tuple(goals), ctx.options, fixed_joints=("gripper",), pair_safety=safety, name=name
    )
    result = plan(problem)
    X = result.trajectory
    n_robot = len(scene.joint_names)
    after = dataclasses.replace(scene, q=X[-1, :n_robot].copy())
    attachment: dict[str, object] = {}
    if scene.grasp is not None:
        obj = scene.grasp.obj
        values = dict(obj.q)
        for j in vkc.joint_names[n_robot:]:
            values[j.removeprefix(obj.name + "__")] = float(X[-1, vkc.index(j)])
        moved = dataclasses.replace(obj, q=values)
        after = dataclasses.replace(
            after.with_object(moved), grasp=dataclasses.replace(scene.grasp, obj=moved)
        )
        after = after.after_articulation()
        attachment = {
            "kind": "articulated",
            "object": obj.name,
            "link": scene.grasp.link,
            "X_tcp_link": scene.grasp.X_tcp_link.homogeneous.tolist(),
        }
    elif scene.held is not None:
        attachment = {
            "kind": "carried",
            "object": scene.held.obj.name,
            "X_tcp_root": scene.held.X_tcp_root.homogeneous.tolist(),
        }
    return Segment(name, vkc.joint_names, X, result, attachment, problem), after


@functools.lru_cache(maxsize=8)
def _bare_chain(platform: PlatformModel) -> VirtualKinematicChain:
    return build_vkc(platform)


def tcp_pose(ctx: ActionContext, scene: Scene) -> pin.SE3:
    """World pose of the TCP in the scene."""
    vkc = _bare_chain(ctx.platform)
    return vkc.frame_pose(vkc.state(dict(zip(scene.joint_names, scene.q, strict=True))), TCP_FRAME)


def held_frame(scene: Scene, link: str) -> str:
    """Chain frame name of a link of the carried object."""
    assert scene.held is not None
    return object_link(scene.held.obj.name, link)
