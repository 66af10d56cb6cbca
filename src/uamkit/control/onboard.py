"""Onboard control of each quadcopter (Sec. V-A, low level, 500 Hz): two PID loops turn the
gimbal's tilting and twisting angles to their commands with tilting torques, combined with the
thrust command into the four rotor thrusts (mixing), saturated at the motors' limits.

With the gimbal passive, a quadcopter turns itself about the tilt axis (a_t = R_y(beta)^T e_x
in its own frame) and the twist axis (its y axis) by differential thrust, and, as the tilt axis
leans toward its thrust axis, by the rotors' differential drag torque.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from uamkit.models.params import PlatformParams
from uamkit.models.platform import ROTOR_SPIN, rotor_positions_m


@dataclass(frozen=True)
class GimbalGains:
    """PID gains of the gimbal angle loops: natural frequency (rad/s) and damping ratio scaled
    by the quadcopter inertia, plus an integral gain (1/s)."""

    omega_rad_s: float = 30.0
    damping: float = 0.8
    k_i: float = 2.0
    integral_limit_rad_s: float = 0.2


class Mixer:
    """Rotor thrusts of every quadcopter from (thrust, tau_x, tau_y, tau_z), saturated."""

    def __init__(self, params: PlatformParams):
        g = params.generator
        r = rotor_positions_m(params)
        spin = np.array(ROTOR_SPIN[: g.rotor_count])
        # rows: total thrust, torque about x (y_k t_k), about y (-x_k t_k), drag about z
        self.M = np.vstack(
            [np.ones(g.rotor_count), r[:, 1], -r[:, 0], -spin * g.rotor_torque_coefficient_m]
        )
        self.M_inv = np.ascontiguousarray(np.linalg.inv(self.M))
        # torque per newton of differential thrust about x, and of drag about z
        self.authority = (float(np.max(np.abs(r[:, 1]))), float(g.rotor_torque_coefficient_m))
        self.t_min, self.t_max = g.rotor_thrust_min_n, g.rotor_thrust_max_n

    def mix(self, wrench: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rotor thrusts (n, 4) for rows (thrust, tau_x, tau_y, tau_z) and which were clipped."""
        w = np.ascontiguousarray(np.atleast_2d(wrench), dtype=float)
        rotor = np.empty((len(w), self.M.shape[1]))
        clipped = np.empty(rotor.shape, dtype=np.bool_)
        for i in range(len(w)):
            _mix(w[i], self.M_inv, self.t_min, self.t_max, rotor[i], clipped[i])
        return rotor, clipped


@numba.njit("void(f8[::1], f8[:, ::1], f8, f8, f8[::1], b1[::1])", cache=True)
def _mix(
    wrench: np.ndarray,
    M_inv: np.ndarray,
    t_min: float,
    t_max: float,
    rotor: np.ndarray,
    clipped: np.ndarray,
) -> None:
    """Rotor thrusts of one quadcopter for (thrust, tau_x, tau_y, tau_z), clipped to the
    motors' range; written into ``rotor`` with the clipped flags."""
    for k in range(M_inv.shape[0]):
        t = 0.0
        for c in range(4):
            t += M_inv[k, c] * wrench[c]
        tc = min(max(t, t_min), t_max)
        rotor[k] = tc
        clipped[k] = abs(tc - t) > 1e-9


@numba.njit(
    "void(f8[::1], f8[:, ::1], f8[:, ::1], f8[:, ::1], f8[:, ::1], f8[::1], f8, f8[::1],"
    " f8[:, ::1], f8, f8, f8[:, ::1], b1[:, ::1])",
    cache=True,
)
def gimbal_step(
    thrust: np.ndarray,
    cmd: np.ndarray,
    angles: np.ndarray,
    rates: np.ndarray,
    integral: np.ndarray,
    gains: np.ndarray,
    dt: float,
    authority: np.ndarray,
    M_inv: np.ndarray,
    t_min: float,
    t_max: float,
    rotor: np.ndarray,
    clipped: np.ndarray,
) -> None:
    """One onboard period of every generator (see :meth:`GimbalControllers.update`); writes the
    rotor thrusts and clipped flags, and advances the integrals in place.
    ``gains`` = [kp_tilt, kp_twist, kd_tilt, kd_twist, k_i, integral limit]."""
    ax, az = authority[0], authority[1]
    lim = gains[5]
    wrench = np.empty(4)
    for i in range(thrust.shape[0]):
        tau = np.empty(2)
        for j in range(2):
            e = cmd[i, j] - angles[i, j]
            if j == 0:  # the tilting angle wraps
                e = (e + math.pi) % (2.0 * math.pi) - math.pi
            integral[i, j] = min(max(integral[i, j] + e * dt, -lim), lim)
            kp = gains[j]
            tau[j] = kp * e - gains[2 + j] * rates[i, j] + kp * gains[4] * integral[i, j]
        # torque along the tilt axis a_t = (cos b, 0, sin b) and the twist axis e_y, in the
        # quadcopter's frame. The tilt torque tau_a = tau_x cos b + tau_z sin b can come from
        # differential thrust (tau_x) or from the rotors' much weaker drag (tau_z): split it
        # with the least effort relative to each one's authority (the rest of (tau_x, 0, tau_z),
        # across both gimbal axes, goes into the frame through the gimbal). Near |b| = pi/2 the
        # tilt axis turns into the thrust axis and only drag is left.
        cb, sb = math.cos(angles[i, 1]), math.sin(angles[i, 1])
        share = tau[0] / (ax * ax * cb * cb + az * az * sb * sb)
        wrench[0] = thrust[i]
        wrench[1] = share * ax * ax * cb
        wrench[2] = tau[1]
        wrench[3] = share * az * az * sb
        _mix(wrench, M_inv, t_min, t_max, rotor[i], clipped[i])


class GimbalControllers:
    """PID on (alpha, beta) of every generator, inertia-scaled gains, then the mixer."""

    def __init__(self, params: PlatformParams, gains: GimbalGains | None = None):
        self.gains = gains or GimbalGains()
        I = params.generator.body.inertia_diag_kgm2
        w, z = self.gains.omega_rad_s, self.gains.damping
        self.kp = np.array([I[0], I[1]]) * w * w
        self.kd = np.array([I[0], I[1]]) * 2 * z * w
        self.n = len(params.generator.yaw_offsets_rad)
        self.integral = np.zeros((self.n, 2))
        self.mixer = Mixer(params)
        g = self.gains
        # the compiled step's forms: [kp (2), kd (2), k_i, integral limit], [tilt, twist authority]
        self.kernel_gains = np.array([*self.kp, *self.kd, g.k_i, g.integral_limit_rad_s])
        self.authority = np.array(self.mixer.authority)

    def update(
        self,
        thrust: np.ndarray,
        cmd_angles: np.ndarray,
        angles: np.ndarray,
        rates: np.ndarray,
        dt: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Rotor thrusts (n, 4) and clipped flags for commanded thrust (n,) and angles (n, 2),
        from measured angles and rates (n, 2)."""
        rotors = self.mixer.M.shape[1]
        rotor = np.empty((self.n, rotors))
        clipped = np.empty((self.n, rotors), dtype=np.bool_)
        mx, f = self.mixer, np.ascontiguousarray
        gimbal_step(
            f(thrust, float), f(cmd_angles, float), f(angles, float), f(rates, float),
            self.integral, self.kernel_gains, float(dt), self.authority, mx.M_inv, mx.t_min,
            mx.t_max, rotor, clipped,
        )  # fmt: skip
        return rotor, clipped
