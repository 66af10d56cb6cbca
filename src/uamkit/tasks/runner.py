"""Plan a whole task step by step; the scene state carries over between steps.

:func:`plan_steps` returns a :class:`TaskPlan`: the plan contract (:attr:`TaskPlan.plan`, what
the simulator flies and ``plan.json`` holds) together with what only the planner has (the
scenes between the steps, each segment's problem and result, for re-checks).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from uamkit.errors import Failure, PlanningError, ScenarioError, UamkitError
from uamkit.models.params import load_params
from uamkit.models.platform import PlatformModel, build_platform, default_platform
from uamkit.plan import GripperEvent, ObjectState, Plan, PlanStep
from uamkit.planning.collision import CollisionModel
from uamkit.planning.problem import TrajOptProblem
from uamkit.tasks.actions import ACTIONS, ActionContext, PlannedSegment, ways
from uamkit.tasks.reach import StepReach, step_reach
from uamkit.tasks.scene import Scene, initial_scene
from uamkit.tasks.steps import (
    ArticulateStep,
    GotoStep,
    GraspStep,
    InsertStep,
    PlaceStep,
    ReleaseStep,
    Step,
    TaskSpec,
)
from uamkit.vkc.chain import build_vkc

Progress = Callable[[str], None]


@dataclass(frozen=True, eq=False)
class StepResult:
    """One planned (or failed) step, with the planner's own records of its segments."""

    index: int
    name: str
    action: str
    success: bool
    segments: tuple[PlannedSegment, ...] = ()
    planning_time_s: float = 0.0
    notes: tuple[str, ...] = ()
    error: str | None = None
    failure: Failure | None = None  # why it did not plan (PlanningError.category)
    backtracks: int = 0  # how often the step before was planned again before this one planned
    way: int = 0  # which of the step's ways it was done (a grasp as given, or turned)
    # a failed step: the problem each of its tries failed on (from every start and way tried),
    # for asking whether its goal is within reach at all (uamkit.planning.reach)
    problems: tuple[TrajOptProblem, ...] = ()

    @property
    def min_clearance_m(self) -> float:
        """Smallest verified clearance over the step's segments."""
        return min((s.result.min_clearance_m for s in self.segments), default=float("inf"))

    def contract(self) -> PlanStep:
        """The step as the plan contract has it."""
        return PlanStep(
            self.index,
            self.name,
            self.action,
            self.success,
            tuple(s.contract() for s in self.segments),
            self.planning_time_s,
            self.notes,
            self.error,
            self.failure,
        )


@dataclass(frozen=True, eq=False)
class TaskPlan:
    """A whole task's plan: the steps and the scenes between them."""

    task: TaskSpec
    platform: PlatformModel
    steps: tuple[StepResult, ...]
    scenes: tuple[Scene, ...]  # before the first step, then after each planned step
    planning_time_s: float
    success: bool = False

    @property
    def failed_step(self) -> StepResult | None:
        """The step that stopped the task, if any."""
        return next((s for s in self.steps if not s.success), None)

    @property
    def backtracks(self) -> int:
        """How often a step before another was planned again so that the other could plan."""
        return sum(s.backtracks for s in self.steps)

    @property
    def plan(self) -> Plan:
        """The plan contract."""

        def states(scene: Scene) -> dict[str, ObjectState]:
            return {n: ObjectState(o.X_W_root, dict(o.q)) for n, o in scene.objects.items()}

        return Plan(
            scenario=self.task.name,
            robot_joints=self.platform.robot_joint_names,
            steps=tuple(s.contract() for s in self.steps),
            objects_initial=states(self.scenes[0]),
            objects_final=states(self.scenes[-1]),
            success=self.success,
            planning_time_s=self.planning_time_s,
            scenario_file=self.task.source or None,
        )


def robot_platform(task: TaskSpec) -> PlatformModel:
    """The task's platform: its parameter file, or the paper's UAM."""
    return (
        build_platform(load_params(task.robot_params)) if task.robot_params else default_platform()
    )


