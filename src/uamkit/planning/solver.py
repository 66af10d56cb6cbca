"""A TrajOpt-style sequential convex solver for :class:`TrajOptProblem` (Schulman et al.).

Each iteration linearizes the chain (eq. 5), goal (eq. 6) and collision (eqs. 9-10) terms at
the current trajectory and solves a sparse QP with PIQP (a sparse proximal interior-point solver):

    min  f(X) + mu * sum(s)            f: eq. (4), exact (quadratic)
    s.t. |h_lin(X)| <= tol + s          chain and goal rows, l1 penalties
         d_lin(X) + s >= d_safe + buf   collision rows at waypoints and midpoints
         eq. (8) rows, eq. (7) bounds intersected with a box trust region, s >= 0.

A step is accepted when the true merit f + mu * violation improves by a fair share of the
model's prediction; the trust region grows or shrinks accordingly, and mu grows while
constraints stay violated. Seeds: linear interpolation to an IK solution of the goals,
projected on the chain manifold; restarts perturb the IK start with a seeded generator.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import piqp
import scipy.sparse as sp

from uamkit.errors import PlanningError
from uamkit.models.platform import VIRTUAL_BASE_JOINTS
from uamkit.planning.evaluate import ChainEvaluator
from uamkit.planning.gimbal import (
    AxisHeights,
    TiltingRoom,
    body_tilt,
    funnel,
    generator_tilting_room,
    generator_twist,
)
from uamkit.planning.ik import IKResult, solve_ik
from uamkit.planning.problem import TrajOptProblem
from uamkit.planning.result import PlanResult, VerificationReport
from uamkit.planning.verify import verify_trajectory
from uamkit.spatial import matrix_to_xyz_intrinsic

TRUST_SHRINK = 0.3
ATTITUDE_BUFFER_RAD = 0.02  # the optimizer keeps this inside the twist and tilt limits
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


@dataclass(frozen=True, eq=False)
class Linearization:
    """Linearized nonlinear rows: ``c + M X``, equalities |.| <= bound, inequalities >= bound.

    Row r is v_r + g_r . (w_a (x_ta - x0_ta) + w_b (x_tb - x0_tb)); x_0 is fixed.
    """

    M: sp.csr_matrix  # (R, (T - 1) n)
    coo: tuple[np.ndarray, np.ndarray, np.ndarray]  # the same, as (rows, cols, values)
    c: np.ndarray
    bound: np.ndarray
    is_eq: np.ndarray

    @staticmethod
    def build(
        G: np.ndarray,
        v: np.ndarray,
        bound: np.ndarray,
        is_eq: np.ndarray,
        ta: np.ndarray,
        wa: np.ndarray,
        tb: np.ndarray,
        wb: np.ndarray,
        Xf: np.ndarray,
        n: int,
    ) -> Linearization:
        R = len(v)
        rows, cols, vals = [], [], []
        c = v.astype(float).copy()
        for t, w in ((ta, wa), (tb, wb)):
            use = (t > 0) & (w != 0.0)  # x_0 is fixed: its term is constant
            r = np.flatnonzero(use)
            c[r] -= w[r] * np.einsum("rj,rj->r", G[r], Xf[t[r]])
            rows.append(np.repeat(r, n))
            cols.append(
                ((t[r] - 1) * n)[:, None].repeat(n, 1).ravel() + np.tile(np.arange(n), len(r))
            )
            vals.append((w[r, None] * G[r]).ravel())
        nx = (len(Xf) - 1) * n
        coo = (np.concatenate(rows), np.concatenate(cols), np.concatenate(vals))
        M = sp.csr_matrix((coo[2], (coo[0], coo[1])), shape=(R, nx))
        return Linearization(M, coo, c, bound, is_eq)

    @property
    def n_rows(self) -> int:
        """Number of nonlinear rows (each gets one slack)."""
        return len(self.c)

    def violation(self, X: np.ndarray) -> float:
        """The model's l1 violation at flat X: what the slacks would have to absorb."""
        if not self.n_rows:
            return 0.0
        y = self.M @ X + self.c
        need = np.where(self.is_eq, np.abs(y) - self.bound, self.bound - y)
        return float(np.sum(np.maximum(need, 0.0)))

    def qp_rows(
        self, nx: int, row_offset: int = 0
    ) -> tuple[tuple[np.ndarray, np.ndarray, np.ndarray], np.ndarray, np.ndarray]:
        """COO entries over [X, s] (rows from ``row_offset``), with their bounds l and u:
        equality rows twice (with +s and -s), inequality rows once; slack r belongs to row r."""
        R = self.n_rows
        eq = self.is_eq
        n_eq = int(eq.sum())
        first = np.empty(R, dtype=int)
        first[eq] = np.arange(n_eq)
        first[~eq] = 2 * n_eq + np.arange(R - n_eq)
        second = np.full(R, -1)
        second[eq] = n_eq + np.arange(n_eq)
        mr, mc, mv = self.coo
        r_all = np.arange(R)
        in_eq = eq[mr]
        rows = [first[mr], second[mr[in_eq]], first, second[eq]]
        cols = [mc, mc[in_eq], nx + r_all, nx + r_all[eq]]
        vals = [mv, mv[in_eq], np.ones(R), -np.ones(n_eq)]
        l = np.empty(R + n_eq)
        u = np.empty(R + n_eq)
        l[first[eq]] = -self.bound[eq] - self.c[eq]
        u[first[eq]] = np.inf
        l[second[eq]] = -np.inf
        u[second[eq]] = self.bound[eq] - self.c[eq]
        l[first[~eq]] = self.bound[~eq] - self.c[~eq]
        u[first[~eq]] = np.inf
        return (np.concatenate(rows) + row_offset, np.concatenate(cols), np.concatenate(vals)), l, u


