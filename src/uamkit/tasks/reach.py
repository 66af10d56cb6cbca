"""Is a step's goal within the platform's reach however the steps before it are done?

A step that fails could be cured by doing the step before it another way (the sequence
planner's backtracking, :mod:`uamkit.tasks.runner`): a grasp turned or from another side holds
the object differently, so its placement puts the platform elsewhere; another end state of the
step before starts it elsewhere. Those cures take many plans each. Where the step's goal is out
of reach whatever they change, none of them can work, and the sequence planner says so at once.

:func:`step_reach` asks the reach search (:func:`uamkit.planning.reach.goal_reach`) about a
*relaxed* goal problem of the step, which keeps nothing a cure could change:

- a **grasp**: the TCP anywhere in any of the step's ways (each copy of the grasp region, as
  given and turned) at once, with what the gripper holds let go first;
- a **place** or an **insert**: the TCP anywhere the carried object's goal puts it under *any*
  hold the grasp that picked it up could give (each of its ways, anywhere in its grasp region:
  exactly where the carried object's goal is one pose; where the goal is itself a region, on a
  grid over the grasp region with points two goal tolerances apart), with the carried object
  left out of the collision model (so that how it is held cannot matter);
- an **articulation**: the object at the goal value, standing still, and the TCP anywhere in
  any way of the grasp that took its handle (the closed chain's goal state under any hold on
  the handle), the goal's joint tolerance carried to the handle;
- for all, an object the step before put somewhere of its choosing (a placement in a region)
  is left out too: a backtrack may put it elsewhere.

Every state of the real problem, from any such cure, is a state of the relaxed one (within one
goal tolerance more, for a hold between grid points; a hold's free yaw composed with a region
goal is gridded :data:`GRID_MAX` headings apart). Where the relaxed goal is out of reach, so is
the step's, and no start or other way of the step before can help.

The search is a short one (:data:`FAST_SAMPLES`, :data:`FAST_POLISH`), made at most once a
step: where the goal sampler of a grasp's approach, a placement's carry or an insertion finds
no goal state clear of obstacles (before the planner's attempts), or after the step first fails
(before the cures). Where the short search finds none but came near (within :data:`NEAR_M`
of the clearances, or a clear state within :data:`NEAR_RAD` of the attitude limits), a longer
one on other samples decides (:data:`NEAR_SAMPLES`, :data:`NEAR_POLISH`: it found the goal
states of both placements the full search had refuted a short "no" on, in under 3 s). A
campaign re-checks each "no" with the full search (:mod:`uamkit.campaign.trial`).

A step's relaxed goal needs only what the steps before it leave that no way of doing them can
change: what the gripper holds, the joint values the articulations before it set (a planned
articulation ends within its joint tolerance of its goal value; so does a verdict asked on one
way's planned scene differ from another's), and the objects nobody has moved.
:func:`predicted_scenes` makes that scene for each later step before the steps in between are
planned, with every object moved before it left out (more room, so a "no" there is a "no" for
every way the steps before could be done); where a step fails before its cures, the sequence
planner asks the later steps' verdicts on them first (:func:`uamkit.tasks.runner.plan_steps`),
so that a task whose later step is out of reach is answered without curing the steps before it.
A goto and a release get no verdict here and go through the cures as before.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from uamkit.models.platform import TCP_FRAME, PlatformModel
from uamkit.models.scene import SceneObject
from uamkit.planning.goals import AxisGoal, Goal, PoseGoal, PositionGoal, Region, RegionGoal
from uamkit.planning.problem import TrajOptProblem
from uamkit.planning.reach import GoalReach, goal_reach
from uamkit.tasks.actions import ActionContext
from uamkit.tasks.actions.articulate import joint_tolerance
from uamkit.tasks.actions.base import segment_problem, tcp_pose
from uamkit.tasks.actions.grasp import grasp_goal, grasp_ways
from uamkit.tasks.actions.insert import insert_goal
from uamkit.tasks.actions.place import place_goals
from uamkit.tasks.actions.release import release_touch
from uamkit.tasks.scene import Scene, released
from uamkit.tasks.steps import ArticulateStep, GraspStep, InsertStep, PlaceStep, TaskSpec
from uamkit.vkc.chain import Grasp, Held

FAST_SAMPLES = 2000  # goal states sampled by the short search (the full one: 20000)
FAST_POLISH = 12  # of which IK-polished (the full one: 40)
NEAR_M = 0.03  # a short search's "no" this near the clearances is a longer search's to give
NEAR_RAD = 0.1  # likewise, a clear state this near the attitude limits
NEAR_SAMPLES = 6000  # that longer search's samples (others than the short one's) ...
NEAR_POLISH = 24  # ... and polished
FREE_YAW = (-np.pi, np.pi)


HoldOf = Callable[[pin.SE3], pin.SE3]  # the TCP's world pose at a goal state -> the hold


@dataclass(frozen=True, eq=False)
class StepReach:
    """The verdict on a step's relaxed goal problem (see the module) and, where it found a goal
    state of a step that holds something (an articulation, a placement, an insertion), the hold
    that state needs: the TCP's pose in ``link`` of ``obj``, for the grasp before to take."""

    problem: TrajOptProblem
    verdict: GoalReach
    obj: str | None = None
    link: str | None = None
    hold: pin.SE3 | None = None

    @property
    def out_of_reach(self) -> bool:
        """Whether no state of the relaxed goal was found (and so none of the step's)."""
        return self.verdict.reachable is False


