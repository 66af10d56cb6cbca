"""What every action shares: building the step's VKC from the scene, planning one motion
segment, and the results."""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from uamkit.errors import Failure, PlanningError, ScenarioError
from uamkit.models.platform import TCP_FRAME, VIRTUAL_BASE_JOINTS, PlatformModel
from uamkit.models.scene import object_link
from uamkit.plan import (
    ArticulatedAttachment,
    Attachment,
    CarriedAttachment,
    GripperEvent,
    SegmentStats,
)
from uamkit.plan import Segment as PlanSegment
from uamkit.planning.collision import CollisionModel
from uamkit.planning.goals import Goal
from uamkit.planning.margins import widen_plan
from uamkit.planning.problem import PlannerOptions, TrajOptProblem
from uamkit.planning.result import PlanResult
from uamkit.planning.solver import plan
from uamkit.tasks.scene import Scene
from uamkit.trajectory import time_path
from uamkit.vkc.chain import VirtualKinematicChain, build_vkc, touch_neighbour_pairs

NEAR_CONTACT_MARGIN_M = (
    1e-3  # pairs closer than the safety distance at a step's start keep this much
)
# the gripper's links keep this from the rest of the rigid body whose handle (or body) they
# are about to close on or have just let go (the door behind its handle): they must come near
# it to grasp, so less than the safety distance elsewhere (the handle itself may be touched)
GRASP_NEIGHBOUR_SAFETY_M = 0.01


@dataclass(frozen=True)
class ActionContext:
    """Everything an action needs besides the scene and its step."""

    platform: PlatformModel
    options: PlannerOptions
    # segment name -> end states its motion must not end at again (a later step failed from
    # there; the sequence planner backtracks, see uamkit.tasks.runner)
    avoid: Mapping[str, tuple[np.ndarray, ...]] = field(default_factory=dict)
    # which of the step's ways to do it (a grasp's: 0 as given, 1 turned half a turn)
    way: int = 0
    # whether a motion that fails may use the reach search (the planner's third round, a
    # retreat turned where straight back is out of reach): the sequence planner asks for it
    # only after its other cures, so that what plans without it plans the same
    reach: bool = False
    # asked where the step's goal motion finds no goal state clear of obstacles: an error
    # saying the step's goal is out of reach however the steps before are done, or None (the
    # sequence planner's, :mod:`uamkit.tasks.reach`)
    unreachable: Callable[[], PlanningError | None] | None = None
    # a grasp: close at this TCP pose (world) rather than anywhere in the grasp region: the
    # hold the next step's goal state needs (the sequence planner's, :mod:`uamkit.tasks.reach`)
    hold: pin.SE3 | None = None


@dataclass(frozen=True, eq=False)
class PlannedSegment:
    """One planned motion of a step: what the plan contract gets (:meth:`contract`) and, for
    re-checks, the problem it solved and the planner's result."""

    name: str
    joint_names: tuple[str, ...]
    waypoints: np.ndarray  # (T, n)
    result: PlanResult
    problem: TrajOptProblem
    n_robot: int  # the robot's planning joints are the first n_robot columns
    attachment: Attachment | None = None
    events: tuple[GripperEvent, ...] = ()
    targets: dict[tuple[str, str], float] = field(default_factory=dict)  # see plan.Segment

    @property
    def robot_waypoints(self) -> np.ndarray:
        """The robot's planning joints (virtual base + q_M) of every waypoint."""
        return self.waypoints[:, : self.n_robot]

    def with_events(self, *events: GripperEvent) -> PlannedSegment:
        """The segment with ``events`` added."""
        return dataclasses.replace(self, events=self.events + events)

    def contract(self) -> PlanSegment:
        """The segment as the plan contract has it, timed as the flown reference will be."""
        n = self.n_robot
        times = time_path(self.waypoints[:, :n], self.joint_names[:n]).waypoint_times(
            len(self.waypoints)
        )
        r = self.result
        stats = SegmentStats(r.iterations, r.min_clearance_m, r.max_violation, r.round.value)
        return PlanSegment(
            self.name,
            self.joint_names,
            self.waypoints,
            times,
            self.attachment,
            self.events,
            stats,
            dict(self.targets),
        )


