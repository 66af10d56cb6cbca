"""Plan a whole task step by step; the scene state carries over between steps.

:func:`plan_steps` returns a :class:`TaskPlan`: the plan contract (:attr:`TaskPlan.plan`, what
the simulator flies and ``plan.json`` holds) together with what only the planner has (the
scenes between the steps, each segment's problem and result, for re-checks).
"""

from __future__ import annotations

import dataclasses
import enum
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from uamkit.errors import Failure, PlanningError, ScenarioError, UamkitError
from uamkit.models.params import load_params
from uamkit.models.platform import PlatformModel, build_platform, default_platform
from uamkit.plan import GripperEvent, ObjectState, Plan, PlanStep
from uamkit.planning.collision import CollisionModel
from uamkit.planning.problem import TrajOptProblem
from uamkit.tasks.actions import ACTIONS, REGISTRY, ActionContext, Holding, PlannedSegment, ways
from uamkit.tasks.reach import StepReach, predicted_scenes, step_reach
from uamkit.tasks.scene import Scene, initial_scene
from uamkit.tasks.steps import (
    GraspStep,
    Step,
    TaskSpec,
)
from uamkit.vkc.chain import build_vkc

Progress = Callable[[str], None]


class Strategy(enum.StrEnum):
    """How a step came to plan: as given, or by one of the sequence planner's cures, tried in
    this order (:data:`CURES`), each only after those before it failed, so that what planned
    without a cure plans the same. Inside each motion the planner has rounds of its own
    (:class:`uamkit.planning.result.Round`), recorded per segment."""

    AS_GIVEN = "as given"
    BACKTRACK = "the step before planned again"
    OTHER_WAY = "another way"
    REACH = "with the reach search"
    BACKTRACK_REACH = "the step before planned again, with the reach search"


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
    strategy: Strategy = Strategy.AS_GIVEN  # how it came to plan (a cure, or as given)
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
            self.strategy.value if self.success else "",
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
    # a goal-level task: how the task planner came to these steps (uamkit.tasks.task_planner)
    rounds: tuple[Any, ...] = ()
    # the sequence planner's state before each step it planned, for a sequence with the same
    # first steps to start from (plan_steps(..., resume=))
    marks: tuple[_Mark, ...] = field(default=(), repr=False)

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


def check_task(task: TaskSpec, platform: PlatformModel) -> Scene:
    """Everything that can be checked before planning: the start state (names, limits, no
    collision) and the sequence (what is held when). Returns the initial scene."""
    scene = initial_scene(task, platform)
    _check_start(task, platform, scene)
    holding = Holding()
    src = task.source or task.name
    for step in task.steps:
        REGISTRY[step.action].check(
            holding, task, step, f"{src}: steps[{step.index}] ('{step.name}')"
        )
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
OUT_OF_REACH = Failure.OUT_OF_REACH
FINAL = (Failure.STEP_PRECONDITION, Failure.OUT_OF_REACH)  # failures no cure is tried for


@dataclass(frozen=True)
class Cure:
    """One cure of a failed step: whether it plans the step before again (else the step
    itself), whether each motion may use the reach search, and its budget in words."""

    strategy: Strategy
    backtrack: bool
    reach: bool
    budget: str


# the cures, in order; a step that fails as given first has its goal put to the short reach
# search (an "out of reach" answer ends it: no cure can change that), then these
CURES = (
    Cure(
        Strategy.BACKTRACK,
        backtrack=True,
        reach=False,
        budget=(
            "the step before at the hold this step's goal needs (a grasp, where the short reach "
            f"search found one), toward {BACKTRACKS} other end states (a failure on the path), "
            "each other way of it (a grasp turned); this step from each"
        ),
    ),
    Cure(Strategy.OTHER_WAY, backtrack=False, reach=False, budget="each other way of the step"),
    Cure(
        Strategy.REACH,
        backtrack=False,
        reach=True,
        budget="each way of the step, its failing motions allowed the reach search",
    ),
    Cure(
        Strategy.BACKTRACK_REACH,
        backtrack=True,
        reach=True,
        budget="the step before as in the first cure (no hold); this step with the reach search",
    ),
)