def _check_start(task: TaskSpec, platform: PlatformModel, scene: Scene) -> None:
    """The start state: known joint names, within the limits, not in collision."""
    src = task.source or task.name
    robot_joints = platform.robot_joint_names
    for key in task.start:
        if key not in robot_joints:
            raise ScenarioError(
                f"{src}: robot.start.{key}: unknown joint; robot joints are: {', '.join(robot_joints)}"
            )
    vkc = build_vkc(platform, objects=scene.static_objects(), obstacles=scene.obstacles)
    q = vkc.state(dict(zip(scene.joint_names, scene.q, strict=True)))
    for k, name in enumerate(vkc.joint_names):
        if not vkc.lower[k] - 1e-9 <= q[k] <= vkc.upper[k] + 1e-9:
            raise ScenarioError(
                f"{src}: robot.start.{name}: {q[k]:.4g} is outside [{vkc.lower[k]:.4g}, {vkc.upper[k]:.4g}]"
            )
    col = CollisionModel(vkc, 0.0)
    data = vkc.model.createData()
    pin.forwardKinematics(vkc.model, data, q)
    col.update(data)
    hits = [col.pair_links[pd.pair] for pd in col.near(0.0) if pd.distance < 0.0]
    if hits:
        raise ScenarioError(
            f"{src}: robot.start: the robot starts in collision ({hits[0][0]} / {hits[0][1]})"
        )


@dataclass
class _Holding:
    """What the gripper holds as the sequence goes (checked before planning)."""

    name: str | None = None
    articulated: bool = False

    def check(self, task: TaskSpec, step: Step, where: str) -> None:
        """Refuse a step that cannot follow what came before; update the holding."""
        if isinstance(step, GraspStep):
            obj = task.object(step.object)
            if not obj.movable and not any(j.is_moving for j in obj.tree.path_from_root(step.link)):
                raise ScenarioError(
                    f"{where}: '{obj.name}/{step.link}' is fixed to the world and "
                    f"'{obj.name}' is not movable (set movable = true to carry it)"
                )
            self.name, self.articulated = obj.name, not obj.movable
        elif isinstance(step, ReleaseStep):
            if self.name is None:
                raise ScenarioError(f"{where}: release, but the gripper holds nothing")
            self.name = None
        elif isinstance(step, ArticulateStep):
            if self.name != step.object or not self.articulated:
                raise ScenarioError(
                    f"{where}: articulate '{step.object}' needs a grasp of its handle first "
                    f"(the gripper holds {self.name or 'nothing'})"
                )
        elif isinstance(step, PlaceStep | InsertStep):
            if self.name != step.object or self.articulated:
                raise ScenarioError(
                    f"{where}: {step.action} '{step.object}' needs it picked up first "
                    f"(the gripper holds {self.name or 'nothing'})"
                )
            self.name = None
        elif isinstance(step, GotoStep):
            self._check_goto(step, where)

    def _check_goto(self, step: GotoStep, where: str) -> None:
        if self.name is not None and self.articulated:
            raise ScenarioError(
                f"{where}: goto while holding the articulated '{self.name}'; release it first"
            )
        if step.frame == "held" and self.name is None:
            raise ScenarioError(f"{where}: goto with 'held' needs a carried object")


def check_task(task: TaskSpec, platform: PlatformModel) -> Scene:
    """Everything that can be checked before planning: the start state (names, limits, no
    collision) and the sequence (what is held when). Returns the initial scene."""
    scene = initial_scene(task, platform)
    _check_start(task, platform, scene)
    holding = _Holding()
    src = task.source or task.name
    for step in task.steps:
        holding.check(task, step, f"{src}: steps[{step.index}] ('{step.name}')")
    return scene