@dataclass(frozen=True, eq=False)
class _Relaxed:
    problem: TrajOptProblem
    obj: str | None = None  # what the step holds, and the link the hold is measured in
    link: str | None = None
    hold_of: HoldOf | None = None


def relaxed_problem(
    task: TaskSpec, platform: PlatformModel, scene: Scene, index: int
) -> TrajOptProblem | None:
    """The relaxed goal problem of step ``index`` of ``task`` from ``scene`` (the scene before
    it), see the module; None for an action it does not cover or a goal it cannot relax."""
    relaxed = _relaxed(task, platform, scene, index)
    return None if relaxed is None else relaxed.problem


def _relaxed(task: TaskSpec, platform: PlatformModel, scene: Scene, index: int) -> _Relaxed | None:
    step = task.steps[index]
    ctx = ActionContext(platform, dataclasses.replace(step.planner, seed=task.seed + step.index))
    scene = _without(scene, _movable_by_backtrack(task, index))
    name = f"{step.name} (its goal, however the steps before are done)"
    if isinstance(step, GraspStep):
        touch = release_touch(scene)  # the start touches what it lets go of
        if scene.holding is not None:
            scene = released(scene, tcp_pose(ctx, scene))
        obj = scene.objects[step.object]
        goal = _union(
            [grasp_goal(obj, step, w) for w in range(grasp_ways(step, obj))], f"{step.name}"
        )
        touch.append((obj.name, step.link))
        # asked about its goal only: the start may collide (the robot's start, in a scene the
        # steps before change: a door opened into where it started)
        problem = segment_problem(ctx, scene, [goal], name=name, touch=touch, lenient_start=True)
        return _Relaxed(problem)
    if isinstance(step, ArticulateStep):
        return _articulated(task, index, ctx, scene, step, name)
    if isinstance(step, PlaceStep | InsertStep):
        if scene.held is None or scene.held.obj.name != step.object:
            return None
        held = scene.held.obj
        goals: list[Goal] = (
            place_goals(scene, step) if isinstance(step, PlaceStep) else [insert_goal(scene, step)]
        )
        link = held.tree.root if isinstance(step, PlaceStep) else step.link
        regions = _as_regions(goals)
        if regions is None:
            return None
        goal_regions, pos_tol, rot_tol = regions
        holds = _hold_regions(task, index, held, link)
        if holds is None:
            return None
        spacing = 2.0 * np.array([pos_tol] * 3 + [rot_tol] * 3)
        composed, lever, rules = _compose(goal_regions, holds, spacing)
        # the carried frame's own tolerance moves the TCP by its turn times the lever too
        pos_tol += rot_tol * lever
        goal = RegionGoal(
            TCP_FRAME, composed, pos_tol, rot_tol, name=f"TCP where {goals[0].name} under any hold"
        )
        free = dataclasses.replace(scene, held=None, objects=_drop(scene.objects, held.name))

        def hold_of(X_tcp: pin.SE3) -> pin.SE3:
            region = goal.nearest_region(X_tcp)
            return rules[next(i for i, r in enumerate(composed) if r is region)](X_tcp)

        problem = segment_problem(ctx, free, [goal], name=name, lenient_start=True)
        return _Relaxed(problem, held.name, link, hold_of)
    return None