@dataclass(frozen=True, eq=False)
class _Planned:
    """One step's planning: its result, the scene after it and its loose gripper events; a
    backtrack's also the results before the step and the scene it starts from, as planned
    again."""

    result: StepResult
    scene: Scene | None = None
    loose: tuple[GripperEvent, ...] = ()
    before: tuple[StepResult, ...] | None = None
    start: Scene | None = None

    def failed_too(self, how: str, other: _Planned) -> _Planned:
        """This failure, with ``other`` (a cure's try) failed too."""
        r = self.result
        res = dataclasses.replace(
            r,
            error=f"{r.error} (planned {how} too: {other.result.failure})",
            problems=r.problems + other.result.problems,
        )
        return dataclasses.replace(self, result=res)

    def timed(self, spent: float, **changes: Any) -> _Planned:
        """With ``spent`` s of planning (every try's) and ``changes`` to its result."""
        res = dataclasses.replace(self.result, planning_time_s=spent, **changes)
        return dataclasses.replace(self, result=res)


def _defining_segment(result: StepResult) -> PlannedSegment:
    """The motion that decides where a step leaves the robot: the one the gripper acts at the
    end of (the approach it closes after, the carry it lets go after), else the last."""
    for seg in result.segments:
        if any(e.at == "end" for e in seg.events):
            return seg
    return result.segments[-1]


def _curable(failed: StepResult, before: Step, task: TaskSpec) -> bool:
    """Whether planning the step ``before`` again (another way, or toward another end state)
    may let ``failed`` plan."""
    return failed.failure in _PATH_FAILURES or (
        failed.failure == Failure.GOAL_BLOCKED and ways(before, task) > 1
    )


@dataclass(frozen=True, eq=False)
class _Mark:
    """The sequence planner's state before one step: the results and scenes so far, the
    results as they were before each step, and the verdicts known on the steps before."""

    results: tuple[StepResult, ...]
    scenes: tuple[Scene, ...]
    before: tuple[tuple[StepResult, ...], ...]
    verdicts: dict[int, StepReach | None]