class SequentialConvexSolver:
    """Solve one problem; see the module docstring."""

    def __init__(self, problem: TrajOptProblem):
        self.p = problem
        self.ev = ChainEvaluator(problem)
        self.P, self.q, self.c = problem.cost_matrices()
        self.A_lin, self.l_lin, self.u_lin = problem.linear_constraints()
        a, p = self.A_lin.tocoo(), sp.triu(self.P).tocoo()
        self.A_lin_coo = (a.row, a.col, a.data)
        self.P_coo = (p.row, p.col, p.data)  # PIQP reads the upper triangle
        self.lo, self.hi = problem.bounds()
        self.n = problem.n
        self.T = problem.T
        self.nx = problem.n_variables
        self.goal_tol = problem.goal_tolerance()
        self.attitude = self.attitude_terms()
        self.stats = {"linearize_s": 0.0, "qp_s": 0.0, "merit_s": 0.0, "ik_s": 0.0}
        # collision samples inside each interval (t-1, t): evenly spaced so that no joint moves
        # more than SAMPLE_SPACING between samples at its step limit, plus refinements
        self.fractions: list[list[float]] = self.initial_fractions()
        self._qp: tuple[Linearization, piqp.SparseSolver] | None = None

    def attitude_terms(self) -> list[tuple[AxisHeights | TiltingRoom, np.ndarray, np.ndarray]]:
        """The attitude terms (uamkit.planning.gimbal), each as (axes, lower, upper) on the axes'
        world heights, bounds (T, n) per waypoint: the limits, funnelled where the start is
        beyond them; the optimizer keeps a little inside what the verifier checks exactly."""
        p, o, T = self.p, self.p.options, self.T
        vkc, buf = p.vkc, ATTITUDE_BUFFER_RAD
        where = np.arange(T)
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
        self.stats["merit_s"] += time.perf_counter() - t0
        return self.p.cost(Xf) + mu * viol, viol

    def linearize(self, Xf: np.ndarray) -> Linearization:
        """Linearize the chain, goal and collision terms at ``Xf``."""
        t0 = time.perf_counter()
        ev = self.ev
        grads: list[np.ndarray] = []
        value: list[float] = []
        bound: list[float] = []
        is_eq: list[bool] = []
        ta: list[int] = []
        wa: list[float] = []
        tb: list[int] = []
        wb: list[float] = []
        tol_chain = self.p.options.chain_tolerance
        for t in range(1, self.T):
            final = t == self.T - 1
            chain_or_goal = bool(ev.n_chain) or (final and bool(self.p.goals))
            if self.attitude or chain_or_goal:
                ev.at(Xf[t], jacobians=True)
            for axes, lo, hi in self.attitude:
                h = axes.values(ev.data, t)
                for sign, limit in ((1.0, lo[t]), (-1.0, -hi[t])):
                    # sign h >= limit; rows enter the QP once they come near their bound
                    near = np.flatnonzero(sign * h < limit + ATTITUDE_ACTIVE)
                    if not near.size:
                        continue
                    grads.extend(sign * axes.jacobian(ev.data, t)[near])
                    value.extend(sign * h[near])
                    bound.extend(limit[near])
                    is_eq.extend([False] * near.size)
                    ta.extend([t] * near.size)
                    wa.extend([1.0] * near.size)
                    tb.extend([t] * near.size)
                    wb.extend([0.0] * near.size)
            if not chain_or_goal:
                continue
            h, Jh = ev.chain(), ev.chain_jacobian()
            tols = np.full(len(h), tol_chain)
            if final and self.p.goals:
                h = np.concatenate([h, ev.goals(Xf[t])])
                Jh = np.vstack([Jh, ev.goals_jacobian(Xf[t])])
                tols = np.concatenate([tols, 0.9 * self.goal_tol])
            grads.extend(Jh)
            value.extend(h)
            bound.extend(tols)
            is_eq.extend([True] * len(h))
            ta.extend([t] * len(h))
            wa.extend([1.0] * len(h))
            tb.extend([t] * len(h))
            wb.extend([0.0] * len(h))
        samples = self.samples(Xf)
        rows_all = ev.collisions_batch([q for _, _, q in samples], jacobians=True)
        for (t, s, _), rows in zip(samples, rows_all, strict=True):
            for row in rows:
                grads.append(row.gradient)
                value.append(row.distance)
                bound.append(row.bound)
                is_eq.append(False)
                ta.append(t - 1)
                wa.append(1.0 - s)
                tb.append(t)
                wb.append(s)
        lin = Linearization.build(
            np.array(grads).reshape(-1, self.n),
            np.array(value),
            np.array(bound),
            np.array(is_eq, dtype=bool),
            np.array(ta, dtype=int),
            np.array(wa),
            np.array(tb, dtype=int),
            np.array(wb),
            Xf,
            self.n,
        )
        self.stats["linearize_s"] += time.perf_counter() - t0
        return lin

    def qp(self, Xf: np.ndarray, lin: Linearization, mu: float, trust: float) -> np.ndarray | None:
        """Solve the convex sub-problem; the new X (flat), or None if PIQP failed.

        The matrices are assembled and factorized once per linearization; later calls (other
        trust regions or penalties) only update the bounds and the slack cost."""
        t0 = time.perf_counter()
        nx, ns = self.nx, lin.n_rows
        X0 = Xf[1:].ravel()
        lo = np.maximum(self.lo, X0 - trust)
        hi = np.minimum(self.hi, X0 + trust)
        lo = np.minimum(lo, hi)
        x_lo = np.concatenate([lo, np.zeros(ns)])
        x_hi = np.concatenate([hi, np.full(ns, np.inf)])
        c = np.concatenate([self.q, np.full(ns, mu)])
        if self._qp is not None and self._qp[0] is lin:
            solver = self._qp[1]
            solver.update(c=c, x_l=x_lo, x_u=x_hi)
        else:
            (r2, c2, v2), l_nl, u_nl = lin.qp_rows(nx, self.A_lin.shape[0])
            r1, c1, v1 = self.A_lin_coo
            G = sp.csc_matrix(
                (np.concatenate([v1, v2]), (np.concatenate([r1, r2]), np.concatenate([c1, c2]))),
                shape=(self.A_lin.shape[0] + len(l_nl), nx + ns),
            )
            pr, pc, pv = self.P_coo
            P = sp.csc_matrix((pv, (pr, pc)), shape=(nx + ns, nx + ns))
            solver = piqp.SparseSolver()
            solver.settings.verbose = False
            solver.settings.eps_abs = 1e-7
            solver.settings.eps_rel = 1e-7
            solver.settings.max_iter = 200
            solver.setup(
                P,
                c,
                None,
                None,
                G,
                np.concatenate([self.l_lin, l_nl]),
                np.concatenate([self.u_lin, u_nl]),
                x_lo,
                x_hi,
            )
            self._qp = (lin, solver)
        status = solver.solve()
        self.stats["qp_s"] += time.perf_counter() - t0
        self.stats["qp_calls"] = self.stats.get("qp_calls", 0) + 1
        if status not in (piqp.PIQP_SOLVED, piqp.PIQP_MAX_ITER_REACHED):
            return None
        return np.asarray(solver.result.x[:nx])

    # --- the loop -----------------------------------------------------------------------
    def optimize(
        self, seed: np.ndarray, state: tuple[float, float] | None = None
    ) -> tuple[np.ndarray, int, float, tuple[float, float]]:
        """Run the SCP from ``seed`` (T, n), optionally continuing from a (penalty, trust) state.

        Returns (trajectory, iterations, violation, (penalty, trust)).
        """
        o = self.p.options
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
                Xn = self.qp(Xf, lin, mu, trust)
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


