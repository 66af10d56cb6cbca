"""Planning one action: attempts from the seeds in order, the independent verifier's verdict
on each, refinements where it finds collisions between the optimizer's samples, and a
:class:`PlanningError` with a hint when no attempt verifies.

The optimizer itself is :mod:`uamkit.planning.scp` (its QP back end :mod:`uamkit.planning.qp`),
its seeds :mod:`uamkit.planning.seeding`, the verifier :mod:`uamkit.planning.verify`.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

import numpy as np

from uamkit.errors import Failure, PlanningError
from uamkit.planning.goals import JointGoal
from uamkit.planning.ik import IKResult
from uamkit.planning.problem import TrajOptProblem
from uamkit.planning.reach import GoalReach, goal_reach
from uamkit.planning.result import PlanResult, Round, VerificationReport
from uamkit.planning.scp import NEARLY_FEASIBLE, SequentialConvexSolver
from uamkit.planning.seeding import (
    initial_trajectory,
    ordered_seeds,
    other_goal_seeds,
    other_goals,
)
from uamkit.planning.verify import AttitudeLimits, verify_trajectory

__all__ = ["initial_trajectory", "plan", "replan", "verify_problem", "warm_seed"]

MAX_REFINEMENTS = 3


def verify_problem(problem: TrajOptProblem, X: np.ndarray) -> VerificationReport:
    """The independent dense check of ``X`` against ``problem`` (its safety distances, goals, limits)."""
    o = problem.options
    return verify_trajectory(
        problem.vkc,
        X,
        problem.goals,
        o.safety_distance_m,
        pair_safety=problem.pair_safety,
        substeps=o.verify_substeps,
        max_step=problem.max_step(),
        attitude=AttitudeLimits.of(o),
    )


def _refine(solver: SequentialConvexSolver, report: VerificationReport) -> bool:
    """Add the verifier's colliding in-between samples to the optimizer's; False if none is new."""
    added = False
    for v in report.violations:
        if v.kind != "collision":
            return False
        t = int(np.floor(v.waypoint)) + 1
        s = round(float(v.waypoint) - (t - 1), 6)
        if 0.0 < s < 1.0 and t < solver.T and s not in solver.fractions[t]:
            solver.fractions[t].append(s)
            added = True
    return added


@dataclasses.dataclass(frozen=True, eq=False)
class _Attempt:
    """One attempt's outcome: the trajectory, its remaining violation and the verdict."""

    X: np.ndarray
    iterations: int
    violation: float
    report: VerificationReport
    round: Round = Round.SEEDS

    @property
    def score(self) -> float:
        """Lower is better: the verifier's violations, then the optimizer's."""
        return len(self.report.violations) + self.violation


def _attempt(solver: SequentialConvexSolver, seed: np.ndarray) -> _Attempt:
    """Optimize from ``seed``, verify, and refine where the verifier found collisions between
    the optimizer's samples (warm-started with the new samples)."""
    problem = solver.p
    solver.fractions = solver.initial_fractions(seed)
    X, it, viol, state = solver.optimize(seed)
    total = it
    report = verify_problem(problem, X)
    for _ in range(MAX_REFINEMENTS):
        if report.ok or viol > NEARLY_FEASIBLE or not _refine(solver, report):
            break
        X, it, viol, state = solver.optimize(X, state)
        total += it
        report = verify_problem(problem, X)
    return _Attempt(X, total, float(viol), report)


def _result(
    solver: SequentialConvexSolver, best: _Attempt, iterations: int, attempts: int, t_start: float
) -> PlanResult:
    """The plan result of attempt ``best`` (of ``attempts``, ``iterations`` in all)."""
    problem, report = solver.p, best.report
    return PlanResult(
        name=problem.name,
        success=report.ok,
        status="success" if report.ok else "failed",
        joint_names=problem.vkc.joint_names,
        trajectory=best.X,
        iterations=iterations,
        cost=problem.cost(best.X),
        max_violation=best.violation,
        min_clearance_m=report.min_clearance_m,
        solve_time_s=time.perf_counter() - t_start,
        attempts=attempts,
        verification=report,
        stats=dataclasses.replace(solver.stats),
        round=best.round,
    )