def _attach_loose(results: list[StepResult], events: tuple[GripperEvent, ...]) -> None:
    """Put gripper events no segment of their step carries at the end of the last motion."""
    for k in range(len(results) - 1, -1, -1):
        r = results[k]
        if r.segments:
            last = r.segments[-1].with_events(*(dataclasses.replace(e, at="end") for e in events))
            results[k] = dataclasses.replace(r, segments=(*r.segments[:-1], last))
            return
    raise ScenarioError(f"a gripper event ({events[0].action}) comes before any motion")


BACKTRACKS = 2  # other end states of the step before, when a step fails from where it began
# failures another start can cure: the path's, and a goal the IK did not reach from this start
# (a closed chain's reachable set depends on it); a step that cannot apply, or a goal every
# sampled collision-free configuration misses ("goal blocked"), cannot be -- unless the step
# before is done another way (a grasp turned half a turn: what is held is held differently)
_PATH_FAILURES = frozenset(
    {
        Failure.GOAL,
        Failure.GOAL_BEYOND_ATTITUDE,
        Failure.GOAL_UNREACHABLE,
        Failure.COLLISION,
        Failure.CHAIN,
        Failure.ATTITUDE,
        Failure.LIMIT,
        Failure.STEP,
        Failure.PLANNING,
    }
)


OTHER_WAY = "another way"
OTHER_END = "toward another end state"
HELD_AS_NEEDED = "holding as a goal state of the next step needs"


@dataclass(frozen=True, eq=False)
class _Planned:
    """One step's planning: its result, the scene after it and its loose gripper events."""

    result: StepResult
    scene: Scene | None = None
    loose: tuple[GripperEvent, ...] = ()


def _plan_step(
    task: TaskSpec,
    platform: PlatformModel,
    scene: Scene,
    step: Step,
    avoid: dict[str, tuple[np.ndarray, ...]],
    way: int = 0,
    reach: bool = False,
    verdicts: _Verdicts | None = None,
    hold: pin.SE3 | None = None,
) -> _Planned:
    options = dataclasses.replace(step.planner, seed=task.seed + step.index)
    unreachable = None if verdicts is None else verdicts.asker(scene, step.index)
    ctx = ActionContext(platform, options, avoid, way, reach, unreachable, hold)
    t0 = time.perf_counter()
    try:
        outcome = ACTIONS[step.action](ctx, scene, step)
    except UamkitError as exc:  # a planning failure, or a step that cannot apply here
        failure = exc.category if isinstance(exc, PlanningError) else Failure.STEP_PRECONDITION
        problem = exc.problem if isinstance(exc, PlanningError) else None
        dt = time.perf_counter() - t0
        res = StepResult(
            step.index,
            step.name,
            step.action,
            False,
            (),
            dt,
            error=str(exc),
            failure=failure,
            problems=() if problem is None else (problem,),
        )
        return _Planned(res)
    dt = time.perf_counter() - t0
    res = StepResult(
        step.index,
        step.name,
        step.action,
        True,
        outcome.segments,
        dt,
        outcome.notes,
        way=way,
    )
    return _Planned(res, outcome.scene, outcome.loose_events)


def _defining_segment(result: StepResult) -> PlannedSegment:
    """The motion that decides where a step leaves the robot: the one the gripper acts at the
    end of (the approach it closes after, the carry it lets go after), else the last."""
    for seg in result.segments:
        if any(e.at == "end" for e in seg.events):
            return seg
    return result.segments[-1]


