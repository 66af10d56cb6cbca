"""Is a step's goal within the platform's reach at all? An exhaustive search for one goal state
that the verifier would accept at the end of a path: on the goal, the chain closed, within the
joint limits, clear of every obstacle by the problem's safety distances and within its attitude
limits (exactly: without the optimizer's buffers).

The planner looks for a goal state among a few dozen (:mod:`uamkit.planning.seeding`); this
looks among many thousands, sampled on the goal exactly (:func:`exact_goal_states`), then
IK-polishes the most promising of them, pushing out of collision and into the attitude limits
together. Where it finds none, no path can end there: the instance asks for what the
platform cannot do (a family's instance it then redraws, see :mod:`uamkit.campaign`), which is
not the planner's failure. Where it finds one, the goal is reachable and a planner failure is
the planner's. The search is a sampling one: "unreachable" means none among ``samples``
sampled and ``polish`` polished, which :class:`GoalReach` reports with the closest it came.
"""

from __future__ import annotations

from dataclasses import dataclass
from weakref import WeakKeyDictionary

import numpy as np
import pinocchio as pin

from uamkit.planning.ik import IKSettings, solve_ik
from uamkit.planning.problem import TrajOptProblem
from uamkit.planning.scp import SequentialConvexSolver
from uamkit.planning.seeding import blocking_pairs, exact_goal_states, frame_targets

REACH_SAMPLES = 20000  # goal states sampled (joint values; the base then follows from the goal)
REACH_POLISH = 40  # of which the most promising are IK-polished
GOAL_SLACK = 0.9  # the polish may use this much of each goal tolerance (the verifier: all of it)
PUSH_OUT = 0.001  # and pushes this far past the collision and attitude bounds


@dataclass(frozen=True, eq=False)
class GoalReach:
    """The verdict on one problem's goal, and the closest the search came where it found none."""

    problem: str  # the problem's name
    reachable: bool | None  # None: the search does not apply (no frame goal; several closures)
    samples: int = 0  # goal states sampled within the joint limits
    polished: int = 0
    state: np.ndarray | None = None  # a goal state found (reachable)
    # the sampled state within the attitude limits nearest to clear: its deepest pair
    # (link, link, m short of the safety distance)
    blocked_by: tuple[str, str, float] | None = None
    clear_excess: float | None = None  # the clear state nearest the attitude limits: its excess

    def summary(self) -> str:
        """One sentence: the problem, the verdict and, where unreachable, what is in the way."""
        return f"'{self.problem}': {self.verdict()}"

    def verdict(self) -> str:
        """The verdict and, where unreachable, what is in the way (without the problem's name)."""
        if self.reachable is None:
            return "the reach search does not apply to this goal"
        if self.reachable:
            return f"a goal state is within reach (of {self.samples} sampled)"
        out = (
            "no goal state is clear of obstacles and within the attitude "
            f"limits (of {self.samples} sampled on the goal, {self.polished} polished)"
        )
        if self.blocked_by is not None:
            a, b, d = self.blocked_by
            out += f"; within the limits, {a} / {b} stay {1000 * d:.0f} mm short of their clearance"
        if self.clear_excess is not None:
            out += f"; the clear ones are {self.clear_excess:.2f} beyond the attitude limits"
        elif self.samples:
            out += "; none is clear"
        return out


# verdicts with the default arguments, per problem (the planner's third round and a campaign's
# out-of-reach check ask about the same problem)
_VERDICTS: WeakKeyDictionary[TrajOptProblem, GoalReach] = WeakKeyDictionary()


def goal_reach(
    problem: TrajOptProblem,
    *,
    samples: int | None = None,
    polish: int = REACH_POLISH,
    seed: int = 0,
) -> GoalReach:
    """Search for a goal state of ``problem`` the verifier would accept (see the module):
    ``samples`` goal states (:data:`REACH_SAMPLES`; shared among the target rotations where
    the goal leaves the yaw free), the ``polish`` most promising of them IK-polished. With
    the default arguments, a problem asked about again gets the same verdict without a search."""
    default = samples is None and polish == REACH_POLISH and seed == 0
    if default and problem in _VERDICTS:
        return _VERDICTS[problem]
    verdict = _search(problem, samples, polish, seed)
    if default:
        _VERDICTS[problem] = verdict
    return verdict


def _search(problem: TrajOptProblem, samples: int | None, polish: int, seed: int) -> GoalReach:
    targets = frame_targets(problem)
    if targets is None:
        return GoalReach(problem.name, None)
    draws = max(1, (REACH_SAMPLES if samples is None else samples) // len(targets.rotations))
    solver = SequentialConvexSolver(problem)
    solver.ev.set_buffer(0.0)  # the safety distances and limits themselves, as verified
    solver.attitude = solver.attitude_terms(buffer_rad=0.0)
    states = exact_goal_states(solver, np.random.default_rng(seed), draws, slack=GOAL_SLACK)
    if not states:
        return GoalReach(problem.name, False)  # none within the joint limits
    t = solver.T - 1
    ev = solver.ev
    penetration = np.empty(len(states))
    excess = np.empty(len(states))
    n = len(states)
    for k, q in enumerate(states):
        ev.at(q, jacobians=False)
        rows = ev.collisions(False, margin=0.0)
        penetration[k] = sum(max(r.bound - r.distance, 0.0) for r in rows)
        excess[k] = solver.attitude_violation(ev.data, t)
        if penetration[k] <= 0.0 and excess[k] <= 1e-9:  # usable as it is
            return GoalReach(problem.name, True, n, 0, q)
    # the most promising to polish: by the planner's own ranking, and the least penetrating
    # within the limits, and the nearest the limits among the clear ones
    picks: list[int] = []
    for order in (
        np.argsort(100.0 * penetration + 10.0 * excess, kind="stable"),
        np.argsort(np.where(excess <= 1e-9, penetration, np.inf), kind="stable"),
        np.argsort(np.where(penetration <= 0.0, excess, np.inf), kind="stable"),
    ):
        picks += [int(k) for k in order[: polish // 3 + 1] if int(k) not in picks]
    picks = picks[:polish]

    def attitude(data: pin.Data, jacobians: bool) -> tuple[np.ndarray, np.ndarray]:
        return solver.attitude_excess(data, t, jacobians)

    for m, k in enumerate(picks, start=1):
        ik = solve_ik(
            ev,
            states[k],
            q_rest=states[k],
            attitude=attitude if solver.attitude else None,
            settings=IKSettings(goal_slack=GOAL_SLACK, push_out=PUSH_OUT),
        )
        if ik.usable:
            return GoalReach(problem.name, True, n, m, ik.q)
    within = np.flatnonzero(excess <= 1e-9)
    blocked_by = None
    if within.size:
        best = int(within[np.argmin(penetration[within])])
        blocked_by = next(iter(blocking_pairs(solver, states[best])), None)
    clear = np.flatnonzero(penetration <= 0.0)
    clear_excess = float(np.min(excess[clear])) if clear.size else None
    return GoalReach(problem.name, False, n, len(picks), None, blocked_by, clear_excess)


__all__ = ["REACH_POLISH", "REACH_SAMPLES", "GoalReach", "goal_reach"]