def _interpolate(start: np.ndarray, goal: np.ndarray, T: int) -> np.ndarray:
    s = np.linspace(0.0, 1.0, T)[:, None]
    return (1 - s) * start + s * goal


def _within_steps(
    problem: TrajOptProblem, start: np.ndarray, goal: np.ndarray, steps: int
) -> np.ndarray:
    """``goal``, pulled toward ``start`` so that ``steps`` equal steps respect eq. (8)."""
    delta = goal - start
    reach = steps * problem.max_step()
    with np.errstate(divide="ignore"):
        f = np.min(np.where(np.abs(delta) > 1e-12, reach / np.abs(delta), np.inf))
    return start + min(1.0, 0.999 * float(f)) * delta


def _project_on_chain(solver: SequentialConvexSolver, X: np.ndarray) -> np.ndarray:
    """Close the chain at every waypoint with a few minimum-norm Gauss-Newton steps."""
    ev = solver.ev
    if not ev.n_chain:
        return X
    lo, hi = solver.lo[: solver.n], solver.hi[: solver.n]
    out = X.copy()
    for t in range(1, len(X)):
        q = out[t].copy()
        for _ in range(10):
            ev.at(q, jacobians=True)
            h, J = ev.chain(), ev.chain_jacobian()
            if np.max(np.abs(h)) < 1e-6:
                break
            q = np.clip(q - np.linalg.pinv(J) @ h, lo, hi)
        out[t] = q
    return out