def _attitude_excess(solver: SequentialConvexSolver, ik: IKResult) -> float:
    """How far the IK's goal state is beyond the attitude limits (their terms; 0 within)."""
    if not solver.attitude:
        return 0.0
    solver.ev.at(ik.q, jacobians=False)
    return float(solver.attitude_violation(solver.ev.data, solver.T - 1))


def _attitude_hint(solver: SequentialConvexSolver, ik: IKResult) -> str:
    """Where the IK's goal state, clear of obstacles, is outside the attitude limits the path
    must keep (the IK does not see them): the hint, else ''."""
    excess = _attitude_excess(solver, ik)
    if excess <= 1e-6:
        return ""
    o = solver.p.options
    limits = ", ".join(
        f"{name} {value:g}"
        for name, value in (
            ("max_generator_twist_rad", o.max_generator_twist_rad),
            ("max_tilt_rad", o.max_tilt_rad),
            ("max_generator_tilting_rad", o.max_generator_tilting_rad),
        )
        if value is not None
    )
    return (
        f" The goal state found is clear of obstacles but outside the attitude limits ({limits}; "
        f"{excess:.2f} beyond them in their terms): the plan stops where the limits let it, "
        "short of the goal. A goal nearer the platform's reach, or larger limits in [planner] "
        "where the platform flies them, may plan."
    )


def _failure_hint(
    solver: SequentialConvexSolver, ik: IKResult, report: VerificationReport | None = None
) -> tuple[str, Failure | None]:
    """What the goal's IK says about a failure (and, for a ``report`` ending short of the
    goal, the attitude limits at the IK's goal state): a hint and, where it decides, the
    category."""
    problem = solver.p
    if problem.goals and not ik.converged and solver.goal_blockers:
        a, b, depth = solver.goal_blockers[0]
        names = ", ".join(g.name for g in problem.goals)
        more = len(solver.goal_blockers) - 1
        return (
            f" No collision-free configuration reaches the goal ({names}): of "
            f"{solver.goal_samples} goal configurations sampled, the best still has {a} / {b} "
            f"{1000 * depth:.0f} mm short of their clearance"
            + (f" (and {more} more pair(s))" if more else "")
            + "; something is in the way.",
            Failure.GOAL_BLOCKED,
        )
    if problem.goals and not ik.converged and ik.goal_error <= 1.0:
        names = ", ".join(g.name for g in problem.goals)
        return (
            f" The IK meets the goal ({names}) but cannot close the chain there (closure error "
            f"{1000 * ik.chain_error:.1f} mm): from this grasp the object does not reach it.",
            Failure.GOAL_UNREACHABLE,
        )
    if problem.goals and not ik.converged:
        names = ", ".join(g.name for g in problem.goals)
        return (
            f" No configuration within the joint limits meets the goal ({names}): the closest is "
            f"{ik.goal_error:.3g} x its tolerance away.",
            Failure.GOAL_UNREACHABLE,
        )
    if problem.goals and ik.min_distance_margin < 0:
        return (
            " Every configuration found for the goal is in collision (is the goal inside an obstacle?).",
            Failure.GOAL_IN_COLLISION,
        )
    if report is not None and problem.goals and any(v.kind == "goal" for v in report.violations):
        hint = _attitude_hint(solver, ik)
        if hint:
            return hint, Failure.GOAL_BEYOND_ATTITUDE
    return "", None


# the verifier's kinds of violation, the most telling first
_KIND_ORDER = (Failure.GOAL, Failure.COLLISION, Failure.CHAIN, Failure.LIMIT, Failure.STEP)
# below this safety distance plus buffer, the first attempt keeps this much where it can: a
# flying robot tracks its plan to some millimetres, and near an edge the optimizer's last
# millimetres of violation take it many iterations
ROOMY_MARGIN_M = 0.025


