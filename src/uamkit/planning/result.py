"""Results of planning and verification."""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Violation:
    """One failed check: what, where (waypoint index; fractions lie between waypoints), how much."""

    kind: str  # "collision" | "limit" | "chain" | "goal" | "step"
    waypoint: float
    where: str  # link pair, joint or goal name
    value: float
    bound: float

    def describe(self) -> str:
        """One line for error messages."""
        return (
            f"{self.kind} at waypoint {self.waypoint:.3g} ({self.where}): "
            f"{self.value:.4g} vs bound {self.bound:.4g}"
        )


@dataclass(frozen=True)
class VerificationReport:
    """The independent verifier's verdict on a trajectory."""

    ok: bool
    min_clearance_m: float
    min_clearance_pair: str
    max_chain_error: float
    max_goal_ratio: float  # max |r_i| / tol_i at the final waypoint
    samples: int
    violations: tuple[Violation, ...] = ()

    def summary(self) -> str:
        """The first violations, or a success line."""
        if self.ok:
            return f"verified: min clearance {self.min_clearance_m * 1000:.1f} mm over {self.samples} samples"
        order = {"goal": 0, "collision": 1, "chain": 2, "limit": 3, "step": 4}
        first = sorted(
            self.violations, key=lambda v: (order.get(v.kind, 9), -abs(v.bound - v.value))
        )
        kinds = sorted({v.kind for v in self.violations}, key=lambda k: order.get(k, 9))
        return f"{len(self.violations)} violation(s) ({', '.join(kinds)}); worst: " + "; ".join(
            v.describe() for v in first[:3]
        )


class Round(enum.StrEnum):
    """The planner's rounds on one motion (:func:`uamkit.planning.solver.plan`), in the order
    they are tried; a plan records the one that verified it. The budgets are the options'."""

    ROOMY = "roomy"  # one attempt keeping 25 mm where it can (small safety distances only)
    SEEDS = "seeds"  # toward the IK's goal state, 1 + restarts seeds in order of violation
    OTHER_GOALS = "other goal states"  # 1 + restarts attempts toward the goal sampler's others
    REACH = "reach search"  # toward a goal state the reach search finds among thousands
    ELSEWHERE = "another end state"  # asked to end away from given states: the sampler's others
    WARM = "warm start"  # re-optimized from a trajectory planned before (replan)
    WIDENED = "widened"  # the plan re-optimized with the world's margin where its ends allow


@dataclass
class SolverStats:
    """Where a solve spent its time (s), and how many QPs it solved."""

    linearize_s: float = 0.0
    qp_s: float = 0.0
    merit_s: float = 0.0
    ik_s: float = 0.0
    seed_s: float = 0.0
    qp_calls: int = 0


@dataclass(frozen=True)
class PlanResult:
    """A solved (and verified) action: waypoints, statistics and the verifier's report."""

    name: str
    success: bool
    status: str
    joint_names: tuple[str, ...]
    trajectory: np.ndarray  # (T, n)
    iterations: int
    cost: float
    max_violation: float
    min_clearance_m: float
    solve_time_s: float
    attempts: int
    verification: VerificationReport
    stats: SolverStats = field(default_factory=SolverStats)
    round: Round = Round.SEEDS  # the round whose attempt this is

    def as_dict(self) -> dict[str, object]:
        """JSON-ready statistics (without the waypoints)."""
        return {
            "name": self.name,
            "success": self.success,
            "status": self.status,
            "iterations": self.iterations,
            "cost": self.cost,
            "max_constraint_violation": self.max_violation,
            "min_clearance_m": self.min_clearance_m,
            "planning_time_s": self.solve_time_s,
            "attempts": self.attempts,
            "round": self.round.value,
        }
