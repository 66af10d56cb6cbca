"""Nullspace-based allocation (after Su et al., RA-L 2021): the exact wrench under limits.

Every solution of W F = u is F = W^+ u + N z. Rather than search z directly, each call
linearizes F(T, alpha, beta) at the previous command, F ~ F0 + J d, and solves a small QP for
the actuator step d (and a heavily penalized wrench slack s):

    min  d' H d + lam |F0 + J d - W^+ u|^2 + rho |s|^2 (+ rho_c |c|^2 with cone slacks c)
    s.t. W (F0 + J d) - s = u
         T_min <= T0 + dT <= T_max, |d_alpha|, |d_beta| <= rate * dt, angles within range
         (optional linear cone rows, see :mod:`.downwash`)

then evaluates F at the new actuator values and projects it back onto W F = u
(F <- F + W^+ (u - W F)), so the linearization error vanishes. The pull toward the
least-norm forces keeps the solution efficient; the step term keeps commands smooth. A request outside the feasible set is
met as closely as the limits allow (the slack takes the rest) and reported as saturated.
"""

from __future__ import annotations

import numpy as np
import piqp

from uamkit.control.allocation.base import (
    AllocationLimits,
    AllocationResult,
    AllocatorBase,
    GeneratorCommand,
)
from uamkit.models.params import PlatformParams

TILT_RATE_FLOOR = 0.2  # share of the gimbal rate limit left to the tilt at the twist limit


