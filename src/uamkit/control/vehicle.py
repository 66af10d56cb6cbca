"""High-level flight control (Sec. V-A, eqs. 11-14): feedback linearization of eq. (1).

    u_v = dv_r + K_v1 e_v + K_v2 e_p + K_v3 int e_p
    u_w = dw_r + K_w1 e_w + K_w2 e_th + K_w3 int e_th
    u_d = [ m R^T (u_v + g z_W) ;  J(q_M) u_w - (tau_g(q_M, R) - w x J w) ]

with e_p = p_r - p, e_v = v_r - v, e_th = 1/2 [R^T R_r - R_r^T R]_v, e_w = R^T R_r w_r - w.
The error dynamics are the stable third-order systems of eq. (14). (The paper prints
u_v - g z with z pointing down; with z up, as here, the weight is compensated by + g z.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from uamkit.dynamics.vehicle import VehicleDynamics
from uamkit.models.platform import PlatformModel


@dataclass(frozen=True)
class FlightGains:
    """Diagonal gains of eq. (12) (per axis; 1/s^2 etc.). Defaults: the error dynamics of
    eq. (14) have a pole pair near -3.9 +- 1.9j rad/s and a slow integrator pole (-0.54) for
    position, poles at -7.2, -2.8 and -2.0 for attitude; chosen for 100 Hz with 20 ms delay
    (the attitude loop is limited by how fast the quadcopters turn their gimbals; faster
    position poles or attitude gains upset the flips, see the README)."""

    k_v1: float = 8.25  # velocity error, 1/s
    k_v2: float = 22.7  # position error, 1/s^2
    k_v3: float = 10.0  # integral of the position error, 1/s^3
    k_w1: float = 12.0
    k_w2: float = 40.0
    k_w3: float = 40.0
    integral_limit: float = 0.5  # clamp of each integral (m s or rad s)


@dataclass(frozen=True)
class FlightReference:
    """Reference of the body frame at one instant (world position, body angular rates)."""

    p: np.ndarray
    v: np.ndarray
    a: np.ndarray
    R: np.ndarray
    w: np.ndarray  # body frame
    dw: np.ndarray  # body frame


class FlightController:
    """Eqs. (11)-(13); ``update`` once per high-level period."""

    def __init__(self, platform: PlatformModel, gains: FlightGains | None = None):
        self.gains = gains or FlightGains()
        self.dynamics = VehicleDynamics(platform)
        self.g = platform.params.gravity_m_s2
        self.int_p = np.zeros(3)
        self.int_th = np.zeros(3)
        k = self.gains
        self._gains = np.array([k.k_v1, k.k_v2, k.k_v3, k.k_w1, k.k_w2, k.k_w3, k.integral_limit])

    def reset(self) -> None:
        """Clear the integrators."""
        self.int_p[:] = 0.0
        self.int_th[:] = 0.0

    def update(
        self,
        ref: FlightReference,
        p: np.ndarray,
        v: np.ndarray,
        R: np.ndarray,
        w: np.ndarray,
        q_M: np.ndarray,
        dt: float,
    ) -> np.ndarray:
        """Desired body wrench u_d = [force (N); torque (N m)] in F_B."""
        props = self.dynamics.mass_properties(q_M)
        f = np.ascontiguousarray
        return _feedback_linearization(
            f(ref.p, float),
            f(ref.v, float),
            f(ref.a, float),
            f(ref.R, float),
            f(ref.w, float),
            f(ref.dw, float),
            f(p, float),
            f(v, float),
            f(R, float),
            f(w, float),
            self.int_p,
            self.int_th,
            self._gains,
            float(dt),
            props.mass_kg,
            props.com_B_m,
            props.inertia_B_kgm2,
            self.g,
        )


@numba.njit(
    "f8[::1](f8[::1], f8[::1], f8[::1], f8[:, ::1], f8[::1], f8[::1], f8[::1], f8[::1],"
    " f8[:, ::1], f8[::1], f8[::1], f8[::1], f8[::1], f8, f8, f8[::1], f8[:, ::1], f8)",
    cache=True,
)
def _feedback_linearization(
    p_r: np.ndarray,
    v_r: np.ndarray,
    a_r: np.ndarray,
    R_r: np.ndarray,
    w_r: np.ndarray,
    dw_r: np.ndarray,
    p: np.ndarray,
    v: np.ndarray,
    R: np.ndarray,
    w: np.ndarray,
    int_p: np.ndarray,
    int_th: np.ndarray,
    gains: np.ndarray,
    dt: float,
    mass: float,
    com: np.ndarray,
    J: np.ndarray,
    g: float,
) -> np.ndarray:
    """Eqs. (11)-(13) (see the module docstring); advances the integrals in place.
    ``gains`` = [k_v1, k_v2, k_v3, k_w1, k_w2, k_w3, integral limit]."""
    lim = gains[6]
    E = R.T @ R_r  # R^T R_r
    e_th = 0.5 * np.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])
    e_w = E @ w_r - w
    u_v = np.empty(3)
    u_w = np.empty(3)
    for k in range(3):
        e_p = p_r[k] - p[k]
        int_p[k] = min(max(int_p[k] + e_p * dt, -lim), lim)
        int_th[k] = min(max(int_th[k] + e_th[k] * dt, -lim), lim)
        u_v[k] = a_r[k] + gains[0] * (v_r[k] - v[k]) + gains[1] * e_p + gains[2] * int_p[k]
        u_w[k] = dw_r[k] + gains[3] * e_w[k] + gains[4] * e_th[k] + gains[5] * int_th[k]
    u_v[2] += g
    out = np.empty(6)
    out[:3] = mass * (R.T @ u_v)
    # tau_g = c x (R^T (-m g z_W)) and the gyroscopic term w x J w
    f_g = -mass * g * R[2]
    Jw = J @ w
    Ju = J @ u_w
    out[3] = Ju[0] - (com[1] * f_g[2] - com[2] * f_g[1]) + (w[1] * Jw[2] - w[2] * Jw[1])
    out[4] = Ju[1] - (com[2] * f_g[0] - com[0] * f_g[2]) + (w[2] * Jw[0] - w[0] * Jw[2])
    out[5] = Ju[2] - (com[0] * f_g[1] - com[1] * f_g[0]) + (w[0] * Jw[1] - w[1] * Jw[0])
    return out