@dataclass(frozen=True, eq=False)
class StepOutcome:
    """What an action returns: its motion segments, the scene after it, what happened in
    words, and gripper events that no segment of the step could carry (a release without a
    retreat: the task planner puts them at the end of the motion before)."""

    segments: tuple[PlannedSegment, ...]
    scene: Scene
    notes: tuple[str, ...] = ()  # e.g. "gripper closed on cabinet/handle_grasp"
    loose_events: tuple[GripperEvent, ...] = ()


def step_vkc(
    ctx: ActionContext, scene: Scene, *, touch: Sequence[tuple[str, str]] = (), name: str = "step"
) -> VirtualKinematicChain:
    """The chain of the scene as it is: holding what it holds, everything else static."""
    grasp = scene.grasp
    if grasp is not None:
        grasp = dataclasses.replace(grasp, riders=tuple(scene.riders()))
    return build_vkc(
        ctx.platform,
        grasp=grasp,
        held=scene.held,
        objects=scene.static_objects(),
        obstacles=scene.obstacles,
        touch=touch,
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


def away_from_gimbal_lock(vkc: VirtualKinematicChain, q: np.ndarray) -> np.ndarray:
    """``q`` with the virtual base's attitude written as the equivalent angles whose pitch is
    within +-pi/2: R_x(a) R_y(b) R_z(c) = R_x(a + pi) R_y(+-pi - b) R_z(c + pi). The angles are
    singular at a pitch of +-pi/2 (roll and yaw turn about the same axis there); a segment that
    starts beyond it (a previous one turned the body past 90 degrees about its pitch axis)
    and has to come back upright would otherwise cross the singularity, where the optimizer's
    linearization loses a direction and the tilt stalls at 90 degrees. The rotation, and so
    the pose, is the same; the segments' reference and control work on rotations."""
    names = VIRTUAL_BASE_JOINTS[3:]
    if not all(n in vkc.joint_names for n in names):
        return q
    i, j, k = (vkc.index(n) for n in names)
    a, b, c = q[i], q[j], q[k]
    if abs(b) <= math.pi / 2:
        return q
    out = q.copy()
    out[i] = a - math.pi if a > 0 else a + math.pi
    out[j] = (math.pi if b > 0 else -math.pi) - b
    out[k] = c - math.pi if c > 0 else c + math.pi
    return out


def near_contact_safety(
    vkc: VirtualKinematicChain,
    q: np.ndarray,
    safety: float,
    extra: dict[frozenset[str], float] | None = None,
    lenient: bool = False,
) -> dict[frozenset[str], float]:
    """Per-pair safety distances: pairs that start closer than ``safety`` (a step that starts
    where the last one ended, next to a handle or a shelf) keep their starting distance less a
    millimetre, never less than zero. Raises if the start penetrates (``lenient``: such a
    pair keeps no distance instead, for a problem whose start is no real one)."""
    out = dict(extra or {})
    col = CollisionModel(vkc, safety, out)
    data = vkc.model.createData()
    pin.forwardKinematics(vkc.model, data, q)
    col.update(data)
    for pd in col.near(0.0):
        a, b = col.pair_links[pd.pair]
        if pd.distance < -1e-4 and not lenient:
            raise PlanningError(
                f"the step starts in collision: {a} / {b} penetrate by {-pd.distance * 1000:.1f} mm",
                category=Failure.START_IN_COLLISION,
            )
        key = frozenset((a, b))
        out[key] = min(out.get(key, safety), max(0.0, pd.distance - NEAR_CONTACT_MARGIN_M))
    return out


def _grasp_neighbours(scene: Scene, touch: Sequence[tuple[str, str]]) -> list[frozenset[str]]:
    """The pairs (a gripper link, a shape rigid with what it may touch) that keep
    GRASP_NEIGHBOUR_SAFETY_M."""
    return [
        pair
        for obj_name, link in touch
        for pair in touch_neighbour_pairs(obj_name, scene.objects[obj_name].tree, link)
    ]


def segment_problem(
    ctx: ActionContext,
    scene: Scene,
    goals: Sequence[Goal],
    *,
    name: str,
    touch: Sequence[tuple[str, str]] = (),
    pair_safety: dict[frozenset[str], float] | None = None,
    goals_from_start: bool = False,
    lenient_start: bool = False,
) -> TrajOptProblem:
    """The planning problem of one motion from the scene to ``goals`` (see :func:`plan_segment`):
    the scene's chain, its start state, the safety distances of the pairs that start near and
    of the gripper by what it may ``touch``. ``lenient_start``: a start in collision is no
    error (a problem asked only about its goal, :mod:`uamkit.tasks.reach`)."""
    vkc = step_vkc(ctx, scene, touch=touch, name=name)
    q0 = away_from_gimbal_lock(vkc, start_state(vkc, scene))
    pair_safety = dict(pair_safety or {})
    for key in _grasp_neighbours(scene, touch):
        pair_safety[key] = min(pair_safety.get(key, math.inf), GRASP_NEIGHBOUR_SAFETY_M)
    safety = near_contact_safety(
        vkc, q0, ctx.options.safety_distance_m, pair_safety, lenient=lenient_start
    )
    return TrajOptProblem(
        vkc,
        q0,
        tuple(goals),
        ctx.options,
        fixed_joints=("gripper",),
        pair_safety=safety,
        name=name,
        avoid_goals=ctx.avoid.get(name, ()),
        goals_from_start=goals_from_start,
    )


def plan_segment(
    ctx: ActionContext,
    scene: Scene,
    goals: Sequence[Goal],
    *,
    name: str,
    touch: Sequence[tuple[str, str]] = (),
    pair_safety: dict[frozenset[str], float] | None = None,
    goals_from_start: bool = False,
    step_goal: bool = False,
) -> tuple[PlannedSegment, Scene]:
    """Plan one motion from the scene to ``goals``; the scene after it (robot moved, grasped
    object's joints at their new values). ``goals_from_start``: the goals were made from where
    the robot is (see :attr:`TrajOptProblem.goals_from_start`). ``step_goal``: the motion to
    the step's own goal (an approach to grasp, a carry to place), which may be answered out of
    reach at once (:attr:`ActionContext.unreachable`)."""
    problem = segment_problem(
        ctx,
        scene,
        goals,
        name=name,
        touch=touch,
        pair_safety=pair_safety,
        goals_from_start=goals_from_start,
    )
    vkc = problem.vkc
    result = plan(problem, reach=ctx.reach, unreachable=ctx.unreachable if step_goal else None)
    if ctx.options.world_margin_m > 0 and scene.grasp is None:
        # a free flight or a carry: the world's margin where the motion's ends allow it
        wider = widen_plan(problem, result, ctx.options.world_margin_m)
        if wider is not None:
            problem, result = wider
    X = result.trajectory
    n_robot = len(scene.joint_names)
    after = dataclasses.replace(scene, q=X[-1, :n_robot].copy())
    attachment: Attachment | None = None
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
        attachment = ArticulatedAttachment(obj.name, scene.grasp.link, scene.grasp.X_tcp_link)
    elif scene.held is not None:
        attachment = CarriedAttachment(scene.held.obj.name, scene.held.X_tcp_root)
    return PlannedSegment(name, vkc.joint_names, X, result, problem, n_robot, attachment), after


@functools.lru_cache(maxsize=8)
def _bare_chain(platform: PlatformModel) -> VirtualKinematicChain:
    return build_vkc(platform)


def tcp_pose(ctx: ActionContext, scene: Scene) -> pin.SE3:
    """World pose of the TCP in the scene."""
    vkc = _bare_chain(ctx.platform)
    return vkc.frame_pose(vkc.state(dict(zip(scene.joint_names, scene.q, strict=True))), TCP_FRAME)


def held_frame(scene: Scene, link: str, step: str) -> str:
    """Chain frame name of a link of the carried object."""
    if scene.held is None:
        raise ScenarioError(f"step '{step}': the gripper carries nothing")
    if link not in scene.held.obj.tree.link_names:
        raise ScenarioError(
            f"step '{step}': unknown link '{link}' of the carried '{scene.held.obj.name}'; "
            f"links: {', '.join(scene.held.obj.tree.link_names)}"
        )
    return object_link(scene.held.obj.name, link)
