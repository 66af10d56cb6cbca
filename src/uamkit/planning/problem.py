"""The trajectory-optimization problem on a VKC (Sec. IV-B) as an inspectable object.

Decision variables are the waypoints x_1..x_{T-1} (x_0 is the start state). Terms:

* objective, eq. (4): sum ||W_v (x_{t+1} - x_t)||^2 + sum ||W_a (x_{t+1} - 2 x_t + x_{t-1})||^2,
  a constant banded quadratic (:meth:`TrajOptProblem.cost_matrices`);
* chain equality, eq. (5): the chain's constrained frames stay at their world poses;
* goal, eq. (6): each goal's residual within its tolerance at x_{T-1};
* joint limits, eq. (7), as bounds; step and second-difference limits, eq. (8), as linear rows;
* collision, eqs. (9)-(10): signed distance of every checked pair at least the safety
  distance, at the waypoints and at the midpoints between them.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field
from typing import TypeVar

import numpy as np
import scipy.sparse as sp

from uamkit.errors import PlanningError
from uamkit.planning.goals import Goal
from uamkit.typed_config import check_settings, setting
from uamkit.vkc.chain import VirtualKinematicChain

PROBLEM, SCP, QP = "the problem", "the sequential convex solver", "the QP back end (PIQP)"
_HALF_PI = math.pi / 2
T = TypeVar("T")


@dataclass(frozen=True)
class PlannerOptions:
    """Settings of the VKC planner (defaults follow the authors' UAM set-up where known), in
    three groups: the problem (eqs. (4)-(10) and the attitude limits), the sequential convex
    solver and its QP back end. Each is one :func:`~uamkit.typed_config.setting`: the
    scenario's ``[planner]`` keys, their checks and the documentation's table come from it."""

    n_waypoints: int = setting(
        30, "waypoints of a motion, the start included", low=3, group=PROBLEM, key="waypoints"
    )
    weight_velocity: float = setting(5.0, "W_v of eq. (4), on every joint", low=0, group=PROBLEM)
    weight_acceleration: float = setting(
        5.0, "W_a of eq. (4), on every joint", low=0, group=PROBLEM
    )
    safety_distance_m: float = setting(
        0.02,
        "dist_safe of eqs. (9)-(10), checked densely by the verifier",
        unit="m",
        low=0,
        group=PROBLEM,
    )
    articulation_margin_m: float = setting(
        0.01,
        "an articulation's motion keeps this much more than the safety distance: the object "
        "drags on the hand, and the platform tracks it two to three times worse than in free "
        "flight",
        unit="m",
        low=0,
        high=0.1,
        group=PROBLEM,
    )
    world_margin_m: float = setting(
        0.0,
        "a free flight or a carry, once planned, is re-optimized with every pair kept this much "
        "farther than the safety distance where its start and end allow (the tracking error the "
        "world is expected to push the platform by; kept where it verifies, 0: off)",
        unit="m",
        low=0,
        high=0.1,
        group=PROBLEM,
    )
    planning_buffer_m: float = setting(
        0.005, "extra clearance the optimizer keeps at its samples", unit="m", low=0, group=PROBLEM
    )
    active_distance_m: float = setting(
        0.025,
        "pairs farther than the safety distance plus this are not linearized",
        unit="m",
        low=0,
        group=PROBLEM,
    )
    max_step_m: float = setting(
        0.15,
        "eq. (8): largest change of a prismatic joint between waypoints",
        unit="m",
        low=0,
        low_open=True,
        group=PROBLEM,
    )
    max_step_rad: float = setting(
        0.3,
        "eq. (8): largest change of a revolute joint between waypoints",
        unit="rad",
        low=0,
        low_open=True,
        group=PROBLEM,
    )
    max_second_difference_ratio: float = setting(
        0.5,
        "eq. (8): |x_{t+1} - 2 x_t + x_{t-1}| at most this times the largest step",
        low=0,
        low_open=True,
        group=PROBLEM,
    )
    chain_tolerance: float = setting(
        1e-4, "eq. (5) at the waypoints", unit="m, rad", low=0, low_open=True, group=PROBLEM
    )
    max_generator_twist_rad: float | None = setting(
        None,
        "no generator needs more gimbal twist than this to push straight up at a waypoint",
        unit="rad",
        low=0,
        high=_HALF_PI,
        low_open=True,
        high_open=True,
        none_means="no limit",
        group=PROBLEM,
    )
    max_tilt_rad: float | None = setting(
        None,
        "the body's tilt from upright at a waypoint",
        unit="rad",
        low=0,
        high=math.pi,
        low_open=True,
        high_open=True,
        none_means="no limit",
        group=PROBLEM,
    )
    max_generator_tilting_rad: float | None = setting(
        None,
        "the tilting angle each generator needs to push straight up stays within this",
        unit="rad",
        low=_HALF_PI,
        high=math.pi,
        low_open=True,
        high_open=True,
        none_means="no limit",
        group=PROBLEM,
    )
    attitude_buffer_rad: float = setting(
        0.02,
        "the optimizer keeps this inside the attitude limits",
        unit="rad",
        low=0,
        group=PROBLEM,
    )
    attitude_end_buffer_rad: float | None = setting(
        None,
        "and this at the last waypoint",
        unit="rad",
        low=0,
        none_means="the attitude buffer",
        zero_is_none=False,
        group=PROBLEM,
    )
    verify_substeps: int = setting(
        2, "verifier samples per interval (certified in between)", low=1, group=PROBLEM
    )
    max_iterations: int = setting(40, "sequential convex iterations per attempt", low=1, group=SCP)
    optimality_tolerance: float = setting(
        0.01,
        "once feasible, stop when a step improves the merit by less than this share",
        low=0,
        group=SCP,
    )
    penalty_initial: float = setting(
        100.0, "the first constraint penalty", low=0, low_open=True, group=SCP
    )
    penalty_factor: float = setting(
        10.0, "the penalty grows by this while infeasible", low=1, low_open=True, group=SCP
    )
    penalty_max: float = setting(1e5, "the largest penalty", low=0, low_open=True, group=SCP)
    trust_initial: float = setting(
        0.3, "the first trust region (joint units)", low=0, low_open=True, group=SCP
    )
    trust_min: float = setting(
        1e-4, "the trust region below which an attempt stops", low=0, low_open=True, group=SCP
    )
    trust_max: float = setting(1.0, "the largest trust region", low=0, low_open=True, group=SCP)
    restarts: int = setting(
        3,
        "further attempts from other seeds when one fails verification (each round)",
        low=0,
        group=SCP,
    )
    seed: int = setting(
        0,
        "the random stream of seeds and goal sampling (a task sets it from its seed)",
        group=SCP,
        in_files=False,
    )
    qp_eps_abs: float = setting(
        1e-7, "absolute tolerance of each sub-problem", low=0, low_open=True, group=QP
    )
    qp_eps_rel: float = setting(
        1e-7, "relative tolerance of each sub-problem", low=0, low_open=True, group=QP
    )
    qp_max_iter: int = setting(200, "iterations of each sub-problem at most", low=1, group=QP)

    def __post_init__(self) -> None:
        check_settings(self)

    @property
    def scp(self) -> ScpSettings:
        """The sequential convex solver's group of these settings."""
        return _group(ScpSettings, self)

    @property
    def qp(self) -> QpSettings:
        """The QP back end's group of these settings."""
        return _group(QpSettings, self)


@dataclass(frozen=True)
class ScpSettings:
    """What the sequential convex solver (:mod:`uamkit.planning.scp`) reads of
    :class:`PlannerOptions`: its "sequential convex solver" group, each setting as defined
    there (:attr:`PlannerOptions.scp`; a test keeps the two the same)."""

    max_iterations: int
    optimality_tolerance: float
    penalty_initial: float
    penalty_factor: float
    penalty_max: float
    trust_initial: float
    trust_min: float
    trust_max: float
    restarts: int
    seed: int


@dataclass(frozen=True)
class QpSettings:
    """What the QP back end (:mod:`uamkit.planning.qp`, PIQP) reads of
    :class:`PlannerOptions`: its "QP back end" group (:attr:`PlannerOptions.qp`)."""

    qp_eps_abs: float
    qp_eps_rel: float
    qp_max_iter: int


GROUPS = {SCP: ScpSettings, QP: QpSettings}  # PlannerOptions' groups with a view of their own


def _group(cls: type[T], options: PlannerOptions) -> T:
    return cls(**{f.name: getattr(options, f.name) for f in dataclasses.fields(cls)})  # type: ignore[arg-type]


@dataclass(frozen=True, eq=False)
class TrajOptProblem:
    """One action's planning problem: chain, start state, goals and options."""

    vkc: VirtualKinematicChain
    start: np.ndarray
    goals: tuple[Goal, ...]
    options: PlannerOptions = field(default_factory=PlannerOptions)
    fixed_joints: tuple[str, ...] = ()  # held at their start values (e.g. the gripper)
    pair_safety: dict[frozenset[str], float] = field(default_factory=dict)
    name: str = "action"
    # end states to plan away from: a sequence planner that found the next step impossible
    # from where this one ended asks for another end state (see uamkit.tasks.runner)
    avoid_goals: tuple[np.ndarray, ...] = ()
    # the goals follow from where the motion starts (a retreat backs off from where the last
    # motion ended), not from the task alone: that no goal state reaches them then says
    # nothing of whether the task can be done (see uamkit.campaign.trial)
    goals_from_start: bool = False

    def __post_init__(self) -> None:
        for q in self.avoid_goals:
            if np.shape(q) != (self.vkc.nq,):
                raise PlanningError(
                    f"an end state to avoid has shape {np.shape(q)}, the chain has {self.vkc.nq} DoF"
                )
        start = np.asarray(self.start, dtype=float)
        if start.shape != (self.vkc.nq,):
            raise PlanningError(
                f"start state has shape {start.shape}, the chain has {self.vkc.nq} DoF"
            )
        lo, hi = self.vkc.lower, self.vkc.upper
        bad = np.flatnonzero((start < lo - 1e-6) | (start > hi + 1e-6))
        if bad.size:
            k = int(bad[0])
            raise PlanningError(
                f"start state outside the joint limits: {self.vkc.joint_names[k]} = {start[k]:.4g}, "
                f"limits [{lo[k]:.4g}, {hi[k]:.4g}]",
                problem=self,
            )
        for j in self.fixed_joints:
            self.vkc.index(j)
        object.__setattr__(self, "start", np.clip(start, lo, hi))

    @property
    def T(self) -> int:
        """Number of waypoints including the start."""
        return self.options.n_waypoints

    @property
    def n(self) -> int:
        """DoF of the chain."""
        return self.vkc.nq

    @property
    def n_variables(self) -> int:
        """Number of decision variables ((T - 1) n)."""
        return (self.T - 1) * self.n

    def max_step(self) -> np.ndarray:
        """Per-joint bound on |x_{t+1} - x_t| (eq. 8)."""
        types = [self.vkc.tree.joint(j).type for j in self.vkc.joint_names]
        o = self.options
        return np.array([o.max_step_m if t == "prismatic" else o.max_step_rad for t in types])

    def _difference(self, order: int) -> sp.csr_matrix:
        """Finite differences over the full trajectory [x_0; ...; x_{T-1}] (rows: per joint)."""
        return _difference(self.T, self.n, order)

    def cost_matrices(self) -> tuple[sp.csc_matrix, np.ndarray, float]:
        """(P, q, c) with f(X) = 0.5 X^T P X + q^T X + c for eq. (4); X excludes x_0."""
        P, D0, D1 = _cost_blocks(
            self.T, self.n, self.options.weight_velocity, self.options.weight_acceleration
        )
        r0 = D0 @ self.start
        q = 2.0 * (D1.T @ r0)
        return P, np.asarray(q).ravel(), float(r0 @ r0)

    def cost(self, X_full: np.ndarray) -> float:
        """Eq. (4) for a full trajectory (T x n)."""
        w = self.options
        dv = np.diff(X_full, axis=0)
        da = X_full[2:] - 2 * X_full[1:-1] + X_full[:-2]
        return float(
            w.weight_velocity**2 * np.sum(dv**2) + w.weight_acceleration**2 * np.sum(da**2)
        )

    def linear_constraints(self) -> tuple[sp.csr_matrix, np.ndarray, np.ndarray]:
        """(A, l, u) of eq. (8) on X (x_0 moved into the bounds)."""
        step = self.max_step()
        acc = step * self.options.max_second_difference_ratio
        rows, lows, ups = [], [], []
        # rows of the joints that move (a fixed joint's variables are pinned by their bounds)
        fixed = tuple(sorted(self.vkc.index(j) for j in self.fixed_joints))
        for order, bound in ((1, step), (2, acc)):
            D0, D1, keep = _moving_difference(self.T, self.n, order, fixed)
            c = D0 @ self.start
            b = np.tile(bound, self.T - order)[keep]
            rows.append(D1)
            lows.append(-b - c)
            ups.append(b - c)
        return sp.vstack(rows).tocsr(), np.concatenate(lows), np.concatenate(ups)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Eq. (7) per variable, with fixed joints pinned to their start values."""
        lo, hi = self.vkc.lower.copy(), self.vkc.upper.copy()
        for j in self.fixed_joints:
            k = self.vkc.index(j)
            lo[k] = hi[k] = self.start[k]
        return np.tile(lo, self.T - 1), np.tile(hi, self.T - 1)

    def goal_tolerance(self) -> np.ndarray:
        """All goals' component tolerances, stacked."""
        if not self.goals:
            return np.zeros(0)
        return np.concatenate([g.tolerance() for g in self.goals])

    def goal_band(self) -> np.ndarray:
        """All goals' bands (how far from zero a residual is as good as zero), stacked."""
        if not self.goals:
            return np.zeros(0)
        return np.concatenate([g.band() for g in self.goals])

    def xi_goal(self) -> float:
        """xi_goal of eq. (6) implied by the component tolerances."""
        return float(np.sum(self.goal_tolerance() ** 2))

    def describe(self) -> dict[str, object]:
        """Sizes of the problem's parts (for logs and tests)."""
        A, _, _ = self.linear_constraints()
        return {
            "dof": self.n,
            "waypoints": self.T,
            "variables": self.n_variables,
            "linear_rows": A.shape[0],
            "chain_constraints": len(self.vkc.chain_constraints),
            "goals": [g.name for g in self.goals],
            "collision_pairs": len(self.vkc.collision.collisionPairs),
            "safety_distance_m": self.options.safety_distance_m,
            "xi_goal": self.xi_goal() if self.goals else math.nan,
        }


# the banded matrices depend on the sizes (and weights) only: built once per shape, shared
# read-only by every problem of that shape (each step of a task, each benchmark run)
@functools.lru_cache(maxsize=64)
def _difference(T: int, n: int, order: int) -> sp.csr_matrix:
    stencil = (-1.0, 1.0) if order == 1 else (1.0, -2.0, 1.0)
    rows = (T - order) * n
    # the same stencil on every joint: diagonals at offsets 0, n, 2n (kron(D, I) without kron)
    return sp.diags(
        [np.full(rows, c) for c in stencil],
        [k * n for k in range(len(stencil))],
        shape=(rows, T * n),
        format="csr",
    )


@functools.lru_cache(maxsize=64)
def _split_difference(T: int, n: int, order: int) -> tuple[sp.csr_matrix, sp.csr_matrix]:
    """The difference matrix's columns of x_0 and of X."""
    D = _difference(T, n, order)
    return D[:, :n], D[:, n:]


@functools.lru_cache(maxsize=64)
def _moving_difference(
    T: int, n: int, order: int, fixed: tuple[int, ...]
) -> tuple[sp.csr_matrix, sp.csr_matrix, np.ndarray]:
    """:func:`_split_difference` without the rows of the ``fixed`` joints, and the kept rows."""
    D0, D1 = _split_difference(T, n, order)
    keep = np.flatnonzero(~np.isin(np.arange(D0.shape[0]) % n, fixed))
    return D0[keep], D1[keep], keep


@functools.lru_cache(maxsize=64)
def _cost_blocks(
    T: int, n: int, w_v: float, w_a: float
) -> tuple[sp.csc_matrix, sp.csr_matrix, sp.csr_matrix]:
    """P of eq. (4) over X, and the weighted differences' columns of x_0 and of X."""
    Dv = sp.diags(np.full((T - 1) * n, w_v)) @ _difference(T, n, 1)
    Da = sp.diags(np.full((T - 2) * n, w_a)) @ _difference(T, n, 2)
    D = sp.vstack([Dv, Da]).tocsc()
    D0, D1 = D[:, :n].tocsr(), D[:, n:].tocsr()
    return (2.0 * (D1.T @ D1)).tocsc(), D0, D1
