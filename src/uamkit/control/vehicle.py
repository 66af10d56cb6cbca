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

import numpy as np

from uamkit.dynamics.vehicle import VehicleDynamics
from uamkit.models.platform import PlatformModel
from uamkit.spatial import cross3


def vee(S: np.ndarray) -> np.ndarray:
    """[S]_v of a skew-symmetric 3x3 matrix."""
    return np.array([S[2, 1], S[0, 2], S[1, 0]])


@dataclass(frozen=True)
class FlightGains:
    """Diagonal gains of eq. (12) (per axis; 1/s^2 etc.). Defaults: poles near 4 rad/s for
    position and 8 rad/s for attitude, slow integrators; chosen for 100 Hz with 20 ms delay."""

    k_v1: float = 6.0  # velocity error, 1/s
    k_v2: float = 12.0  # position error, 1/s^2
    k_v3: float = 4.0  # integral of the position error, 1/s^3
    k_w1: float = 12.0
    k_w2: float = 40.0
    k_w3: float = 15.0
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
        k = self.gains
        e_p = ref.p - p
        e_v = ref.v - v
        e_th = 0.5 * vee(R.T @ ref.R - ref.R.T @ R)
        e_w = R.T @ ref.R @ ref.w - w
        lim = k.integral_limit
        self.int_p = np.minimum(np.maximum(self.int_p + e_p * dt, -lim), lim)
        self.int_th = np.minimum(np.maximum(self.int_th + e_th * dt, -lim), lim)
        u_v = ref.a + k.k_v1 * e_v + k.k_v2 * e_p + k.k_v3 * self.int_p
        u_w = ref.dw + k.k_w1 * e_w + k.k_w2 * e_th + k.k_w3 * self.int_th
        props = self.dynamics.mass_properties(q_M)
        J = props.inertia_B_kgm2
        tau_g = self.dynamics.gravity_torque(q_M, R, props)
        force = props.mass_kg * R.T @ (u_v + np.array([0.0, 0.0, self.g]))
        torque = J @ u_w - (tau_g - cross3(w, J @ w))
        return np.concatenate([force, torque])
