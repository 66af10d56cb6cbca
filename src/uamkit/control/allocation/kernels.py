"""Compiled kernels of the allocation (numba): the force <-> actuator maps of eq. (2) and the
allocation step with its limits relaxed. They run at the remote-PC rate inside the closed
loop, where NumPy's per-call overhead on 4-element arrays would cost more than the maths."""

from __future__ import annotations

import math

import numba
import numpy as np

from uamkit.models import aero
from uamkit.records import bundle

# explicit signatures: compiled (or loaded from numba's cache) on import, never inside a timed
# loop; C-contiguous float64 arrays only
F1, F2, F3 = "f8[::1]", "f8[:, ::1]", "f8[:, :, ::1]"


@numba.njit(f"{F2}({F1}, {F1}, {F1}, {F3})", cache=True)
def generator_forces(
    thrust: np.ndarray, alpha: np.ndarray, beta: np.ndarray, Rz: np.ndarray
) -> np.ndarray:
    """(n, 3) body-frame forces Rz_i [sin b, -sin a cos b, cos a cos b] T of every generator."""
    n = thrust.shape[0]
    out = np.empty((n, 3))
    for i in range(n):
        cb = math.cos(beta[i]) * thrust[i]
        lx = math.sin(beta[i]) * thrust[i]
        ly = -math.sin(alpha[i]) * cb
        lz = math.cos(alpha[i]) * cb
        for r in range(3):
            out[i, r] = Rz[i, r, 0] * lx + Rz[i, r, 1] * ly + Rz[i, r, 2] * lz
    return out


@numba.njit("f8(f8, f8)", cache=True)
def _wrap_near(x: float, ref: float) -> float:
    """``x`` moved by whole turns to within half a turn of ``ref``."""
    return ref + (x - ref + math.pi) % (2.0 * math.pi) - math.pi