class _Sequence:
    """One task planned step by step: the steps planned so far, the scene before each, what
    the results were before each step, and the short reach search's verdicts."""

    def __init__(
        self,
        task: TaskSpec,
        platform: PlatformModel,
        say: Progress,
        cures: tuple[Cure, ...],
        look_ahead: bool = True,
    ):
        self.task, self.platform, self.say, self.cures = task, platform, say, cures
        self.look_ahead = look_ahead
        self.scenes = [check_task(task, platform)]
        self.results: list[StepResult] = []
        self.before: list[tuple[StepResult, ...]] = []  # the results as they were before each
        self.verdicts = _Verdicts(task, platform)
        self.marks: list[_Mark] = []

    def mark(self) -> None:
        """Remember the state before the next step (:class:`_Mark`)."""
        k = len(self.results)
        known = {i: v for i, v in self.verdicts.known.items() if i < k}
        self.marks.append(_Mark(tuple(self.results), tuple(self.scenes), tuple(self.before), known))

    def resume(self, mark: _Mark, marks: tuple[_Mark, ...]) -> None:
        """Start from ``mark`` (made by a sequence whose steps up to it are this one's),
        with the marks before it."""
        self.results, self.scenes = list(mark.results), list(mark.scenes)
        self.before = list(mark.before)
        self.verdicts.known = dict(mark.verdicts)
        self.marks = list(marks)

    def plan_step(
        self,
        scene: Scene,
        step: Step,
        avoid: dict[str, tuple[np.ndarray, ...]] | None = None,
        way: int = 0,
        reach: bool = False,
        hold: pin.SE3 | None = None,
        ask: bool = True,
    ) -> _Planned:
        """``step`` from ``scene``, its way ``way``, away from the end states ``avoid`` (by
        segment), its motions allowed the reach search (``reach``), a grasp closing at
        ``hold``; ``ask``: its motions may ask the out-of-reach verdict before their attempts."""
        task = self.task
        options = dataclasses.replace(step.planner, seed=task.seed + step.index)
        unreachable = self.verdicts.asker(scene, step.index) if ask else None
        ctx = ActionContext(self.platform, options, avoid or {}, way, reach, unreachable, hold)
        t0 = time.perf_counter()
        try:
            outcome = ACTIONS[step.action](ctx, scene, step)
        except UamkitError as exc:  # a planning failure, or a step that cannot apply here
            failure = exc.category if isinstance(exc, PlanningError) else Failure.STEP_PRECONDITION
            problem = exc.problem if isinstance(exc, PlanningError) else None
            res = StepResult(
                step.index,
                step.name,
                step.action,
                False,
                (),
                time.perf_counter() - t0,
                error=str(exc),
                failure=failure,
                problems=() if problem is None else (problem,),
            )
            return _Planned(res)
        dt = time.perf_counter() - t0
        res = StepResult(
            step.index, step.name, step.action, True, outcome.segments, dt, outcome.notes, way=way
        )
        return _Planned(res, outcome.scene, outcome.loose_events)

    def plan(self, k: int) -> _Planned:
        """Step ``k`` as given, then, while it fails in a way a cure can change, the cures."""
        step = self.task.steps[k]
        done = self.plan_step(self.scenes[k], step)
        if not done.result.success and done.result.failure not in FINAL:
            done = self.unless_out_of_reach(k, done)
        if not done.result.success and done.result.failure not in FINAL and self.look_ahead:
            done = self.unless_later_out_of_reach(k, done)
        for cure in self.cures:
            if done.result.success or done.result.failure in FINAL:
                break
            if not cure.backtrack:
                done = self.other_ways(k, done, cure)
            elif k > 0 and _curable(done.result, self.task.steps[k - 1], self.task):
                done = self.backtrack(k, done, cure)
        return done

    def accept(self, done: _Planned) -> None:
        """Step ``len(results)`` planned as ``done``: its result and scene kept (with the step
        before as a backtrack planned it again)."""
        k = len(self.results)
        if done.before is not None:
            self.results = list(done.before)
            self.scenes[k] = done.start  # type: ignore[assignment]
        self.before.append(tuple(self.results))
        if done.loose:
            _attach_loose(self.results, done.loose)
        self.results.append(done.result)
        self.scenes.append(done.scene)  # type: ignore[arg-type]

    def unless_out_of_reach(self, k: int, failed: _Planned) -> _Planned:
        """Step ``k`` failed as given: whether its goal is within reach however the steps
        before it are done (:class:`_Verdicts`). Where it is not, ``failed`` as
        :data:`OUT_OF_REACH`, with the relaxed problem as the one failed on, and no cure is
        tried; else ``failed``."""
        t0 = time.perf_counter()
        error = self.verdicts.error(self.scenes[k], k)
        spent = failed.result.planning_time_s + time.perf_counter() - t0
        if error is None:
            return failed.timed(spent)
        self.say(f"  {error}")
        text = str(error)
        return failed.timed(
            spent,
            error=f"{failed.result.error} {text[0].upper()}{text[1:]}.",
            failure=OUT_OF_REACH,
            problems=(error.problem,),
        )

    def unless_later_out_of_reach(self, k: int, failed: _Planned) -> _Planned:
        """Step ``k`` failed, its goal within reach: whether a later step's goal is out of
        reach however the steps before it are done (:meth:`_Verdicts.later`). Where one is,
        that step failed as :data:`OUT_OF_REACH` (the steps between not planned), and no cure
        of step ``k`` is tried; else ``failed``."""
        t0 = time.perf_counter()
        later = self.verdicts.later(self.scenes[0], k)
        spent = failed.result.planning_time_s + time.perf_counter() - t0
        if later is None:
            return failed.timed(spent)
        i, error = later
        step = self.task.steps[i]
        self.say(f"  step {k + 1} failed, and a later one is out of reach: {error}")
        text = str(error)
        res = StepResult(
            step.index,
            step.name,
            step.action,
            False,
            (),
            spent,
            error=f"{text[0].upper()}{text[1:]} (step {k + 1} failed before it: "
            f"{failed.result.failure}).",
            failure=OUT_OF_REACH,
            problems=(error.problem,),
        )
        return _Planned(res)

    def other_ways(self, k: int, failed: _Planned, cure: Cure) -> _Planned:
        """Step ``k`` failed the way it was planned (as given): plan it its other ways (a
        grasp turned half a turn) from the same scene; with the reach search (the last but
        one cure) each of its ways again, a failing motion allowed the reach search
        (:mod:`uamkit.planning.reach`: toward a goal state it finds among many thousands, and
        a retreat turned where straight back is out of reach). The first that plans, else
        ``failed`` with what was tried and the problems those tries failed on."""
        step, reach = self.task.steps[k], cure.reach
        how = "with the reach search" if reach else "another way"
        before = "before it" if reach else "as given it failed"
        spent = failed.result.planning_time_s
        for way in range(0 if reach else 1, ways(step, self.task)):
            self.say(f"  step {step.index + 1} failed; planning it {how}")
            again = self.plan_step(self.scenes[k], step, way=way, reach=reach)
            spent += again.result.planning_time_s
            if again.result.success:
                note = f"planned {how} ({before}: {failed.result.failure})"
                return again.timed(spent, notes=(*again.result.notes, note), strategy=cure.strategy)
            failed = failed.failed_too(how, again)
        return failed.timed(spent)

    def backtrack(self, k: int, failed: _Planned, cure: Cure) -> _Planned:
        """Step ``k`` failed from where step ``k - 1`` left the robot: plan step ``k - 1``
        again, first (a grasp, where the short reach search found a goal state of step ``k``
        that needs a hold; not with the reach search) at that hold (and where step ``k`` then
        fails on its path, at that hold toward other end states), then (for a failure on the
        path) toward other end states, then its other ways (a grasp turned), and step ``k``
        from each. The first that plans (with the results before step ``k`` and the
        scene it starts from, as planned again), else ``failed`` with what was tried."""
        task, reach = self.task, cure.reach
        prev, step, was = task.steps[k - 1], task.steps[k], self.results[k - 1]
        seg = _defining_segment(was)
        ends = [seg.waypoints[-1].copy()]
        spent = failed.result.planning_time_s
        # (how, the way, whether away from the end states known, the hold): other end states
        # first, done the same way (what planned before other ways were tried plans the same)
        hold = None if reach else self.verdicts.hold_for(self.scenes[k - 1], k, prev)
        tries: list[tuple[str, int, bool, pin.SE3 | None]] = []
        if hold is not None:  # first, the grasp before held as a goal state of this step needs
            tries.append((HELD_AS_NEEDED, was.way, False, hold))
        if failed.result.failure in _PATH_FAILURES:
            tries += [(OTHER_END, was.way, True, None)] * BACKTRACKS
        tries += [(OTHER_WAY, w, False, None) for w in range(ways(prev, task)) if w != was.way]
        done_how: set[str] = set()
        problems = failed.result.problems
        exhausted: set[bool] = set()  # (held as needed or not) no other end state to try
        attempt = 0
        held_ends: list[np.ndarray] = []  # the end states of the grasp held as needed
        for i, (how, way, away, at) in enumerate(tries):
            held = at is not None
            if away and held in exhausted:
                continue
            attempt += 1
            self.say(f"  step {k + 1} failed from there; planning step {k} {how}")
            avoid = {seg.name: tuple(held_ends if held else ends)} if away else {}
            again = self.plan_step(self.scenes[k - 1], prev, avoid, way, hold=at, ask=False)
            spent += again.result.planning_time_s
            done_how.update(h for h in (HELD_AS_NEEDED, OTHER_END, OTHER_WAY) if h in how)
            if not again.result.success:
                if away:
                    exhausted.add(held)
                continue
            new_results = list(self.before[k - 1])
            if again.loose:
                _attach_loose(new_results, again.loose)
            new_results.append(again.result)
            done = self.plan_step(again.scene, step, reach=reach)  # type: ignore[arg-type]
            spent += done.result.planning_time_s
            if done.result.success:
                note = f"planned after step {k} was planned again {how} ({attempt})" + (
                    ", with the reach search" if reach else ""
                )
                done = done.timed(  # with the tries that failed, as the other cures count
                    spent,
                    notes=(*done.result.notes, note),
                    backtracks=attempt,
                    strategy=cure.strategy,
                )
                return dataclasses.replace(done, before=tuple(new_results), start=again.scene)
            problems += done.result.problems
            end = _defining_segment(again.result).waypoints[-1].copy()
            if held:
                held_ends.append(end)
                if len(held_ends) == 1 and done.result.failure in _PATH_FAILURES:
                    # this step's goal is there, not its path from that end state: the same
                    # hold toward other end states, before the other cures
                    tries[i + 1 : i + 1] = [(f"{how}, {OTHER_END}", way, True, at)] * BACKTRACKS
            elif away:
                ends.append(end)
        hows = " and ".join(h for h in (HELD_AS_NEEDED, OTHER_END, OTHER_WAY) if h in done_how)
        tried = f" (step {k} was planned again {hows}; step {k + 1} still failed)" if hows else ""
        return failed.timed(spent, error=(failed.result.error or "") + tried, problems=problems)