def failure_category(report: VerificationReport) -> Failure:
    """The kind of constraint a failed plan leaves violated, the most telling first."""
    kinds = {v.kind for v in report.violations}
    for kind in _KIND_ORDER:
        if kind.value in kinds:
            return kind
    return Failure.ATTITUDE if kinds & {"twist", "tilting", "tilt"} else Failure.PLANNING


def _short_of_goal(attempt: _Attempt) -> bool:
    """Whether an attempt ends off its goal (the verifier's goal check)."""
    return any(v.kind == "goal" for v in attempt.report.violations)


REACHED_BUFFER_M = 0.001  # the optimizer's buffers toward a goal state the reach search found
REACHED_ATTITUDE_BUFFER_RAD = 0.002


def _reach_hint(verdict: GoalReach | None) -> str:
    """What the third round's reach search said, for the error (where it ran)."""
    if verdict is None or verdict.reachable is None:
        return ""
    if verdict.reachable:
        return (
            " (The reach search found a goal state clear of obstacles and within the attitude "
            "limits, but no path to it verified.)"
        )
    said = verdict.verdict()
    return f" The reach search finds none either: {said}."


def _clear_goal_state(goal_states: list[IKResult]) -> bool:
    """Whether the IK found a goal state clear of collision (they come that one first)."""
    return (
        bool(goal_states) and goal_states[0].converged and goal_states[0].min_distance_margin >= 0
    )


def _plan_to_state(problem: TrajOptProblem, q: np.ndarray) -> PlanResult:
    """``problem`` with its end held near ``q`` (every free joint within :data:`AVOID_PIN`)
    as one more goal, planned without a further reach round. ``q`` meets the verifier's
    bounds, not the optimizer's buffers inside them: the optimizer keeps smaller ones there
    (its attitude buffer at the last waypoint only, where no in-between sample follows)."""
    free = [j for j in problem.vkc.joint_names if j not in problem.fixed_joints]
    there = JointGoal(
        {j: float(q[problem.vkc.index(j)]) for j in free}, AVOID_PIN, "a goal state reached"
    )
    options = dataclasses.replace(
        problem.options,
        planning_buffer_m=min(problem.options.planning_buffer_m, REACHED_BUFFER_M),
        attitude_end_buffer_rad=min(
            problem.options.attitude_buffer_rad, REACHED_ATTITUDE_BUFFER_RAD
        ),
    )
    sub = dataclasses.replace(
        problem, goals=(*problem.goals, there), avoid_goals=(), options=options
    )
    result = plan(sub, reach=False)
    return dataclasses.replace(result, name=problem.name)


def _two_rounds(
    solver: SequentialConvexSolver, unreachable: Callable[[], PlanningError | None] | None
) -> tuple[list[_Attempt], list[IKResult]]:
    """:func:`plan`'s first two rounds: the attempts (the last verified where one did) and the
    goal states of the first."""
    problem = solver.p
    attempts: list[_Attempt] = []
    o = problem.options
    if o.safety_distance_m + o.planning_buffer_m < ROOMY_MARGIN_M - 1e-9:
        # a small safety distance: first an attempt (goal state, seed and optimizer) keeping
        # ROOMY_MARGIN_M where it can, verified at the distance asked for
        solver.ev.set_buffer(ROOMY_MARGIN_M - o.safety_distance_m)
        _, roomy = ordered_seeds(solver)
        if roomy:
            attempts.append(dataclasses.replace(_attempt(solver, roomy[0][1]), round=Round.ROOMY))
        solver.ev.set_buffer(o.planning_buffer_m)
    goal_states: list[IKResult] = []
    scored: list[tuple[str, np.ndarray]] = []
    if not (attempts and attempts[-1].report.ok):
        goal_states, scored = ordered_seeds(solver)
        if unreachable is not None and goal_states and not _clear_goal_state(goal_states):
            error = unreachable()
            if error is not None:
                raise error
    for _name, seed in scored[: 1 + o.restarts]:
        attempts.append(_attempt(solver, seed))
        if attempts[-1].report.ok:
            break
    if attempts and not attempts[-1].report.ok and o.restarts > 0:
        # a second round toward other goal states (a goal state the first round's seeds all
        # share can be the trouble: reachable alone, blocked at the end of any path)
        for _name, seed in other_goal_seeds(solver, goal_states)[: 1 + o.restarts]:
            attempts.append(dataclasses.replace(_attempt(solver, seed), round=Round.OTHER_GOALS))
            if attempts[-1].report.ok:
                break
    return attempts, goal_states