def plan_steps(task: TaskSpec, progress: Progress | None = None) -> TaskPlan:
    """Plan every step in order; a failed step stops the task (and is reported, not raised).

    A step that fails in a way another start could cure has the step before it planned again
    and is tried again from there: for a failure on its path, toward other end states (the
    goal sampler's others, away from each it ended at), up to :data:`BACKTRACKS` times; then
    the other ways of doing that step (a grasp turned half a turn, which also cures a goal
    blocked by how the object is held). A step that still fails is planned its own other
    ways from where it began, and then, each way again, with the reach search
    (:func:`_other_ways` with ``reach``), and last from the step before planned again as
    above, with the reach search. Each cure comes after those there were before it, so what
    planned without it plans the same.

    Before any cure, a failed step's goal is put to the short reach search relaxed to
    everything the cures could change (:mod:`uamkit.tasks.reach`; also asked where the goal
    sampler of the step's own motion finds no goal state clear of obstacles, before its
    attempts): where it
    finds no goal state the step fails at once as :data:`OUT_OF_REACH`; where it finds one
    that needs a hold, the backtrack first plans the grasp before at that hold
    (:data:`HELD_AS_NEEDED`)."""
    say = progress or (lambda _m: None)
    platform = robot_platform(task)
    scene = check_task(task, platform)
    scenes = [scene]
    results: list[StepResult] = []
    before: list[list[StepResult]] = []  # the results as they were before each step
    verdicts = _Verdicts(task, platform)
    t_all = time.perf_counter()
    n = len(task.steps)
    for k, step in enumerate(task.steps):
        say(f"planning step {step.index + 1}/{n}: {step.name} ({step.action})")
        done = _plan_step(task, platform, scenes[k], step, {}, verdicts=verdicts)
        if not done.result.success and done.result.failure not in FINAL:
            done = _unless_out_of_reach(verdicts, scenes[k], k, done, say)
        if not done.result.success and k > 0 and _curable(done.result, task.steps[k - 1], task):
            done = _backtrack(task, platform, scenes, results, before, k, done, say, verdicts)
        if not done.result.success and done.result.failure not in FINAL:
            done = _other_ways(task, platform, scenes[k], step, done, say, verdicts)
        if not done.result.success and done.result.failure not in FINAL:
            done = _other_ways(task, platform, scenes[k], step, done, say, verdicts, reach=True)
        if not done.result.success and k > 0 and _curable(done.result, task.steps[k - 1], task):
            done = _backtrack(
                task, platform, scenes, results, before, k, done, say, verdicts, reach=True
            )
        if not done.result.success:
            results.append(done.result)
            say(f"  step {step.index + 1} failed: {done.result.error}")
            break
        before.append(list(results))
        if done.loose:
            _attach_loose(results, done.loose)
        results.append(done.result)
        scenes.append(done.scene)  # type: ignore[arg-type]
        say(
            f"  done in {done.result.planning_time_s:.2f} s, "
            f"min clearance {results[-1].min_clearance_m * 1000:.1f} mm"
        )
    ok = len(results) == n and all(r.success for r in results)
    return TaskPlan(task, platform, tuple(results), tuple(scenes), time.perf_counter() - t_all, ok)


OUT_OF_REACH = Failure.OUT_OF_REACH
FINAL = (Failure.STEP_PRECONDITION, Failure.OUT_OF_REACH)  # failures no cure is tried for


class _Verdicts:
    """The short reach search's verdict on each step's goal (:func:`uamkit.tasks.reach.
    step_reach`), made at most once a step: it does not depend on how the steps before are
    done, which is all the cures change."""

    def __init__(self, task: TaskSpec, platform: PlatformModel) -> None:
        self.task, self.platform = task, platform
        self.known: dict[int, StepReach | None] = {}

    def get(self, scene: Scene, k: int) -> StepReach | None:
        """Step ``k``'s verdict (from ``scene``, the scene before it, the first time)."""
        if k not in self.known:
            self.known[k] = step_reach(self.task, self.platform, scene, k)
        return self.known[k]

    def error(self, scene: Scene, k: int) -> PlanningError | None:
        """Where step ``k`` is out of reach: the error saying so (its problem the relaxed
        one, for a longer search to confirm), else None."""
        reach = self.get(scene, k)
        if reach is None or not reach.out_of_reach:
            return None
        return PlanningError(
            f"step '{self.task.steps[k].name}' is out of reach however the steps before it "
            f"are done: {reach.verdict.verdict()}",
            problem=reach.problem,
            category=OUT_OF_REACH,
        )

    def hold_for(self, scene: Scene, k: int, before: Step) -> pin.SE3 | None:
        """Where the grasp ``before`` step ``k`` (planned from ``scene``) should close for the
        goal state the short search found for step ``k`` (the TCP's world pose), if it found
        one that needs a hold and ``before`` is the grasp that takes it."""
        reach = self.known.get(k)
        if reach is None or reach.hold is None or reach.obj is None or reach.link is None:
            return None
        if not isinstance(before, GraspStep) or before.object != reach.obj:
            return None
        return scene.objects[reach.obj].link_poses()[reach.link] * reach.hold

    def asker(self, scene: Scene, k: int) -> Callable[[], PlanningError | None]:
        """:meth:`error` for step ``k`` from ``scene``, for :attr:`ActionContext.unreachable`."""
        return lambda: self.error(scene, k)