def plan_steps(
    task: TaskSpec,
    progress: Progress | None = None,
    resume: tuple[TaskPlan, int] | None = None,
    cures: tuple[Cure, ...] = CURES,
    look_ahead: bool = True,
) -> TaskPlan:
    """Plan every step in order; a failed step stops the task (and is reported, not raised).
    ``resume`` = (an earlier plan, m): its first m steps are this task's (the same steps in
    the same scenes), so they are taken as it planned them and planning starts at step m.
    ``cures``: those tried on a failed step (default all; the task planner tries its other
    sequences before them). ``look_ahead``: before curing a failed step, ask whether a later
    step is out of reach however the steps before it are done (the task planner, which learns
    from the step that failed, does not).

    A step that fails in a way another start could cure is cured by :data:`CURES`, in order:
    the step before planned again and this one from there (toward other end states of the
    step before, up to :data:`BACKTRACKS` of them, then its other ways: a grasp turned half
    a turn, which also cures a goal blocked by how the object is held); this step its own
    other ways; each of its ways with the reach search; last the step before planned again
    as before, this step with the reach search. Each cure comes after those before it, so
    what planned without it plans the same; each step's result says which planned it
    (:attr:`StepResult.strategy`).

    Before any cure, a failed step's goal is put to the short reach search relaxed to
    everything the cures could change (:mod:`uamkit.tasks.reach`; also asked where the goal
    sampler of the step's own motion finds no goal state clear of obstacles, before its
    attempts): where it finds no goal state the step fails at once as :data:`OUT_OF_REACH`;
    where it finds one that needs a hold, the backtrack first plans the grasp before at that
    hold (:data:`HELD_AS_NEEDED`). Where the failed step's goal is within reach, the later
    steps' goals are put to it too, each on the scene the steps before it leave whatever way
    they are done (:func:`uamkit.tasks.reach.predicted_scenes`): where one is out of reach,
    the task fails there at once, its steps between not planned."""
    say = progress or (lambda _m: None)
    platform = robot_platform(task)
    seq = _Sequence(task, platform, say, cures, look_ahead)
    t_all = time.perf_counter()
    n = len(task.steps)
    first = 0
    if resume is not None and resume[1] > 0:
        earlier, first = resume
        if not first < len(earlier.marks):
            raise UamkitError(f"cannot resume at step {first}: the earlier plan has no mark there")
        seq.resume(earlier.marks[first], earlier.marks[:first])
        say(f"steps 1-{first} as planned before")
    for k, step in enumerate(task.steps[first:], start=first):
        say(f"planning step {step.index + 1}/{n}: {step.name} ({step.action})")
        seq.mark()
        done = seq.plan(k)
        if not done.result.success:
            seq.results.append(done.result)
            say(f"  step {step.index + 1} failed: {done.result.error}")
            break
        seq.accept(done)
        say(
            f"  done in {done.result.planning_time_s:.2f} s, "
            f"min clearance {seq.results[-1].min_clearance_m * 1000:.1f} mm"
        )
    results = tuple(seq.results)
    ok = len(results) == n and all(r.success for r in results)
    elapsed = time.perf_counter() - t_all
    return TaskPlan(task, platform, results, tuple(seq.scenes), elapsed, ok, marks=tuple(seq.marks))