def plan(
    problem: TrajOptProblem,
    *,
    reach: bool = True,
    unreachable: Callable[[], PlanningError | None] | None = None,
) -> PlanResult:
    """Solve and verify ``problem``; raises :class:`PlanningError` when no attempt verifies.

    The goal state comes from IK (see :mod:`uamkit.planning.seeding`); the straight-line seed
    is tried first unless it is badly in collision, in which case the seeds are tried in order
    of their initial violation (detours first), up to ``1 + options.restarts`` attempts;
    then toward other goal states of the goal sampler; then, where every attempt ends short
    of the goal and ``reach``, toward a goal state the reach search finds
    (:func:`uamkit.planning.reach.goal_reach`). A motion planned on its own tries all three
    rounds; the sequence planner plans each step's motions with ``reach`` off first and asks
    for it as one of its later strategies (:data:`uamkit.tasks.runner.CURES`), so that what
    plans without the reach search plans the same.

    ``unreachable``: asked where the goal sampler finds no goal state clear of obstacles,
    before any attempt (one clear but beyond the attitude limits is common in plans that
    succeed: the goal sampler does not see the limits, the optimizer does); an error it
    returns (the goal is out of reach, by a wider search than this problem's) is raised at
    once instead of the attempts.
    """
    if problem.avoid_goals:
        return _plan_elsewhere(problem)
    t_start = time.perf_counter()
    solver = SequentialConvexSolver(problem)
    attempts, goal_states = _two_rounds(solver, unreachable)
    if not attempts:
        raise PlanningError(f"planning '{problem.name}': no seed trajectory", problem=problem)
    best = min(attempts, key=lambda a: a.score)  # the first of equals
    verdict: GoalReach | None = None
    if (
        reach
        and not best.report.ok
        and problem.options.restarts > 0
        and (_short_of_goal(best) or not _clear_goal_state(goal_states))
    ):
        # a third round: the goal states of the first two all blocked, or all beyond the
        # attitude limits; the reach search looks among many thousands for one that is not
        verdict = goal_reach(problem)
        if verdict.reachable and verdict.state is not None:
            try:
                result = _plan_to_state(problem, verdict.state)
                return dataclasses.replace(
                    result, solve_time_s=time.perf_counter() - t_start, round=Round.REACH
                )
            except PlanningError:
                pass
    total_it = sum(a.iterations for a in attempts)
    report = best.report
    result = _result(solver, best, total_it, len(attempts), t_start)
    if not report.ok:
        hint, category = _failure_hint(solver, goal_states[0], report)
        hint += _reach_hint(verdict)
        raise PlanningError(
            f"planning '{problem.name}' failed after {len(attempts)} attempt(s), {total_it} iterations: "
            + report.summary().rstrip(".")
            + "."
            + hint,
            problem=problem,
            result=result,
            category=category or failure_category(report),
        )
    return result


