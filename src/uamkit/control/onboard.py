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
        self.M_inv = np.linalg.inv(self.M)
        # torque per newton of differential thrust about x, and of drag about z
        self.authority = (float(np.max(np.abs(r[:, 1]))), float(g.rotor_torque_coefficient_m))
        self.t_min, self.t_max = g.rotor_thrust_min_n, g.rotor_thrust_max_n

    def mix(self, wrench: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rotor thrusts (n, 4) for rows (thrust, tau_x, tau_y, tau_z) and which were clipped."""
        t = wrench @ self.M_inv.T
        clipped = np.minimum(np.maximum(t, self.t_min), self.t_max)
        return clipped, np.abs(clipped - t) > 1e-9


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
        e = cmd_angles - angles
        e[:, 0] = np.remainder(e[:, 0] + math.pi, 2 * math.pi) - math.pi
        lim = self.gains.integral_limit_rad_s
        self.integral = np.minimum(np.maximum(self.integral + e * dt, -lim), lim)
        tau = self.kp * e - self.kd * rates + self.kp * self.gains.k_i * self.integral
        # torque along the tilt axis a_t = (cos b, 0, sin b) and the twist axis e_y, in the
        # quadcopter's frame. The tilt torque tau_a = tau_x cos b + tau_z sin b can come from
        # differential thrust (tau_x) or from the rotors' much weaker drag (tau_z): split it
        # with the least effort relative to each one's authority (the rest of (tau_x, 0, tau_z),
        # across both gimbal axes, goes into the frame through the gimbal). Near |b| = pi/2 the
        # tilt axis turns into the thrust axis and only drag is left.
        b = angles[:, 1]
        cb, sb = np.cos(b), np.sin(b)
        ax, az = self.mixer.authority
        share = tau[:, 0] / (ax * ax * cb * cb + az * az * sb * sb)
        wrench = np.empty((self.n, 4))
        wrench[:, 0] = thrust
        wrench[:, 1] = share * ax * ax * cb
        wrench[:, 2] = tau[:, 1]
        wrench[:, 3] = share * az * az * sb
        return self.mixer.mix(wrench)