@numba.njit(f"Tuple(({F1}, {F1}, {F1}))({F2}, {F3}, {F1}, {F1})", cache=True)
def generator_commands(
    forces: np.ndarray, Rz: np.ndarray, alpha0: np.ndarray, beta0: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The exact (T, alpha, beta) of each force (inverse of eq. 2). Of the two gimbal solutions
    (alpha, beta) and (alpha + pi, pi - beta), which point the thrust the same way, the one
    nearer the previous angles (alpha0, beta0) is taken, alpha unwrapped next to alpha0, so that
    the gimbals never swing half a turn; a zero force keeps the previous angles."""
    n = forces.shape[0]
    T, a, b = np.empty(n), np.empty(n), np.empty(n)
    for i in range(n):
        # local force: Rz_i^T f_i
        lx = Rz[i, 0, 0] * forces[i, 0] + Rz[i, 1, 0] * forces[i, 1] + Rz[i, 2, 0] * forces[i, 2]
        ly = Rz[i, 0, 1] * forces[i, 0] + Rz[i, 1, 1] * forces[i, 1] + Rz[i, 2, 1] * forces[i, 2]
        lz = Rz[i, 0, 2] * forces[i, 0] + Rz[i, 1, 2] * forces[i, 1] + Rz[i, 2, 2] * forces[i, 2]
        t = math.sqrt(lx * lx + ly * ly + lz * lz)
        T[i] = t
        if t < 1e-9:
            a[i], b[i] = alpha0[i], beta0[i]
            continue
        bi = math.asin(min(max(lx / t, -1.0), 1.0))
        ai = math.atan2(-ly, lz)
        a1 = _wrap_near(ai, alpha0[i])
        a2 = _wrap_near(ai + math.pi, alpha0[i])
        b2 = _wrap_near(math.pi - bi, beta0[i])
        if abs(a1 - alpha0[i]) + abs(bi - beta0[i]) <= abs(a2 - alpha0[i]) + abs(b2 - beta0[i]):
            a[i], b[i] = a1, bi
        else:
            a[i], b[i] = a2, b2
    return T, a, b


@numba.njit(f"{F2}({F1}, {F1}, {F1}, {F3})", cache=True)
def force_jacobian(
    thrust: np.ndarray, alpha: np.ndarray, beta: np.ndarray, Rz: np.ndarray
) -> np.ndarray:
    """(3n, 3n) block-diagonal d f_i / d (T_i, alpha_i, beta_i)."""
    n = thrust.shape[0]
    J = np.zeros((3 * n, 3 * n))
    local = np.empty((3, 3))
    for i in range(n):
        T = thrust[i]
        sa, ca = math.sin(alpha[i]), math.cos(alpha[i])
        sb, cb = math.sin(beta[i]), math.cos(beta[i])
        # columns d/dT, d/dalpha, d/dbeta of the local force [sb, -sa cb, ca cb] T
        local[0, 0], local[1, 0], local[2, 0] = sb, -sa * cb, ca * cb
        local[0, 1], local[1, 1], local[2, 1] = 0.0, -T * ca * cb, -T * sa * cb
        local[0, 2], local[1, 2], local[2, 2] = T * cb, T * sa * sb, -T * ca * sb
        for r in range(3):
            for c in range(3):
                J[3 * i + r, 3 * i + c] = (
                    Rz[i, r, 0] * local[0, c]
                    + Rz[i, r, 1] * local[1, c]
                    + Rz[i, r, 2] * local[2, c]
                )
    return J


@numba.njit(f"{F1}({F2}, {F1})", cache=True)
def _spd_solve(K: np.ndarray, b: np.ndarray) -> np.ndarray:
    """K^-1 b for a symmetric positive definite K (Cholesky; LAPACK's call overhead is most of
    the cost at this size). The step weights keep K's diagonal away from zero."""
    n = K.shape[0]
    L = np.zeros((n, n))
    for j in range(n):
        s = K[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        L[j, j] = math.sqrt(s)
        for i in range(j + 1, n):
            s = K[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / L[j, j]
    y = np.empty(n)
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= L[i, k] * y[k]
        y[i] = s / L[i, i]
    x = np.empty(n)
    for i in range(n - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, n):
            s -= L[k, i] * x[k]
        x[i] = s / L[i, i]
    return x


@numba.njit(
    f"Tuple(({F1}, {F1}, b1))({F2}, {F2}, {F1}, {F1}, {F1}, {F1}, f8, f8, {F1}, {F1})",
    cache=True,
)
def relaxed_step(
    J: np.ndarray,
    W: np.ndarray,
    F0: np.ndarray,
    F_star: np.ndarray,
    u: np.ndarray,
    step_weight: np.ndarray,
    force_weight: float,
    slack_weight: float,
    lo: np.ndarray,
    hi: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, bool]:
    """The allocation QP's minimizer with its bounds dropped:

        min d' H d + lam |F0 + J d - F*|^2 + rho |s|^2   s.t.  W (F0 + J d) - s = u,

    i.e. (H + lam J'J + rho (WJ)'(WJ)) d = lam J'(F* - F0) + rho (WJ)'(u - W F0), s = W (F0 + J d) - u,
    and whether it satisfies the bounds lo <= d <= hi: there it is the QP's solution (the
    problem is convex)."""
    # J is block diagonal (3 x 3 per generator): the products are written out block by block
    # (BLAS's call overhead would be most of the cost at this size)
    nz, nw = J.shape[0], W.shape[0]
    WJ = np.zeros((nw, nz))
    for r in range(nw):
        for c in range(nz):
            g = 3 * (c // 3)
            WJ[r, c] = W[r, g] * J[g, c] + W[r, g + 1] * J[g + 1, c] + W[r, g + 2] * J[g + 2, c]
    b = u.copy()
    for r in range(nw):
        for c in range(nz):
            b[r] -= W[r, c] * F0[c]
    K = np.empty((nz, nz))
    rhs = np.zeros(nz)
    for i in range(nz):
        gi = 3 * (i // 3)
        for j in range(nz):
            s = 0.0
            for r in range(nw):
                s += WJ[r, i] * WJ[r, j]
            s *= slack_weight
            if 3 * (j // 3) == gi:  # J'J: within the generator's block only
                s += force_weight * (
                    J[gi, i] * J[gi, j] + J[gi + 1, i] * J[gi + 1, j] + J[gi + 2, i] * J[gi + 2, j]
                )
            K[i, j] = s
        K[i, i] += step_weight[i]
        for r in range(3):
            rhs[i] += force_weight * J[gi + r, i] * (F_star[gi + r] - F0[gi + r])
        for r in range(nw):
            rhs[i] += slack_weight * WJ[r, i] * b[r]
    d = _spd_solve(K, rhs)
    tol = 1e-12
    inside = True
    for k in range(d.shape[0]):
        if d[k] < lo[k] - tol or d[k] > hi[k] + tol:
            inside = False
    slack = -b
    for r in range(nw):
        for c in range(nz):
            slack[r] += WJ[r, c] * d[c]
    return d, slack, inside


@numba.njit(
    f"Tuple(({F1}, b1, {F2}, {F1}))({F1}, {F1}, {F1}, {F1}, {F1}, {F1}, {F2}, {F2}, {F3})",
    cache=True,
)
def finish_step(
    x0: np.ndarray,
    d: np.ndarray,
    slack: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    u: np.ndarray,
    W: np.ndarray,
    W_pinv: np.ndarray,
    Rz: np.ndarray,
) -> tuple[np.ndarray, bool, np.ndarray, np.ndarray]:
    """The command [T_1, a_1, b_1, ...] after the step ``d`` from ``x0``, and whether the
    wrench ``u`` is met exactly. The step is clipped to the hard limits (the QP meets them only
    to its tolerance); where the wrench slack vanished, the forces are projected onto W F = u
    (F <- F + W^+ (u - W F): the linearization error vanishes) and turned back into angles next
    to the step's; the projection must not undo the limits: where it would, the request was not
    reachable in this step and the limited command is reported as not exact. Also returns the
    command's forces (n, 3) and the wrench W F they make."""
    n3 = x0.shape[0]
    n = n3 // 3
    x = np.empty(n3)
    for k in range(n3):
        x[k] = min(max(x0[k] + d[k], x0[k] + lo[k]), x0[k] + hi[k])
    exact = math.sqrt(np.sum(slack * slack)) < 1e-6 * max(1.0, math.sqrt(np.sum(u * u)))
    if exact:
        T, a, b = x[0::3].copy(), x[1::3].copy(), x[2::3].copy()
        F = generator_forces(T, a, b, Rz).ravel()
        F = F + W_pinv @ (u - W @ F)
        Te, ae, be = generator_commands(F.reshape(n, 3), Rz, a, b)
        for i in range(n):
            for k, v in ((3 * i, Te[i]), (3 * i + 1, ae[i]), (3 * i + 2, be[i])):
                c = min(max(v, x0[k] + lo[k]), x0[k] + hi[k])
                if abs(c - v) > 1e-12:
                    exact = False
                x[k] = c
    forces = generator_forces(x[0::3].copy(), x[1::3].copy(), x[2::3].copy(), Rz)
    return x, exact, forces, W @ forces.ravel()


@numba.njit(f"Tuple(({F1}, {F1}))({F1}, {F1}, {F1}, f8, f8, f8, f8, f8, f8)", cache=True)
def step_bounds(
    thrust: np.ndarray,
    alpha: np.ndarray,
    beta: np.ndarray,
    thrust_min: float,
    thrust_max: float,
    step: float,
    gimbal_range: float,
    twist_range: float,
    tilt_rate_floor: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Bounds (lo, hi) of the actuator step [dT, d_alpha, d_beta] per generator from the
    command (thrust, alpha, beta): thrust range, gimbal range, and the gimbal rate over one
    period (``step`` rad). A quadcopter turns about its tilt axis through differential thrust
    only as far as that axis lies in its rotor plane (cos beta), so the tilting step shrinks
    toward the twist singularity, to no less than ``tilt_rate_floor`` of the rate limit."""
    n = thrust.shape[0]
    lo, hi = np.empty(3 * n), np.empty(3 * n)
    for i in range(n):
        step_a = step * max(math.cos(beta[i]), tilt_rate_floor)
        lo[3 * i] = thrust_min - thrust[i]
        hi[3 * i] = thrust_max - thrust[i]
        lo[3 * i + 1] = max(-step_a, -gimbal_range - alpha[i])
        hi[3 * i + 1] = min(step_a, gimbal_range - alpha[i])
        lo[3 * i + 2] = max(-step, -twist_range - beta[i])
        hi[3 * i + 2] = min(step, twist_range - beta[i])
        for k in range(3 * i, 3 * i + 3):  # outside the range already: no step
            lo[k] = min(lo[k], hi[k])
    return lo, hi


# allocation_step's scalar settings (``params``): the weights of the forces' step and of the
# slack, the thrust range, the step the gimbals may take this period, their ranges and the
# tilting rate's floor, then the target's shift: its step and largest size, and the twist's
# pull (weight, soft angle, cap)
ALLOCATION_STEP, ALLOCATION_STEP_T = bundle(
    "force_weight",
    "slack_weight",
    "thrust_min",
    "thrust_max",
    "step",
    "gimbal_range",
    "twist_range",
    "tilt_rate_floor",
    "shift_step",
    "max_shift",
    "twist_weight",
    "twist_soft",
    "twist_cap",
)
# the jet model's constants (``jet``): rotor radius, air density, loss per inflow speed,
# the rotors' spacing and the frame's share of a jet's push
JET, JET_T = bundle("rotor_radius", "air_density", "loss_per_speed", "spacing", "frame_weight")
_1, _2, _3 = numba.float64[::1], numba.float64[:, ::1], numba.float64[:, :, ::1]
_B = numba.boolean


@numba.njit(
    numba.types.Tuple((_1, _B, _2, _1, _B))(
        _1,
        _1,
        _2,
        _2,
        _3,
        _1,
        ALLOCATION_STEP_T,
        _1,
        _B,
        _2,
        _2,
        JET_T,
        _1,
        _1,
        _2,
        _1,
        _1,
        _1,
        _1,
    ),
    cache=True,
)
def allocation_step(
    x0: np.ndarray,
    u: np.ndarray,
    W: np.ndarray,
    W_pinv: np.ndarray,
    Rz: np.ndarray,
    step_weight: np.ndarray,
    params: np.ndarray,
    shift: np.ndarray,
    downwash: bool,
    centres: np.ndarray,
    tangents: np.ndarray,
    jet: np.ndarray,
    d: np.ndarray,
    slack: np.ndarray,
    J: np.ndarray,
    F0: np.ndarray,
    F_star: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
) -> tuple[np.ndarray, bool, np.ndarray, np.ndarray, bool]:
    """One whole allocation call from the command ``x0`` in one compiled call (the closed
    loop's form of the nullspace allocation): the forces F0 of ``x0``,
    the target F* = W^+ u + ``shift`` plus, with ``downwash``, the jets' and the twist's shift
    (:func:`uamkit.models.aero.downwash_shift` with the jet constants ``jet`` = [radius, rho,
    loss per speed, spacing, frame weight]), the relaxed step and, where it is inside its
    bounds, the finished command. Returns (x, exact, forces, wrench, inside); where not inside,
    ``J``, ``F0``, ``F_star``, ``lo`` and ``hi`` hold what the QP needs, and x is ``x0``.
    ``params``: an ALLOCATION_STEP, ``jet`` a JET."""
    n = x0.shape[0] // 3
    p, j = params[0], jet[0]
    T, a, b = x0[0::3].copy(), x0[1::3].copy(), x0[2::3].copy()
    F0[:] = generator_forces(T, a, b, Rz).ravel()
    F_star[:] = W_pinv @ u + shift
    if downwash:
        F_star += aero.downwash_shift(
            centres,
            F0,
            j.rotor_radius,
            j.air_density,
            j.loss_per_speed,
            j.spacing,
            j.frame_weight,
            p.shift_step,
            p.max_shift,
            tangents,
            p.twist_weight,
            p.twist_soft,
            p.twist_cap,
        )
    J[:] = force_jacobian(T, a, b, Rz)
    lo_, hi_ = step_bounds(
        T,
        a,
        b,
        p.thrust_min,
        p.thrust_max,
        p.step,
        p.gimbal_range,
        p.twist_range,
        p.tilt_rate_floor,
    )
    lo[:], hi[:] = lo_, hi_
    d_, s_, inside = relaxed_step(
        J, W, F0, F_star, u, step_weight, p.force_weight, p.slack_weight, lo, hi
    )
    d[:], slack[:] = d_, s_
    if not inside:
        return x0.copy(), False, np.zeros((n, 3)), np.zeros(W.shape[0]), False
    x, exact, forces, wrench = finish_step(x0, d, slack, lo, hi, u, W, W_pinv, Rz)
    return x, exact, forces, wrench, True