def warm_seed(previous: np.ndarray, start: np.ndarray, at: float, waypoints: int) -> np.ndarray:
    """The rest of trajectory ``previous`` (waypoints x joints) from its fractional waypoint
    ``at`` on, resampled to ``waypoints``, its first waypoint moved to ``start`` and that
    offset faded out along it to none at the end (where the goal was met): the warm start of
    :func:`replan` from where the robot is now."""
    previous = np.asarray(previous, dtype=float)
    n = len(previous)
    if not 0.0 <= at <= n - 1:
        raise PlanningError(f"a warm start from waypoint {at:g} of a trajectory of {n}")
    s = np.linspace(at, n - 1, waypoints)
    k = np.arange(n)
    rest = np.stack([np.interp(s, k, previous[:, j]) for j in range(previous.shape[1])], axis=1)
    fade = np.linspace(1.0, 0.0, waypoints)[:, None]
    return rest + fade * (np.asarray(start, dtype=float) - rest[0])


def replan(problem: TrajOptProblem, warm: np.ndarray) -> PlanResult:
    """Re-optimize ``problem`` (its start: where the robot is now) from the warm start
    ``warm`` (waypoints x joints, e.g. :func:`warm_seed` of the trajectory being flown): one
    attempt, no IK, no other seeds, verified by the independent verifier as every plan is. Near
    the trajectory it came from, the optimizer starts close to its optimum and needs few
    iterations. Raises :class:`PlanningError` where the attempt does not verify (whoever flies
    keeps the trajectory it has)."""
    t_start = time.perf_counter()
    warm = np.asarray(warm, dtype=float)
    if warm.shape != (problem.T, problem.vkc.nq):
        raise PlanningError(
            f"replanning '{problem.name}': a warm start of shape {warm.shape}, expected "
            f"({problem.T}, {problem.vkc.nq})",
            problem=problem,
        )
    seed = warm.copy()
    seed[0] = problem.start
    solver = SequentialConvexSolver(problem)
    attempt = _attempt(solver, seed)
    report = attempt.report
    result = _result(
        solver, dataclasses.replace(attempt, round=Round.WARM), attempt.iterations, 1, t_start
    )
    if not report.ok:
        raise PlanningError(
            f"replanning '{problem.name}' from a warm start did not verify: "
            + report.summary().rstrip(".")
            + ".",
            problem=problem,
            result=result,
            category=failure_category(report),
        )
    return result


AVOID_PIN = 0.05  # rad or m: how near each joint ends to another goal state chosen for it


def _plan_elsewhere(problem: TrajOptProblem) -> PlanResult:
    """``problem`` toward an end state away from each of its ``avoid_goals``: the goal
    sampler's other goal states (at least ``DISTINCT_GOAL_RAD`` from those and from the IK's
    own), each in turn held as one more goal (every joint within :data:`AVOID_PIN` of it) and
    planned as usual; the first that verifies. The optimizer alone would slide back to the
    end state it found before, which is where the next step failed from."""
    solver = SequentialConvexSolver(problem)
    goal_states, _ = ordered_seeds(solver)
    others = other_goals(solver, goal_states, problem.avoid_goals)
    if not others:
        raise PlanningError(
            f"planning '{problem.name}': no goal state other than the "
            f"{len(problem.avoid_goals)} to avoid and the IK's own",
            problem=problem,
            category=Failure.GOAL,
        )
    free = [j for j in problem.vkc.joint_names if j not in problem.fixed_joints]
    failures: list[PlanningError] = []
    for qg in others:
        there = JointGoal(
            {j: float(qg[problem.vkc.index(j)]) for j in free}, AVOID_PIN, "another end state"
        )
        sub = dataclasses.replace(problem, goals=(*problem.goals, there), avoid_goals=())
        try:
            return dataclasses.replace(plan(sub, reach=False), round=Round.ELSEWHERE)
        except PlanningError as exc:
            failures.append(exc)
    err = failures[0]  # the first other goal state's, as the sampler ranked them
    # with the problem as posed (the end state pinned was this function's choice)
    raise PlanningError(str(err), problem=problem, result=err.result, category=err.category)
