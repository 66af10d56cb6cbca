"""Nullspace-based allocation (after Su et al., RA-L 2021): the exact wrench under limits.

Every solution of W F = u is F = W^+ u + N z. Rather than search z directly, each call
linearizes F(T, alpha, beta) at the previous command, F ~ F0 + J d, and solves a small QP for
the actuator step d (and a heavily penalized wrench slack s):

    min  d' H d + lam |F0 + J d - F*|^2 + rho |s|^2
    s.t. W (F0 + J d) - s = u
         T_min <= T0 + dT <= T_max, |d_alpha|, |d_beta| <= rate * dt, angles within range

then evaluates F at the new actuator values and projects it back onto W F = u
(F <- F + W^+ (u - W F)), so the linearization error vanishes. The pull toward the
least-norm forces keeps the solution efficient; the step term keeps commands smooth. A request outside the feasible set is
met as closely as the limits allow (the slack takes the rest) and reported as saturated.
"""

from __future__ import annotations

import math

import numpy as np
import piqp

from uamkit.control.allocation import kernels
from uamkit.control.allocation.base import (
    AllocationLimits,
    AllocationResult,
    AllocatorBase,
    GeneratorCommand,
)
from uamkit.models.params import PlatformParams
from uamkit.records import compiled, pack

# the allocation step as compiled, called without numba's dispatch (records.compiled)
_STEP = compiled(kernels.allocation_step)

TILT_RATE_FLOOR = 0.2  # share of the gimbal rate limit left to the tilt at the twist limit