class _Verdicts:
    """The short reach search's verdict on each step's goal (:func:`uamkit.tasks.reach.
    step_reach`), made at most once a step: it does not depend on how the steps before are
    done, which is all the cures change."""

    def __init__(self, task: TaskSpec, platform: PlatformModel) -> None:
        self.task, self.platform = task, platform
        self.known: dict[int, StepReach | None] = {}
        # the later steps' verdicts on their predicted scenes (uamkit.tasks.reach), once asked
        self.ahead: dict[int, Scene] | None = None
        self.ahead_known: dict[int, StepReach | None] = {}

    def get(self, scene: Scene, k: int) -> StepReach | None:
        """Step ``k``'s verdict (from ``scene``, the scene before it, the first time)."""
        if k not in self.known:
            self.known[k] = step_reach(self.task, self.platform, scene, k)
        return self.known[k]

    def error(self, scene: Scene, k: int) -> PlanningError | None:
        """Where step ``k`` is out of reach: the error saying so (its problem the relaxed
        one, for a longer search to confirm), else None."""
        return self._error(k, self.get(scene, k))

    def later(self, start: Scene, k: int) -> tuple[int, PlanningError] | None:
        """The first step after ``k`` whose goal is out of reach however the steps before it
        are done, judged on its predicted scene (:func:`uamkit.tasks.reach.predicted_scenes`,
        from ``start``, the task's), and the error saying so; None where none is."""
        if self.ahead is None:
            self.ahead = predicted_scenes(self.task, start)
        for i, scene in self.ahead.items():
            if i <= k:
                continue
            if i not in self.ahead_known:
                self.ahead_known[i] = step_reach(self.task, self.platform, scene, i)
            error = self._error(i, self.ahead_known[i])
            if error is not None:
                return i, error
        return None

    def _error(self, k: int, reach: StepReach | None) -> PlanningError | None:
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


__all__ = ["StepResult", "TaskPlan", "check_task", "plan_steps", "robot_platform"]