def _unless_out_of_reach(
    verdicts: _Verdicts, scene: Scene, k: int, failed: _Planned, say: Progress
) -> _Planned:
    """Step ``k`` failed as given: whether its goal is within reach however the steps before
    it are done (:class:`_Verdicts`). Where it is not, ``failed`` as :data:`OUT_OF_REACH`,
    with the relaxed problem as the one failed on, and no cure is tried; else ``failed``."""
    t0 = time.perf_counter()
    error = verdicts.error(scene, k)
    spent = failed.result.planning_time_s + time.perf_counter() - t0
    if error is None:
        return dataclasses.replace(
            failed, result=dataclasses.replace(failed.result, planning_time_s=spent)
        )
    say(f"  {error}")
    res = dataclasses.replace(
        failed.result,
        error=f"{failed.result.error} {str(error)[0].upper()}{str(error)[1:]}.",
        failure=OUT_OF_REACH,
        planning_time_s=spent,
        problems=(error.problem,),
    )
    return dataclasses.replace(failed, result=res)


def _other_ways(
    task: TaskSpec,
    platform: PlatformModel,
    scene: Scene,
    step: Step,
    failed: _Planned,
    say: Progress,
    verdicts: _Verdicts,
    reach: bool = False,
) -> _Planned:
    """Step ``step`` failed the way it was planned (as given): plan it its other ways (a grasp
    turned half a turn) from the same scene; with ``reach`` (the last cure, after every other)
    each of its ways again, a failing motion allowed the reach search
    (:mod:`uamkit.planning.reach`: toward a goal state it finds among many thousands, and a
    retreat turned where straight back is out of reach). The first that plans, else
    ``failed`` with what was tried and the problems those tries failed on."""
    how = "with the reach search" if reach else "another way"
    before = "before it" if reach else "as given it failed"
    spent = failed.result.planning_time_s
    for way in range(0 if reach else 1, ways(step, task)):
        say(f"  step {step.index + 1} failed; planning it {how}")
        again = _plan_step(task, platform, scene, step, {}, way, reach=reach, verdicts=verdicts)
        spent += again.result.planning_time_s
        if again.result.success:
            note = f"planned {how} ({before}: {failed.result.failure})"
            res = dataclasses.replace(
                again.result, notes=(*again.result.notes, note), planning_time_s=spent
            )
            return dataclasses.replace(again, result=res)
        failed = dataclasses.replace(
            failed,
            result=dataclasses.replace(
                failed.result,
                error=f"{failed.result.error} (planned {how} too: {again.result.failure})",
                problems=failed.result.problems + again.result.problems,
            ),
        )
    return dataclasses.replace(
        failed, result=dataclasses.replace(failed.result, planning_time_s=spent)
    )


def _curable(failed: StepResult, before: Step, task: TaskSpec) -> bool:
    """Whether planning the step ``before`` again (another way, or toward another end state)
    may let ``failed`` plan."""
    return failed.failure in _PATH_FAILURES or (
        failed.failure == Failure.GOAL_BLOCKED and ways(before, task) > 1
    )