class NullspaceAllocator(AllocatorBase):
    """Exact wrench within thrust and gimbal range and rate limits."""

    name = "nullspace"
    # per generator: dT (1/N^2), d_alpha, d_beta (1/rad^2). The gimbals' steps cost far more
    # than the pull toward the least-norm forces: near a large twist a small change of force
    # turns alpha a lot, and a quadcopter that cannot follow its gimbal command (the rate
    # limit) makes the allocation saturate and bang its thrusts; the nullspace is there to
    # spread the forces so that the gimbals move smoothly
    step_weight = np.array([0.01, 20.0, 20.0])
    force_weight = 0.05  # on |F - W^+ u|^2 (1/N^2)
    slack_weight = 1e6  # on the wrench slack

    def __init__(self, params: PlatformParams, limits: AllocationLimits | None = None):
        super().__init__(params, limits)
        self._solver: piqp.DenseSolver | None = None
        self._step_weights = np.tile(self.step_weight, self.n)
        n3 = 3 * self.n
        P = np.zeros((n3 + 6, n3 + 6))  # the QP's constant Hessian, z = [d (3n), s (6)]
        P[:n3, :n3] = np.diag(2 * self._step_weights)
        P[n3:, n3:] = 2 * self.slack_weight * np.eye(6)
        self._P = P
        self._no_shift = np.zeros(n3)
        # the compiled step's settings (kernels.ALLOCATION_STEP; the step is set per call), its
        # shift (none here: the jets' constants are placeholders) and its work arrays
        lim = self.limits
        self._params = pack(
            kernels.ALLOCATION_STEP,
            force_weight=self.force_weight,
            slack_weight=self.slack_weight,
            thrust_min=lim.thrust_min_n,
            thrust_max=lim.thrust_max_n,
            step=0.0,
            gimbal_range=lim.gimbal_range_rad,
            twist_range=min(lim.gimbal_range_rad, lim.twist_limit_rad),
            tilt_rate_floor=TILT_RATE_FLOOR,
            shift_step=0.0,
            max_shift=0.0,
            twist_weight=0.0,
            twist_soft=0.0,
            twist_cap=0.0,
        )
        self._downwash = False
        # the shift of this class's target_shift is compiled into the step (none here, the
        # jets' in the downwash-aware allocation); a subclass's own runs in Python
        self._compiled_shift = type(self).target_shift is NullspaceAllocator.target_shift
        no_jets = pack(kernels.JET, **dict.fromkeys(kernels.JET.names or (), 0.0))
        self._jets = (np.zeros((self.n, 3)), np.zeros((self.n, 3)), no_jets)
        self._bound: tuple[tuple, tuple] | None = None
        z = np.zeros
        self._work = (z(n3), z(6), z((n3, n3)), z(n3), z(n3), z(n3), z(n3))

    def target_shift(self, F0: np.ndarray) -> np.ndarray:
        """How far from the least-norm forces W^+ u the allocation is pulled (3n,), given the
        previous command's forces ``F0``: nowhere here (a subclass moves it)."""
        return self._no_shift

    def force_jacobian(self, cmd: GeneratorCommand) -> np.ndarray:
        """(3n, 3n) block-diagonal d f_i / d (T_i, alpha_i, beta_i)."""
        return kernels.force_jacobian(cmd.thrust, cmd.alpha, cmd.beta, self.Rz)

    def _solve_qp(
        self,
        J: np.ndarray,
        F0: np.ndarray,
        F_star: np.ndarray,
        u: np.ndarray,
        lo_d: np.ndarray,
        hi_d: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The allocation QP with its limits (PIQP): the actuator step d and the wrench slack."""
        n3 = 3 * self.n
        nz = n3 + 6  # variables z = [d (3n), s (6)]
        P = self._P.copy()
        P[:n3, :n3] += 2 * self.force_weight * (J.T @ J)
        q = np.zeros(nz)
        q[:n3] = 2 * self.force_weight * (J.T @ (F0 - F_star))
        A = np.zeros((6, nz))
        A[:, :n3] = self.W @ J
        A[:, n3 : n3 + 6] = -np.eye(6)
        b = u - self.W @ F0
        lo = np.full(nz, -np.inf)
        hi = np.full(nz, np.inf)
        lo[:n3], hi[:n3] = lo_d, hi_d
        if self._solver is None:
            solver = piqp.DenseSolver()
            solver.settings.verbose = False
            solver.setup(P, q, A, b, None, None, None, lo, hi)
            self._solver = solver
        else:
            solver = self._solver
            solver.update(P=P, c=q, A=A, b=b, x_l=lo, x_u=hi)
        status = solver.solve()
        if status not in (piqp.PIQP_SOLVED, piqp.PIQP_MAX_ITER_REACHED):
            return np.zeros(n3), np.full(6, np.inf)  # keep the previous command
        return solver.result.x[:n3].copy(), solver.result.x[n3 : n3 + 6].copy()

    def allocate(self, u: np.ndarray, dt: float) -> AllocationResult:
        """Allocate ``u`` from the previous command, ``dt`` seconds later: the forces are pulled
        toward the least-norm solution W^+ u (efficient, smooth; a subclass may shift it) and
        the nullspace is spent only where the limits require it. Most of the time no limit
        binds: the minimizer without them is the QP's solution, and the whole call is one
        compiled step; otherwise the QP is solved."""
        u = np.ascontiguousarray(u, dtype=float)
        x0 = self._x
        p, w = self._params, self._work
        p["step"] = self.limits.gimbal_rate_rad_s * max(dt, 1e-4)
        shift = self._no_shift
        if not self._compiled_shift:  # a subclass's own target_shift, in Python
            cmd0 = self.previous
            F0 = kernels.generator_forces(cmd0.thrust, cmd0.alpha, cmd0.beta, self.Rz)
            shift = np.ascontiguousarray(self.target_shift(F0.ravel()), dtype=float)
        if self._bound is None:  # the step's fixed arguments, bound once
            self._bound = (
                (self.W, self.W_pinv, self.Rz, self._step_weights, p),
                (self._downwash, *self._jets, *w),
            )
        head, tail = self._bound
        x, exact, forces, wrench, inside = _STEP(x0, u, *head, shift, *tail)
        if not inside:
            d, slack, J, F0, F_star, lo, hi = w
            d, slack = self._solve_qp(J, F0, F_star, u, lo, hi)
            x, exact, forces, wrench = kernels.finish_step(
                x0, d, slack, lo, hi, u, self.W, self.W_pinv, self.Rz
            )
        cmd = _command(x)
        self._previous, self._x = cmd, x  # (the previous setter, without re-packing x)
        residual = math.hypot(*(wrench - u))
        return AllocationResult(cmd, forces, wrench, residual, not exact)


def _command(x: np.ndarray) -> GeneratorCommand:
    """The command of [T_1, a_1, b_1, ..., T_n, a_n, b_n]."""
    return GeneratorCommand(x[0::3].copy(), x[1::3].copy(), x[2::3].copy())
