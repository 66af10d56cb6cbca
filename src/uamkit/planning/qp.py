"""The QP back end of the sequential convex solver: the linearized rows of one iteration and
the sparse convex sub-problem over them, solved with PIQP (a sparse proximal interior-point
solver). Its settings are :class:`~uamkit.planning.problem.PlannerOptions` fields
(``qp_eps_abs``, ``qp_eps_rel``, ``qp_max_iter``)."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import piqp
import scipy.sparse as sp

from uamkit.planning.problem import TrajOptProblem
from uamkit.planning.result import SolverStats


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
        a: tuple[np.ndarray, np.ndarray],
        b: tuple[np.ndarray, np.ndarray],
        Xf: np.ndarray,
        n: int,
    ) -> Linearization:
        """Rows with gradients ``G`` and values ``v`` at the states ``w_a x_ta + w_b x_tb``
        (``a`` = (ta, wa), ``b`` = (tb, wb), per row) of the flat waypoints ``Xf``."""
        R = len(v)
        rows, cols, vals = [], [], []
        c = v.astype(float).copy()
        for t, w in (a, b):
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


class QPBackend:
    """The sub-problem of :class:`~uamkit.planning.scp.SequentialConvexSolver`::

        min  f(X) + mu * sum(s)   s.t.  linearized rows with slacks s >= 0, eq. (8) rows,
                                        eq. (7) bounds intersected with a box trust region.

    The matrices are assembled and factorized once per linearization; later calls (other
    trust regions or penalties) only update the bounds and the slack cost."""

    def __init__(self, problem: TrajOptProblem, stats: SolverStats):
        self.options = problem.options
        self.stats = stats
        self.P, self.q, self.c = problem.cost_matrices()
        self.A_lin, self.l_lin, self.u_lin = problem.linear_constraints()
        a, p = self.A_lin.tocoo(), sp.triu(self.P).tocoo()
        self.A_lin_coo = (a.row, a.col, a.data)
        self.P_coo = (p.row, p.col, p.data)  # PIQP reads the upper triangle
        self.lo, self.hi = problem.bounds()
        self.nx = problem.n_variables
        self._qp: tuple[Linearization, piqp.SparseSolver] | None = None

    def _setup(
        self, lin: Linearization, c: np.ndarray, x_lo: np.ndarray, x_hi: np.ndarray
    ) -> piqp.SparseSolver:
        nx, ns = self.nx, lin.n_rows
        (r2, c2, v2), l_nl, u_nl = lin.qp_rows(nx, self.A_lin.shape[0])
        r1, c1, v1 = self.A_lin_coo
        G = sp.csc_matrix(
            (np.concatenate([v1, v2]), (np.concatenate([r1, r2]), np.concatenate([c1, c2]))),
            shape=(self.A_lin.shape[0] + len(l_nl), nx + ns),
        )
        pr, pc, pv = self.P_coo
        P = sp.csc_matrix((pv, (pr, pc)), shape=(nx + ns, nx + ns))
        o = self.options.qp
        solver = piqp.SparseSolver()
        solver.settings.verbose = False
        solver.settings.eps_abs = o.qp_eps_abs
        solver.settings.eps_rel = o.qp_eps_rel
        solver.settings.max_iter = o.qp_max_iter
        lower, upper = np.concatenate([self.l_lin, l_nl]), np.concatenate([self.u_lin, u_nl])
        solver.setup(P, c, None, None, G, lower, upper, x_lo, x_hi)
        return solver

    def solve(
        self, Xf: np.ndarray, lin: Linearization, mu: float, trust: float
    ) -> np.ndarray | None:
        """The sub-problem's new X (flat), or None if PIQP failed."""
        t0 = time.perf_counter()
        ns = lin.n_rows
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
            solver = self._setup(lin, c, x_lo, x_hi)
            self._qp = (lin, solver)
        status = solver.solve()
        self.stats.qp_s += time.perf_counter() - t0
        self.stats.qp_calls += 1
        if status not in (piqp.PIQP_SOLVED, piqp.PIQP_MAX_ITER_REACHED):
            return None
        return np.asarray(solver.result.x[: self.nx])