def _articulated(
    task: TaskSpec, index: int, ctx: ActionContext, scene: Scene, step: ArticulateStep, name: str
) -> _Relaxed | None:
    """An articulation's relaxed goal: the object at the goal value, standing still, and the
    TCP anywhere in any way of the grasp that took its handle (the goal state of the closed
    chain under any hold), within the goal's joint tolerance carried to the handle."""
    if scene.grasp is None or scene.grasp.obj.name != step.object:
        return None
    obj = scene.grasp.obj
    grasp = _last_grasp(task, index, obj.name)
    if grasp is None:
        return None
    joint = obj.tree.joint(step.joint)
    moved = dataclasses.replace(obj, q={**obj.q, step.joint: step.value})
    there = dataclasses.replace(scene.with_object(moved), grasp=None).after_articulation()
    goal = _union([grasp_goal(moved, grasp, w) for w in range(grasp_ways(grasp, moved))], step.name)
    tol = joint_tolerance(joint, step.value)
    poses = moved.link_poses()
    turn = tol if joint.type in ("revolute", "continuous") else 0.0
    lever = float(np.linalg.norm(poses[grasp.link].translation - poses[joint.child].translation))
    goal = dataclasses.replace(
        goal,
        position_tolerance_m=goal.position_tolerance_m + (turn * lever if turn else tol),
        rotation_tolerance_rad=goal.rotation_tolerance_rad + turn,
    )
    touch = [(obj.name, grasp.link)]
    problem = segment_problem(ctx, there, [goal], name=name, touch=touch, lenient_start=True)
    X_link = poses[grasp.link]  # the handle at the goal value
    return _Relaxed(problem, obj.name, grasp.link, X_link.actInv)


def _last_grasp(task: TaskSpec, index: int, obj: str) -> GraspStep | None:
    """The last grasp of ``obj`` before step ``index``."""
    return next(
        (s for s in reversed(task.steps[:index]) if isinstance(s, GraspStep) and s.object == obj),
        None,
    )


def step_reach(
    task: TaskSpec, platform: PlatformModel, scene: Scene, index: int
) -> StepReach | None:
    """The short reach search on step ``index``'s relaxed goal problem (see the module), or
    None where the step gets no verdict."""
    relaxed = _relaxed(task, platform, scene, index)
    if relaxed is None:
        return None
    problem = relaxed.problem
    verdict = goal_reach(problem, samples=FAST_SAMPLES, polish=FAST_POLISH)
    if verdict.reachable is None:
        return None
    if verdict.reachable is False and _near(verdict):
        verdict = goal_reach(problem, samples=NEAR_SAMPLES, polish=NEAR_POLISH, seed=1)
    hold = None
    if verdict.state is not None and relaxed.hold_of is not None:
        hold = relaxed.hold_of(problem.vkc.frame_pose(verdict.state, TCP_FRAME))
    return StepReach(problem, verdict, relaxed.obj, relaxed.link, hold)


def _near(verdict: GoalReach) -> bool:
    """Whether a search that found no goal state came within :data:`NEAR_M` /
    :data:`NEAR_RAD` of one."""
    near_clear = verdict.blocked_by is not None and verdict.blocked_by[2] < NEAR_M
    return near_clear or (verdict.clear_excess is not None and verdict.clear_excess < NEAR_RAD)