def _via(start: np.ndarray, via: np.ndarray, goal: np.ndarray, T: int) -> np.ndarray:
    half = T // 2
    return np.vstack([_interpolate(start, via, half + 1)[:-1], _interpolate(via, goal, T - half)])


DETOURS_M = (
    (0.0, 0.0, 1.0),
    (0.0, 0.0, 2.0),
    (0.0, 1.0, 0.0),
    (0.0, -1.0, 0.0),
    (1.0, 0.0, 0.0),
    (-1.0, 0.0, 0.0),
)


def _seeds(
    solver: SequentialConvexSolver, q_goals: list[np.ndarray]
) -> list[tuple[str, np.ndarray]]:
    """Candidate initial trajectories: straight lines to each IK goal, and detours through a
    via point whose base position is shifted (up, sideways, back) by the ``DETOURS_M``."""
    p = solver.p
    lo, hi = solver.lo[: p.n], solver.hi[: p.n]
    seeds = []
    for k, qg in enumerate(q_goals):
        seeds.append(
            (f"line{k}", _interpolate(p.start, _within_steps(p, p.start, qg, p.T - 1), p.T))
        )
    qg = q_goals[0]
    if not solver.ev.n_chain:  # a free flight: detours for the virtual base position
        half = p.T // 2
        for d in DETOURS_M:
            via = 0.5 * (p.start + qg)
            via[:3] += d
            via = _within_steps(p, p.start, np.clip(via, lo, hi), half)
            end = _within_steps(p, via, qg, p.T - 1 - half)
            seeds.append((f"via{d}", _via(p.start, via, end, p.T)))
    return [(name, _project_on_chain(solver, X)) for name, X in seeds]


def _rigid_guess(problem: TrajOptProblem) -> np.ndarray | None:
    """The start state with the virtual base moved so that the first pose goal's frame lands on
    its goal with the arm unchanged, turned only halfway from the start attitude."""
    from uamkit.planning.goals import PoseGoal

    goal = next((g for g in problem.goals if isinstance(g, PoseGoal)), None)
    vkc = problem.vkc
    if goal is None or vkc.chain_constraints or vkc.joint_names[:6] != VIRTUAL_BASE_JOINTS:
        return None
    X_WB = vkc.frame_pose(problem.start, "base_link")
    X_BF = X_WB.actInv(vkc.frame_pose(problem.start, goal.frame))
    X_WB_goal = goal.X_W_goal * X_BF.inverse()
    R_half = X_WB.rotation @ pin.exp3(0.5 * pin.log3(X_WB.rotation.T @ X_WB_goal.rotation))
    q = problem.start.copy()
    q[:3] = X_WB_goal.translation
    q[3:6] = matrix_to_xyz_intrinsic(R_half)
    return q


def _goal_states(solver: SequentialConvexSolver, rng: np.random.Generator) -> list[IKResult]:
    """IK solutions of the goals: from the start, then (if that fails) from the rigid guess and
    from perturbed starts; converged ones first."""
    p = solver.p
    if not p.goals:
        return [IKResult(p.start.copy(), 0.0, 0.0, np.inf, 0)]
    lo, hi = solver.lo[: p.n], solver.hi[: p.n]
    t0 = time.perf_counter()
    starts = [p.start]
    guess = _rigid_guess(p)
    if guess is not None:
        starts.append(np.clip(guess, lo, hi))
    span = np.minimum(hi - lo, 1.0)
    for k in range(2):
        starts.append(np.clip(p.start + rng.uniform(-0.5, 0.5, p.n) * span * 0.3 * (k + 1), lo, hi))
    found = []
    for q0 in starts:
        ik = solve_ik(solver.ev, q0, q_rest=p.start)
        found.append(ik)
        if ik.converged and ik.min_distance_margin >= 0:
            break
    solver.stats["ik_s"] += time.perf_counter() - t0
    found.sort(key=lambda ik: (not (ik.converged and ik.min_distance_margin >= 0), ik.goal_error))
    return found


