"""Goal-level tasks: the steps found by a task planner, with motion feedback.

:func:`plan_goals` turns a task's goals (:mod:`uamkit.tasks.goals`) into a PDDL problem
(:class:`uamkit.tasks.symbolic.Abstraction`), asks Fast Downward for the shortest sequence of
symbolic actions, turns it into steps and plans their motions (:func:`uamkit.tasks.runner.
plan_steps`, with its cures). Where a step's motion fails, the action it came from is taken
out of what the task planner may use (this grasp of this object, this placement, this joint
value: :meth:`~uamkit.tasks.symbolic.Abstraction.blocker`) and it plans again, up to
:attr:`~uamkit.tasks.goals.TaskPlannerOptions.rounds` rounds; the steps a new sequence shares
with the one before are not planned again. Each round is recorded (:class:`TaskRound`).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from uamkit.errors import ScenarioError
from uamkit.tasks.goals import GoalSet, Hover
from uamkit.tasks.runner import CURES, TaskPlan, check_task, plan_steps, robot_platform
from uamkit.tasks.steps import TaskSpec
from uamkit.tasks.symbolic import Abstraction, Fact, SymbolicAction, solve

Progress = Callable[[str], None]


@dataclass(frozen=True)
class TaskRound:
    """One round of the task planner: its symbolic plan, the steps it became (how many
    taken as the round before planned them), the time of each planner, and, where a step
    failed, which and what was learnt."""

    index: int
    actions: tuple[str, ...]
    steps: tuple[str, ...]
    task_planning_time_s: float
    cures: bool = False  # whether its motions were planned with the sequence planner's cures
    motion_planning_time_s: float = 0.0
    reused_steps: int = 0
    failed_step: int | None = None
    error: str | None = None
    learnt: str | None = None
    problem: str = field(default="", repr=False)  # the PDDL problem it solved

    def to_dict(self) -> dict[str, Any]:
        """As ``summary.json`` has it (the PDDL problem aside: ``task.pddl``)."""
        out = dataclasses.asdict(self)
        del out["problem"]
        return out


def plan_goals(task: TaskSpec, progress: Progress | None = None) -> TaskPlan:
    """Plan a goal-level task (``task.goals``): a sequence from the task planner, its steps'
    motions, and, where a motion fails, the sequence planned again without that action.

    Motions are first planned without the sequence planner's cures (:data:`uamkit.tasks.
    runner.CURES`), so that the task planner's other sequences (another surface, another
    grasp) are tried before the slow cures of one; what such a round learns is tentative.
    Where no sequence avoids it, the tentative facts are dropped and the rounds after plan
    with every cure, and learn for good. Returns the plan of the last round (its
    :attr:`~uamkit.tasks.runner.TaskPlan.rounds` say how it came); raises
    :class:`ScenarioError` where no sequence of actions can meet the goals at all (before
    any motion)."""
    if task.goals is None:
        raise ScenarioError(f"{task.source or task.name}: the task has no goals")
    say = progress or (lambda _m: None)
    goals: GoalSet = task.goals
    t_all = time.perf_counter()
    scene = check_task(dataclasses.replace(task, steps=()), robot_platform(task))
    world = Abstraction(goals, scene, task.name)
    search = _Search(world)
    for r in range(goals.options.rounds):
        problem = world.problem(search.blocked)
        found = solve(problem, goals.options.search)
        if found.actions is None:
            if not search.earlier:
                raise ScenarioError(_no_sequence(task, world, search.blocked))
            search.rounds.append(
                TaskRound(
                    r,
                    (),
                    (),
                    found.time_s,
                    search.cures,
                    error="no other sequence",
                    problem=problem.pddl(),
                )
            )
            if search.escalate(say):
                continue
            break
        actions = found.actions
        steps, origin = world.steps(list(actions), goals.planner)
        say(f"task plan {r + 1}: {' '.join(str(a) for a in actions) or '(nothing to do)'}")
        earlier, reuse = search.resume_from(actions, origin)
        plan = plan_steps(
            dataclasses.replace(task, steps=steps),
            progress,
            resume=(earlier, reuse) if earlier is not None and reuse else None,
            cures=CURES if search.cures else (),
            look_ahead=False,
        )
        done = TaskRound(
            r,
            tuple(str(a) for a in actions),
            tuple(s.name for s in steps),
            found.time_s,
            search.cures,
            plan.planning_time_s,
            reuse,
            problem=problem.pddl(),
        )
        search.earlier.append((plan, actions))
        if not search.failed(plan, actions, origin, done, say):
            break
    plan = search.earlier[-1][0]
    total = time.perf_counter() - t_all
    if not plan.success:
        learnt = frozenset(search.firm | search.tentative)
        plan = _explained(plan, world, learnt, goals, search.rounds)
    return dataclasses.replace(plan, rounds=tuple(search.rounds), planning_time_s=total)


class _Search:
    """The task planner's rounds so far: the plans and sequences tried, what was learnt
    (tentatively, without the cures; for good, with them) and whether the cures are on."""

    def __init__(self, world: Abstraction):
        self.world = world
        self.tentative: set[Fact] = set()
        self.firm: set[Fact] = set()
        self.cures = False
        self.rounds: list[TaskRound] = []
        self.earlier: list[tuple[TaskPlan, tuple[SymbolicAction, ...]]] = []

    @property
    def blocked(self) -> frozenset[Fact]:
        """The actions the task planner may not use now."""
        return frozenset(self.firm if self.cures else self.firm | self.tentative)

    def escalate(self, say: Progress) -> bool:
        """Turn the cures on (dropping what was learnt without them); False where they are
        on already."""
        if self.cures:
            return False
        self.cures = True
        say("  no other sequence; planning again with every cure")
        return True

    def resume_from(
        self, actions: tuple[SymbolicAction, ...], origin: tuple[int, ...]
    ) -> tuple[TaskPlan | None, int]:
        """The earlier plan that shares the most first steps with ``actions`` (whose steps
        came from the actions ``origin`` says), and how many."""
        best: tuple[TaskPlan | None, int] = (None, 0)
        for plan, before in self.earlier:
            n = _shared_steps(plan, before, actions, origin)
            if n > best[1]:
                best = (plan, n)
        return best

    def failed(
        self,
        plan: TaskPlan,
        actions: tuple[SymbolicAction, ...],
        origin: tuple[int, ...],
        done: TaskRound,
        say: Progress,
    ) -> bool:
        """Record a round; where its plan failed, learn from it. Whether to plan again."""
        failed = plan.failed_step
        if plan.success or failed is None:
            self.rounds.append(done)
            return False
        fact = _learn(self.world, actions, origin, failed.index)
        learnt = self.world.words(fact) if fact is not None else None
        self.rounds.append(
            dataclasses.replace(done, failed_step=failed.index, error=failed.error, learnt=learnt)
        )
        if fact is None or fact in self.blocked:
            return self.escalate(say)
        say(f"  learnt: {learnt}; planning the task again")
        (self.firm if self.cures else self.tentative).add(fact)
        return True


def _shared_steps(
    plan: TaskPlan,
    before: tuple[SymbolicAction, ...],
    actions: tuple[SymbolicAction, ...],
    origin: tuple[int, ...],
) -> int:
    """How many first steps of the sequence ``actions`` an earlier ``plan`` (of the
    sequence ``before``) planned as they are: the steps of the actions both begin with, up
    to the step it stopped at (the last it has a mark for)."""
    same = 0
    while same < min(len(before), len(actions)) and before[same] == actions[same]:
        same += 1
    steps = sum(1 for i in origin if i < same)
    return min(steps, len(plan.marks) - 1)


def _learn(
    world: Abstraction, actions: tuple[SymbolicAction, ...], origin: tuple[int, ...], step: int
) -> Fact | None:
    """What the failure of step ``step`` says about the action it came from."""
    i = origin[step] if step < len(origin) else len(actions)
    return world.blocker(actions[i]) if i < len(actions) else None


def _unmet(world: Abstraction, blocked: frozenset[Fact], goals: GoalSet) -> list[str]:
    """The goals that cannot be met even alone, with what is known (blocked)."""
    out = []
    for g, fact in zip(
        (g for g in goals.goals if not isinstance(g, Hover)), world.goal, strict=True
    ):
        if solve(world.problem(blocked, [fact]), "satisficing").actions is None:
            out.append(str(g))
    return out


def _no_sequence(task: TaskSpec, world: Abstraction, blocked: frozenset[Fact]) -> str:
    unmet = _unmet(world, blocked, world.goals)
    which = (
        f"these goals cannot be met by any sequence of the actions: {'; '.join(unmet)}"
        if unmet
        else "the goals cannot all be met together by any sequence of the actions"
    )
    return (
        f"{task.source or task.name}: {which} (check what the objects' models declare: handles "
        "of the joints that give access, surfaces, containers, receptacles and plugs)"
    )


def _explained(
    plan: TaskPlan,
    world: Abstraction,
    blocked: frozenset[Fact],
    goals: GoalSet,
    rounds: list[TaskRound],
) -> TaskPlan:
    """The failed plan, its failed step's error followed by which goals could not be met."""
    failed = plan.failed_step
    if failed is None:
        return plan
    learnt = "; ".join(world.words(f) for f in sorted(blocked, key=str)) or "nothing"
    unmet = _unmet(world, blocked, goals) if blocked else []
    which = f"cannot be met: {'; '.join(unmet)}" if unmet else "were not all met"
    text = f"{failed.error} After {len(rounds)} task plan(s) the goals {which} (learnt: {learnt})."
    steps = tuple(dataclasses.replace(s, error=text) if s is failed else s for s in plan.steps)
    return dataclasses.replace(plan, steps=steps)


__all__ = ["TaskRound", "plan_goals"]
