"""A TrajOpt-style sequential convex solver for :class:`TrajOptProblem` (Schulman et al.).

Each iteration linearizes the chain (eq. 5), goal (eq. 6), attitude and collision (eqs. 9-10)
terms at the current trajectory and solves a sparse QP (:mod:`uamkit.planning.qp`)::

    min  f(X) + mu * sum(s)            f: eq. (4), exact (quadratic)
    s.t. |h_lin(X)| <= tol + s          chain and goal rows, l1 penalties
         d_lin(X) + s >= d_safe + buf   collision rows at waypoints and in-between samples
         eq. (8) rows, eq. (7) bounds intersected with a box trust region, s >= 0.

A step is accepted when the true merit f + mu * violation improves by a fair share of the
model's prediction; the trust region grows or shrinks accordingly, and mu grows while
constraints stay violated. Seeds come from :mod:`uamkit.planning.seeding`; attempts, the
verifier's refinements and the error hints from :mod:`uamkit.planning.solver`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from uamkit.planning.evaluate import ChainEvaluator
from uamkit.planning.gimbal import (
    AxisHeights,
    TiltingRoom,
    body_tilt,
    funnel,
    generator_tilting_room,
    generator_twist,
)
from uamkit.planning.problem import TrajOptProblem
from uamkit.planning.qp import Linearization, QPBackend
from uamkit.planning.result import SolverStats

TRUST_SHRINK = 0.3
ATTITUDE_ACTIVE = 0.3  # attitude rows enter the QP this close (in sin / cos) to their bound
# largest joint motion between the optimizer's collision samples at a joint's step limit
SAMPLE_SPACING_M = 0.05
SAMPLE_SPACING_RAD = 0.1
TRUST_EXPAND = 1.5
ACCEPT_RATIO = 0.25  # accept a step when the merit improves by this share of the prediction
MIN_IMPROVEMENT = 1e-4  # absolute merit improvement below which a penalty level is converged
NEARLY_FEASIBLE = (
    1e-3  # below this the optimality tolerance applies (the verifier has the last word)
)


@dataclass
class _Rows:
    """Linearized rows as they are collected: gradient, value, bound, kind and which
    waypoints (with weights) each row's state interpolates."""

    grads: list[np.ndarray] = field(default_factory=list)
    value: list[float] = field(default_factory=list)
    bound: list[float] = field(default_factory=list)
    is_eq: list[bool] = field(default_factory=list)
    ta: list[int] = field(default_factory=list)
    wa: list[float] = field(default_factory=list)
    tb: list[int] = field(default_factory=list)
    wb: list[float] = field(default_factory=list)

    def add(self, G, v, bound, eq: bool, t: int, s: float = 1.0) -> None:
        """Rows of the state at (1 - s) x_{t-1} + s x_t (s = 1: waypoint t)."""
        k = len(v)
        self.grads.extend(G)
        self.value.extend(v)
        self.bound.extend(bound)
        self.is_eq.extend([eq] * k)
        if s == 1.0:
            self.ta.extend([t] * k)
            self.wa.extend([1.0] * k)
            self.tb.extend([t] * k)
            self.wb.extend([0.0] * k)
        else:
            self.ta.extend([t - 1] * k)
            self.wa.extend([1.0 - s] * k)
            self.tb.extend([t] * k)
            self.wb.extend([s] * k)

    def build(self, Xf: np.ndarray, n: int) -> Linearization:
        return Linearization.build(
            np.array(self.grads).reshape(-1, n),
            np.array(self.value),
            np.array(self.bound),
            np.array(self.is_eq, dtype=bool),
            (np.array(self.ta, dtype=int), np.array(self.wa)),
            (np.array(self.tb, dtype=int), np.array(self.wb)),
            Xf,
            n,
        )