def predicted_scenes(task: TaskSpec, scene: Scene) -> dict[int, Scene]:
    """The scene before each step whose goal :func:`step_reach` can judge
    before the steps in between are planned, from ``scene`` (the task's start): what the
    gripper holds (taken by the last grasp before it, let go by a placement, an insertion or a
    release), the articulated objects at the values the articulations before it set, and every
    object moved before it left out (see the module). A grasp of an object moved before it,
    and every step after a step of another kind than these, are not predicted."""
    objects, moved = dict(scene.objects), set()
    holding: tuple[str, str] | None = None  # (object, link) in the gripper
    out: dict[int, Scene] = {}
    for k, step in enumerate(task.steps):
        kept = {n: o for n, o in objects.items() if n not in moved or (holding and n == holding[0])}
        if not (isinstance(step, GraspStep) and step.object in moved):
            out[k] = _predicted(scene, kept, None if isinstance(step, GraspStep) else holding)
        if isinstance(step, GraspStep):
            holding = (step.object, step.link)
            if step.object in scene.movable:
                moved.add(step.object)
        elif isinstance(step, ArticulateStep):
            obj = objects[step.object]
            objects[step.object] = dataclasses.replace(obj, q={**obj.q, step.joint: step.value})
        elif isinstance(step, PlaceStep | InsertStep) or step.action == "release":
            holding = None
        elif step.action != "goto":
            break
    return out


def _predicted(
    scene: Scene, objects: dict[str, SceneObject], holding: tuple[str, str] | None
) -> Scene:
    """``scene`` with ``objects`` and the gripper holding ``holding`` (a carried object at the
    TCP, the hold itself left to the relaxed goal; an articulated one at its link)."""
    grasp = held = None
    if holding is not None:
        obj = objects[holding[0]]
        if holding[0] in scene.movable:
            held = Held(obj, pin.SE3.Identity())
        else:
            grasp = Grasp(obj, holding[1])
    movable = frozenset(n for n in scene.movable if n in objects)
    return dataclasses.replace(
        scene, objects=objects, movable=movable, grasp=grasp, held=held, supports={}
    )


def _movable_by_backtrack(task: TaskSpec, index: int) -> str | None:
    """The object the step before put where it chose (a placement in a region), if any."""
    if index == 0:
        return None
    before = task.steps[index - 1]
    return before.object if isinstance(before, PlaceStep) and before.region is not None else None


def _drop(objects: dict[str, SceneObject], name: str) -> dict[str, SceneObject]:
    return {n: o for n, o in objects.items() if n != name}


def _without(scene: Scene, name: str | None) -> Scene:
    """The scene without the object ``name`` (not one the gripper holds)."""
    if name is None or name == scene.holding or name not in scene.objects:
        return scene
    supports = {o: s for o, s in scene.supports.items() if o != name and s[0] != name}
    return dataclasses.replace(scene, objects=_drop(scene.objects, name), supports=supports)


def _union(goals: list[PoseGoal | RegionGoal], name: str) -> RegionGoal:
    """One region goal holding each of ``goals`` (grasp goals of one step: region goals of one
    size, or pose goals, each then a region of zero size)."""
    regions: list[Region] = []
    for g in goals:
        if isinstance(g, RegionGoal):
            regions += g.regions
        else:
            regions.append(Region(g.X_W_goal, np.zeros(6), np.zeros(6)))
    first = goals[0]
    tol = (first.position_tolerance_m, first.rotation_tolerance_rad)
    return RegionGoal(TCP_FRAME, tuple(regions), *tol, name=f"TCP in any way of {name}")


def _as_regions(goals: list[Goal]) -> tuple[tuple[Region, ...], float, float] | None:
    """The carried object's goal as regions of its frame (a pose: one of zero size; a point kept
    upright: one of zero size with the yaw free), with the tolerances; None for other goals."""
    first = goals[0]
    if len(goals) == 1 and isinstance(first, RegionGoal):
        return first.regions, first.position_tolerance_m, first.rotation_tolerance_rad
    if len(goals) == 1 and isinstance(first, PoseGoal):
        region = Region(first.X_W_goal, np.zeros(6), np.zeros(6))
        return (region,), first.position_tolerance_m, first.rotation_tolerance_rad
    if len(goals) == 2 and isinstance(first, PositionGoal) and isinstance(goals[1], AxisGoal):
        axis = goals[1]
        if axis.axis_local != (0.0, 0.0, 1.0) or axis.direction_world != (0.0, 0.0, 1.0):
            return None
        lo = np.array([0.0, 0.0, 0.0, 0.0, 0.0, FREE_YAW[0]])
        hi = np.array([0.0, 0.0, 0.0, 0.0, 0.0, FREE_YAW[1]])
        region = Region(pin.SE3(np.eye(3), np.asarray(first.p_W_goal, dtype=float)), lo, hi)
        return (region,), first.tolerance_m, axis.tolerance_value
    return None