def _backtrack(
    task: TaskSpec,
    platform: PlatformModel,
    scenes: list[Scene],
    results: list[StepResult],
    before: list[list[StepResult]],
    k: int,
    failed: _Planned,
    say: Progress,
    verdicts: _Verdicts,
    reach: bool = False,
) -> _Planned:
    """Step ``k`` failed from where step ``k - 1`` left the robot: plan step ``k - 1`` again,
    first (a grasp, where the short reach search found a goal state of step ``k`` that needs a
    hold; not with ``reach``) at that hold, then (for a failure on the path) toward other end
    states, then its other ways (a grasp turned), and step ``k`` from each. On success
    ``results`` and ``scenes`` hold the new step ``k - 1``; otherwise they are as they were and
    the first failure, with what was tried, is returned."""
    prev, step, was = task.steps[k - 1], task.steps[k], results[k - 1]
    seg = _defining_segment(was)
    ends = [seg.waypoints[-1].copy()]
    spent = failed.result.planning_time_s
    # (how, the way, whether away from the end states known): other end states first, as
    # done the same way (what planned before other ways were tried still plans the same)
    hold = None if reach else verdicts.hold_for(scenes[k - 1], k, prev)
    tries: list[tuple[str, int, bool, pin.SE3 | None]] = []
    if hold is not None:  # first, the grasp before held as a goal state of this step needs
        tries.append((HELD_AS_NEEDED, was.way, False, hold))
    if failed.result.failure in _PATH_FAILURES:
        tries += [(OTHER_END, was.way, True, None)] * BACKTRACKS
    tries += [(OTHER_WAY, w, False, None) for w in range(ways(prev, task)) if w != was.way]
    done_how: set[str] = set()
    problems = failed.result.problems
    no_other_end = False
    attempt = 0
    for how, way, away, at in tries:
        if away and no_other_end:
            continue
        attempt += 1
        say(f"  step {k + 1} failed from there; planning step {k} {how}")
        avoid = {seg.name: tuple(ends)} if away else {}
        again = _plan_step(task, platform, scenes[k - 1], prev, avoid, way, hold=at)
        spent += again.result.planning_time_s
        done_how.add(how)
        if not again.result.success:
            no_other_end = no_other_end or away  # no other end state to try
            continue
        new_results = list(before[k - 1])
        if again.loose:
            _attach_loose(new_results, again.loose)
        new_results.append(again.result)
        done = _plan_step(
            task,
            platform,
            again.scene,  # type: ignore[arg-type]
            step,
            {},
            reach=reach,
            verdicts=verdicts,
        )
        spent += done.result.planning_time_s
        if done.result.success:
            results[:] = new_results
            scenes[k] = again.scene  # type: ignore[assignment]
            note = f"planned after step {k} was planned again {how} ({attempt})" + (
                ", with the reach search" if reach else ""
            )
            res = dataclasses.replace(
                done.result,
                notes=(*done.result.notes, note),
                backtracks=attempt,
                planning_time_s=spent,  # with the tries that failed, as the other cures count
            )
            return dataclasses.replace(done, result=res)
        problems += done.result.problems
        if away:
            ends.append(_defining_segment(again.result).waypoints[-1].copy())
    hows = " and ".join(h for h in (HELD_AS_NEEDED, OTHER_END, OTHER_WAY) if h in done_how)
    tried = f" (step {k} was planned again {hows}; step {k + 1} still failed)" if hows else ""
    res = dataclasses.replace(
        failed.result,
        error=(failed.result.error or "") + tried,
        planning_time_s=spent,
        problems=problems,
    )
    return dataclasses.replace(failed, result=res)


__all__ = ["StepResult", "TaskPlan", "check_task", "plan_steps", "robot_platform"]