class SequentialConvexSolver:
    """Solve one problem; see the module docstring."""

    def __init__(self, problem: TrajOptProblem):
        self.p = problem
        self.ev = ChainEvaluator(problem)
        self.stats = SolverStats()
        self.backend = QPBackend(problem, self.stats)
        self.lo, self.hi = problem.bounds()
        self.n = problem.n
        self.T = problem.T
        self.nx = problem.n_variables
        self.goal_tol = problem.goal_tolerance()
        self.attitude = self.attitude_terms()
        # what the goal sampler found (uamkit.planning.seeding): how many goal configurations
        # it built, and the pairs in the way at the best of them (empty: a clear one exists)
        self.goal_samples = 0
        self.goal_blockers: list[tuple[str, str, float]] = []
        # collision samples inside each interval (t-1, t): evenly spaced so that no joint moves
        # more than SAMPLE_SPACING between samples at its step limit, plus refinements
        self.fractions: list[list[float]] = self.initial_fractions()

    def attitude_terms(
        self, buffer_rad: float | None = None
    ) -> list[tuple[AxisHeights | TiltingRoom, np.ndarray, np.ndarray]]:
        """The attitude terms (uamkit.planning.gimbal), each as (axes, lower, upper) on the axes'
        world heights, bounds (T, n) per waypoint: the limits, funnelled where the start is
        beyond them; the optimizer keeps ``buffer_rad`` inside what the verifier checks exactly
        (default: the options' ``attitude_buffer_rad``, at the last waypoint their
        ``attitude_end_buffer_rad`` where they give one)."""
        p, o, T = self.p, self.p.options, self.T
        vkc = p.vkc
        buf: float | np.ndarray = buffer_rad if buffer_rad is not None else o.attitude_buffer_rad
        if buffer_rad is None and o.attitude_end_buffer_rad is not None:
            buf = np.full((T, 1), o.attitude_buffer_rad)
            buf[-1] = o.attitude_end_buffer_rad
        # each waypoint held to the funnel half a waypoint on (it only closes), so that the
        # points the verifier checks between waypoints are inside it too
        where = np.minimum(np.arange(T) + 0.5, T - 1)
        data = vkc.model.createData()
        pin.framesForwardKinematics(vkc.model, data, p.start)
        terms: list[tuple[AxisHeights | TiltingRoom, np.ndarray, np.ndarray]] = []
        if o.max_generator_tilting_rad is not None:
            start = generator_tilting_room(vkc, o.max_generator_tilting_rad).angles(data)
            lim = funnel(o.max_generator_tilting_rad, start, where, T) - buf
            room = generator_tilting_room(vkc, np.minimum(lim, np.pi))
            terms.append((room, np.zeros_like(lim), np.full_like(lim, 2.0)))
        if o.max_generator_twist_rad is not None:
            twist = generator_twist(vkc)
            start = np.arcsin(np.clip(np.abs(twist.values(data)), 0.0, 1.0))
            b = np.sin(
                np.minimum(funnel(o.max_generator_twist_rad, start, where, T) - buf, np.pi / 2)
            )
            terms.append((twist, -b, b))
        if o.max_tilt_rad is not None:
            tilt = body_tilt(vkc)
            start = np.arccos(np.clip(tilt.values(data), -1.0, 1.0))
            lo = np.cos(np.minimum(funnel(o.max_tilt_rad, start, where, T) - buf, np.pi))
            terms.append((tilt, lo, np.full_like(lo, 2.0)))
        return [a for a in terms if a[0].n]

    def attitude_violation(self, data: pin.Data, t: int) -> float:
        """l1 violation of the attitude terms at waypoint ``t``, placements in ``data``."""
        v = 0.0
        for axes, lo, hi in self.attitude:
            h = axes.values(data, t)
            v += float(np.sum(np.maximum(lo[t] - h, 0.0) + np.maximum(h - hi[t], 0.0)))
        return v

    def attitude_excess(
        self, data: pin.Data, t: int, jacobians: bool = True
    ) -> tuple[np.ndarray, np.ndarray]:
        """The attitude terms beyond their bounds at waypoint ``t`` (placements, and with
        ``jacobians`` the frame Jacobians, in ``data``): each excess (> 0) and its gradient
        (rows, n), for the goal IK (:func:`uamkit.planning.ik.solve_ik`) to push out of."""
        r: list[np.ndarray] = []
        J: list[np.ndarray] = []
        for axes, lo, hi in self.attitude:
            h = axes.values(data, t)
            for sign, limit in ((1.0, lo[t]), (-1.0, -hi[t])):  # sign h >= limit
                out = np.flatnonzero(sign * h < limit)
                if out.size:
                    r.append(limit[out] - sign * h[out])
                    if jacobians:
                        J.append(-sign * axes.jacobian(data, t)[out])
        if not r:
            return np.zeros(0), np.zeros((0, self.n))
        return np.concatenate(r), (np.vstack(J) if jacobians else np.zeros((0, self.n)))

    def initial_fractions(self, X: np.ndarray | None = None) -> list[list[float]]:
        """Evenly spaced in-between samples for each interval: enough for no joint to move more
        than the sample spacing between two of them along ``X`` (T, n), and than twice that at
        its step limit (at least the midpoint)."""
        p = self.p
        prismatic = np.array([p.vkc.tree.joint(j).type == "prismatic" for j in p.vkc.joint_names])
        spacing = np.where(prismatic, SAMPLE_SPACING_M, SAMPLE_SPACING_RAD)
        need = np.full(self.T - 1, np.max(p.max_step() / (2 * spacing)))
        if X is not None:
            need = np.maximum(need, np.max(np.abs(np.diff(X, axis=0)) / spacing, axis=1))
        counts = np.maximum(np.ceil(need - 1e-9).astype(int) - 1, 1)
        out: list[list[float]] = [[0.5]]  # (interval 0 is unused)
        out += [[(j + 1) / (m + 1) for j in range(m)] for m in counts]
        return out

    # --- helpers ------------------------------------------------------------------------
    def full(self, X: np.ndarray) -> np.ndarray:
        """[x_0; X] as a (T, n) array."""
        return np.vstack([self.p.start, X.reshape(self.T - 1, self.n)])

    def samples(self, Xf: np.ndarray) -> list[tuple[int, float, np.ndarray]]:
        """Collision samples (t, s, q): each waypoint (s = 1) and the in-between fractions of (t-1, t)."""
        out = []
        for t in range(1, self.T):
            out.append((t, 1.0, Xf[t]))
            for s in self.fractions[t]:
                out.append((t, s, (1 - s) * Xf[t - 1] + s * Xf[t]))
        return out

    def violation(self, Xf: np.ndarray) -> float:
        """Total violation of the nonlinear constraints (waypoints and in-between samples)."""
        ev = self.ev
        tol = self.p.options.chain_tolerance
        v = 0.0
        for t in range(1, self.T):
            final = t == self.T - 1
            chain_or_goal = bool(ev.n_chain) or (final and bool(self.p.goals))
            if self.attitude or chain_or_goal:
                ev.at(Xf[t], jacobians=False)
            if self.attitude:
                v += self.attitude_violation(ev.data, t)
            if chain_or_goal:
                v += float(np.sum(np.maximum(np.abs(ev.chain()) - tol, 0.0)))
                if final and self.p.goals:
                    v += float(
                        np.sum(np.maximum(np.abs(ev.goals(Xf[t])) - 0.9 * self.goal_tol, 0.0))
                    )
        rows = self.ev.collisions_batch(
            [q for _, _, q in self.samples(Xf)], jacobians=False, margin=0.0
        )
        v += sum(max(r.bound - r.distance, 0.0) for sample in rows for r in sample)
        return v

    def merit(self, Xf: np.ndarray, mu: float) -> tuple[float, float]:
        """(f + mu * violation, violation)."""
        t0 = time.perf_counter()
        viol = self.violation(Xf)
        self.stats.merit_s += time.perf_counter() - t0
        return self.p.cost(Xf) + mu * viol, viol

    def _attitude_rows(self, rows: _Rows, t: int) -> None:
        """Attitude rows at waypoint ``t`` (kinematics in ``ev.data``); each bound's rows
        enter the QP once they come near it."""
        ev = self.ev
        for axes, lo, hi in self.attitude:
            h = axes.values(ev.data, t)
            for sign, limit in ((1.0, lo[t]), (-1.0, -hi[t])):  # sign h >= limit
                near = np.flatnonzero(sign * h < limit + ATTITUDE_ACTIVE)
                if near.size:
                    J = sign * axes.jacobian(ev.data, t)[near]
                    rows.add(J, sign * h[near], limit[near], False, t)

    def _chain_goal_rows(self, rows: _Rows, Xf: np.ndarray, t: int) -> None:
        """Chain rows at waypoint ``t`` and, at the last one, goal rows."""
        ev = self.ev
        h, Jh = ev.chain(), ev.chain_jacobian()
        tols = np.full(len(h), self.p.options.chain_tolerance)
        if t == self.T - 1 and self.p.goals:
            h = np.concatenate([h, ev.goals(Xf[t])])
            Jh = np.vstack([Jh, ev.goals_jacobian(Xf[t])])
            tols = np.concatenate([tols, 0.9 * self.goal_tol])
        rows.add(Jh, h, tols, True, t)

    def linearize(self, Xf: np.ndarray) -> Linearization:
        """Linearize the chain, goal, attitude and collision terms at ``Xf``."""
        t0 = time.perf_counter()
        ev, rows = self.ev, _Rows()
        for t in range(1, self.T):
            chain_or_goal = bool(ev.n_chain) or (t == self.T - 1 and bool(self.p.goals))
            if self.attitude or chain_or_goal:
                ev.at(Xf[t], jacobians=True)
            self._attitude_rows(rows, t)
            if chain_or_goal:
                self._chain_goal_rows(rows, Xf, t)
        samples = self.samples(Xf)
        rows_all = ev.collisions_batch([q for _, _, q in samples], jacobians=True)
        for (t, s, _), sample_rows in zip(samples, rows_all, strict=True):
            for row in sample_rows:
                rows.add([row.gradient], [row.distance], [row.bound], False, t, s)
        lin = rows.build(Xf, self.n)
        self.stats.linearize_s += time.perf_counter() - t0
        return lin

    # --- the loop -----------------------------------------------------------------------
    def optimize(
        self, seed: np.ndarray, state: tuple[float, float] | None = None
    ) -> tuple[np.ndarray, int, float, tuple[float, float]]:
        """Run the SCP from ``seed`` (T, n), optionally continuing from a (penalty, trust) state.

        Returns (trajectory, iterations, violation, (penalty, trust)).
        """
        o = self.p.options.scp
        Xf = np.array(seed, dtype=float)
        Xf[0] = self.p.start
        mu, trust = state or (o.penalty_initial, o.trust_initial)
        merit, viol = self.merit(Xf, mu)
        it = 0
        while it < o.max_iterations:
            lin = self.linearize(Xf)
            converged = False  # at this penalty
            while it < o.max_iterations:
                it += 1
                Xn = self.backend.solve(Xf, lin, mu, trust)
                if Xn is None:
                    trust *= TRUST_SHRINK
                    if trust < o.trust_min:
                        converged = True
                        break
                    continue
                Xn_full = self.full(Xn)
                predicted = merit - (self.p.cost(Xn_full) + mu * lin.violation(Xn))
                # a feasible trajectory stops at the optimality tolerance; an infeasible one keeps going
                rel = o.optimality_tolerance if viol <= NEARLY_FEASIBLE else 1e-5
                if predicted < max(MIN_IMPROVEMENT, rel * abs(merit)):
                    converged = True  # the model sees no worthwhile progress
                    break
                new_merit, new_viol = self.merit(Xn_full, mu)
                actual = merit - new_merit
                if actual / predicted > ACCEPT_RATIO:
                    rel = o.optimality_tolerance if new_viol <= NEARLY_FEASIBLE else 1e-5
                    converged = actual < max(MIN_IMPROVEMENT, rel * abs(merit))
                    Xf, merit, viol = Xn_full, new_merit, new_viol
                    trust = min(trust * TRUST_EXPAND, o.trust_max)
                    break
                # shrink around the rejected step itself: a step well inside the region would
                # otherwise be proposed again, unchanged, until the region catches up with it
                step = float(np.max(np.abs(Xn_full - Xf)))
                trust = TRUST_SHRINK * min(trust, max(step, o.trust_min))
                if trust < o.trust_min:
                    converged = True
                    break
            if not converged:
                continue
            if viol <= NEARLY_FEASIBLE or mu >= o.penalty_max:
                break
            mu *= o.penalty_factor
            trust = max(trust, 0.5 * o.trust_initial)
            merit = self.p.cost(Xf) + mu * viol
        return Xf, it, viol, (mu, trust)