def _hold_regions(task: TaskSpec, index: int, held: SceneObject, link: str) -> list[Region] | None:
    """Where the TCP may be in ``link`` of the carried object under the holds the grasp that
    picked it up could give: each way's grasp region (a pose: one of zero size), in the link's
    frame."""
    grasp = _last_grasp(task, index, held.name)
    if grasp is None:
        return None
    X_W_link = held.link_poses()[link]
    out: list[Region] = []
    for way in range(grasp_ways(grasp, held)):
        goal = grasp_goal(held, grasp, way)
        if isinstance(goal, PoseGoal):
            out.append(Region(X_W_link.actInv(goal.X_W_goal), np.zeros(6), np.zeros(6)))
        else:
            out += [
                Region(X_W_link.actInv(r.X_W), r.lower, r.upper, r.X_offset) for r in goal.regions
            ]
    return out


def _compose(
    goals: tuple[Region, ...], holds: list[Region], spacing: np.ndarray
) -> tuple[tuple[Region, ...], float, list[HoldOf]]:
    """The TCP's regions where the carried frame is in one of ``goals`` and the TCP in one of
    ``holds`` relative to it; the lever (m) from the frame to the TCP where the regions
    measure the TCP's position (0 where they measure it at the carried frame); and, per region,
    the hold a TCP pose in it is under. A goal of one pose (zero size, no free yaw) composes
    exactly: each hold region seen from that pose. Else each hold region is gridded
    (:func:`_grid`) and each grid point's TCP pose composed with each goal region."""
    if all(not np.any(g.half_width) and not g.free_yaw for g in goals):
        lever = max(
            float(
                np.linalg.norm(h.pose(np.zeros(6)).translation) + np.linalg.norm(h.half_width[:3])
            )
            for h in holds
        )
        frames = [g.pose(np.zeros(6)) for g in goals for _ in holds]
        regions = tuple(
            Region(X * h.X_W, h.lower, h.upper, h.X_offset)
            for X, h in zip(frames, [h for _ in goals for h in holds], strict=True)
        )
        return regions, lever, [X.actInv for X in frames]
    tcp = [h.pose(d) for h in holds for d in _grid(h, spacing)]
    regions = tuple(Region(g.X_W, g.lower, g.upper, g.X_offset * H) for g in goals for H in tcp)
    return regions, 0.0, [_constant(H) for _ in goals for H in tcp]


def _constant(H: pin.SE3) -> HoldOf:
    return lambda _X: H


def _grid(region: Region, spacing: np.ndarray) -> list[np.ndarray]:
    """Offsets on a grid over the region: along each coordinate that has a width, points at
    most ``spacing`` apart (two goal tolerances: every hold is then within one of a grid
    point), both ends included, :data:`GRID_MAX` at most (a free yaw: the whole circle)."""
    axes = []
    for k in range(6):
        if region.free[k]:
            n = min(GRID_MAX, int(np.ceil(2 * np.pi / spacing[k])))
            axes.append(np.linspace(-np.pi, np.pi, n, endpoint=False))
        elif region.half_width[k] > 0.0:
            h = region.half_width[k]
            n = min(GRID_MAX, int(np.ceil(2 * h / spacing[k])) + 1)
            axes.append(np.linspace(-h, h, n))
        else:
            axes.append(np.zeros(1))
    mesh = np.meshgrid(*axes, indexing="ij")
    return list(np.stack([m.reshape(-1) for m in mesh], axis=1))


GRID_MAX = 12  # grid points along one coordinate of a hold's grasp region


__all__ = ["FAST_POLISH", "FAST_SAMPLES", "StepReach", "relaxed_problem", "step_reach"]