def _ordered_seeds(
    solver: SequentialConvexSolver,
) -> tuple[list[IKResult], list[tuple[str, np.ndarray]]]:
    """The goal states and the seeds in the order :func:`plan` tries them: the straight line
    first unless it is badly in collision, else by initial violation (detours first)."""
    problem = solver.p
    t0 = time.perf_counter()
    goal_states = _goal_states(solver, np.random.default_rng(problem.options.seed))
    seeds = _seeds(solver, [ik.q for ik in goal_states])
    scored = seeds
    if len(seeds) > 1:
        solver.fractions = [[] for _ in range(problem.T)]  # score on the waypoints alone
        first_violation = solver.violation(seeds[0][1])
        if first_violation > 0.05 * problem.T:
            scored = sorted(seeds, key=lambda s: solver.violation(s[1]))
    solver.stats["seed_s"] = time.perf_counter() - t0
    return goal_states, scored


def initial_trajectory(problem: TrajOptProblem) -> np.ndarray:
    """The (T, n) seed :func:`plan` starts from (IK goal state, interpolated, chain closed),
    for handing the same start to another planner."""
    return _ordered_seeds(SequentialConvexSolver(problem))[1][0][1].copy()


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
        max_generator_twist_rad=o.max_generator_twist_rad,
        max_tilt_rad=o.max_tilt_rad,
        max_generator_tilting_rad=o.max_generator_tilting_rad,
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


def plan(problem: TrajOptProblem) -> PlanResult:
    """Solve and verify ``problem``; raises :class:`PlanningError` when no attempt verifies.

    The goal state comes from IK (see :func:`_goal_states`); the straight-line seed is tried
    first unless it is badly in collision, in which case the seeds are tried in order of their
    initial violation (detours first), up to ``1 + options.restarts`` attempts.
    """
    t_start = time.perf_counter()
    o = problem.options
    solver = SequentialConvexSolver(problem)
    goal_states, scored = _ordered_seeds(solver)
    best: tuple[float, np.ndarray, int, float, VerificationReport] | None = None
    total_it = 0
    attempts = 0
    for _name, seed in scored[: 1 + o.restarts]:
        attempts += 1
        solver.fractions = solver.initial_fractions(seed)
        X, it, viol, state = solver.optimize(seed)
        total_it += it
        report = verify_problem(problem, X)
        for _ in range(MAX_REFINEMENTS):
            if report.ok or viol > NEARLY_FEASIBLE or not _refine(solver, report):
                break
            X, it, viol, state = solver.optimize(X, state)  # warm start with the new samples
            total_it += it
            report = verify_problem(problem, X)
        score = len(report.violations) + viol
        if best is None or score < best[0]:
            best = (score, X, it, viol, report)
        if report.ok:
            break
    assert best is not None
    _, X, it, viol, report = best
    elapsed = time.perf_counter() - t_start
    result = PlanResult(
        name=problem.name,
        success=report.ok,
        status="success" if report.ok else "failed",
        joint_names=problem.vkc.joint_names,
        trajectory=X,
        iterations=total_it,
        cost=problem.cost(X),
        max_violation=float(viol),
        min_clearance_m=report.min_clearance_m,
        solve_time_s=elapsed,
        attempts=attempts,
        verification=report,
        timings=dict(solver.stats),
    )
    if not report.ok:
        hint = ""
        ik = goal_states[0]
        if problem.goals and not ik.converged:
            names = ", ".join(g.name for g in problem.goals)
            hint = (
                f" No configuration within the joint limits meets the goal ({names}): the closest is "
                f"{ik.goal_error:.3g} x its tolerance away."
            )
        elif problem.goals and ik.min_distance_margin < 0:
            hint = " Every configuration found for the goal is in collision (is the goal inside an obstacle?)."
        raise PlanningError(
            f"planning '{problem.name}' failed after {attempts} attempt(s), {total_it} iterations: "
            + report.summary().rstrip(".")
            + "."
            + hint,
            problem=problem,
            result=result,
        )
    return result