class NullspaceAllocator(AllocatorBase):
    """Exact wrench within thrust and gimbal range and rate limits."""

    name = "nullspace"
    step_weight = np.array(
        [0.01, 0.01, 0.01]
    )  # per generator: dT (1/N^2), d_alpha, d_beta (1/rad^2)
    force_weight = 1.0  # on |F - W^+ u|^2 (1/N^2)
    slack_weight = 1e6  # on the wrench slack
    cone_slack_weight = 1e4

    def __init__(self, params: PlatformParams, limits: AllocationLimits | None = None):
        super().__init__(params, limits)
        self._solver: piqp.DenseSolver | None = None
        self._solver_nc = -1
        self._P: dict[int, np.ndarray] = {}
        idx = np.arange(3 * self.n).reshape(self.n, 3)
        self._rows = np.repeat(idx, 3, axis=1).ravel()  # block (i): rows 3i..3i+2, each 3 times
        self._cols = np.tile(idx, (1, 3)).ravel()

    # --- cones (none here; see DownwashAwareAllocator) ----------------------------------
    def cone_rows(
        self, F0: np.ndarray, J: np.ndarray, cmd: GeneratorCommand
    ) -> tuple[np.ndarray, np.ndarray]:
        """Linear rows G d <= h (over the 3n actuator steps); none for the plain method."""
        return np.zeros((0, 3 * self.n)), np.zeros(0)

    def _hessian(self, nc: int) -> np.ndarray:
        """The QP's constant Hessian for ``nc`` cone slacks (cached)."""
        if nc not in self._P:
            n3 = 3 * self.n
            nz = n3 + 6 + nc
            P = np.zeros((nz, nz))
            P[:n3, :n3] = np.diag(2 * np.tile(self.step_weight, self.n))
            P[n3 : n3 + 6, n3 : n3 + 6] = 2 * self.slack_weight * np.eye(6)
            P[n3 + 6 :, n3 + 6 :] = 2 * self.cone_slack_weight * np.eye(nc)
            self._P[nc] = P
        return self._P[nc]

    def force_jacobian(self, cmd: GeneratorCommand) -> np.ndarray:
        """(3n, 3n) block-diagonal d f_i / d (T_i, alpha_i, beta_i)."""
        T, a, b = cmd.thrust, cmd.alpha, cmd.beta
        sa, ca, sb, cb = np.sin(a), np.cos(a), np.sin(b), np.cos(b)
        # columns d/dT, d/dalpha, d/dbeta of the local force [sb, -sa cb, ca cb] T
        local = np.zeros((self.n, 3, 3))  # (n, 3 rows, 3 cols)
        local[:, 0, 0], local[:, 1, 0], local[:, 2, 0] = sb, -sa * cb, ca * cb
        local[:, 1, 1], local[:, 2, 1] = -T * ca * cb, -T * sa * cb
        local[:, 0, 2], local[:, 1, 2], local[:, 2, 2] = T * cb, T * sa * sb, -T * ca * sb
        blocks = self.Rz @ local
        J = np.zeros((3 * self.n, 3 * self.n))
        J[self._rows, self._cols] = blocks.reshape(self.n, 9).ravel()
        return J

    def allocate(self, u: np.ndarray, dt: float) -> AllocationResult:
        """Allocate ``u`` from the previous command, ``dt`` seconds later."""
        u = np.asarray(u, dtype=float)
        n3 = 3 * self.n
        cmd0 = self.previous
        x0 = cmd0.as_vector()
        F0 = self.forces_of(cmd0).ravel()
        J = self.force_jacobian(cmd0)
        G_c, h_c = self.cone_rows(F0, J, cmd0)
        nc = len(h_c)
        # variables z = [d (3n), s (6), c (nc)]
        nz = n3 + 6 + nc
        # pull the forces toward the least-norm solution W^+ u (efficient, smooth); the
        # nullspace is then spent only where the limits (or the cones) require it
        F_star = self.W_pinv @ u
        P = self._hessian(nc).copy()
        P[:n3, :n3] += 2 * self.force_weight * (J.T @ J)
        q = np.zeros(nz)
        q[:n3] = 2 * self.force_weight * (J.T @ (F0 - F_star))
        A = np.zeros((6, nz))
        A[:, :n3] = self.W @ J
        A[:, n3 : n3 + 6] = -np.eye(6)
        b = u - self.W @ F0
        lim = self.limits
        step = lim.gimbal_rate_rad_s * max(dt, 1e-4)
        r = lim.gimbal_range_rad
        T0, a0, b0 = x0[0::3], x0[1::3], x0[2::3]
        lo = np.full(nz, -np.inf)
        hi = np.full(nz, np.inf)
        lo[0:n3:3], hi[0:n3:3] = lim.thrust_min_n - T0, lim.thrust_max_n - T0
        # a quadcopter turns about its tilt axis through differential thrust only as far as that
        # axis lies in its rotor plane (cos beta); near the twist singularity it is slow
        step_a = step * np.maximum(np.cos(b0), TILT_RATE_FLOOR)
        lo[1:n3:3], hi[1:n3:3] = np.maximum(-step_a, -r - a0), np.minimum(step_a, r - a0)
        rb = min(r, lim.twist_limit_rad)
        lo[2:n3:3], hi[2:n3:3] = np.maximum(-step, -rb - b0), np.minimum(step, rb - b0)
        lo[n3 + 6 :] = 0.0
        lo = np.minimum(lo, hi)
        G = h = None
        if nc:
            G = np.zeros((nc, nz))
            G[:, :n3] = G_c
            G[:, n3 + 6 :] = -np.eye(nc)
            h = h_c
        if self._solver is None or self._solver_nc != nc:
            solver = piqp.DenseSolver()
            solver.settings.verbose = False
            solver.setup(P, q, A, b, G, None, h, lo, hi)
            self._solver, self._solver_nc = solver, nc
        else:
            solver = self._solver
            solver.update(P=P, c=q, A=A, b=b, G=G, h_u=h, x_l=lo, x_u=hi)
        status = solver.solve()
        if status not in (piqp.PIQP_SOLVED, piqp.PIQP_MAX_ITER_REACHED):
            d = np.zeros(n3)  # keep the previous command
            slack = np.full(6, np.inf)
        else:
            d = solver.result.x[:n3]
            slack = solver.result.x[n3 : n3 + 6]
        x = x0 + d

        # the hard limits, exactly (the QP meets them only to its tolerance)
        T_lo, T_hi = lim.thrust_min_n, lim.thrust_max_n
        a_lo = np.maximum(cmd0.alpha - step_a, -r)
        a_hi = np.minimum(cmd0.alpha + step_a, r)
        b_lo = np.maximum(cmd0.beta - step, -rb)
        b_hi = np.minimum(cmd0.beta + step, rb)

        def limit(c: GeneratorCommand) -> GeneratorCommand:
            return GeneratorCommand(
                np.minimum(np.maximum(c.thrust, T_lo), T_hi),
                np.minimum(np.maximum(c.alpha, a_lo), a_hi),
                np.minimum(np.maximum(c.beta, b_lo), b_hi),
            )

        cmd = limit(GeneratorCommand(x[0::3].copy(), x[1::3].copy(), x[2::3].copy()))
        feasible = bool(np.linalg.norm(slack) < 1e-6 * max(1.0, float(np.linalg.norm(u))))
        if feasible:  # project onto W F = u: the linearization error vanishes
            F = self.forces_of(cmd).ravel()
            F = F + self.W_pinv @ (u - self.W @ F)
            self.previous = cmd  # unwrap the new angles next to this step's
            exact = self.command_of(F.reshape(self.n, 3))
            # the projection must not undo the limits; where it would, the request was not
            # reachable in this step and the limited command is reported as saturated
            clipped = limit(exact)
            limited = float(np.max(np.abs(clipped.as_vector() - exact.as_vector()))) > 1e-12
            cmd = clipped
            feasible = feasible and not limited
        return self.result(cmd, u, saturated=not feasible)
