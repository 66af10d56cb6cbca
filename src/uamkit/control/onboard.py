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
from uamkit.records import bundle, pack

# the onboard step's constants as the compiled step takes them: the gimbal PID's gains per
# axis (tilting, twisting), its integral's gain and limit, the tilt torque's authority from
# differential thrust and from drag, and the motors' thrust range
GIMBAL_STEP, GIMBAL_STEP_T = bundle(
    "kp_tilt",
    "kp_twist",
    "kd_tilt",
    "kd_twist",
    "k_i",
    "integral_limit",
    "authority_thrust",
    "authority_drag",
    "t_min",
    "t_max",
)
F1, F2 = numba.float64[::1], numba.float64[:, ::1]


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
    numba.void(F1, F2, F2, F2, F2, GIMBAL_STEP_T, numba.float64, F2, F2, numba.boolean[:, ::1]),
    cache=True,
)
def gimbal_step(
    thrust: np.ndarray,
    cmd: np.ndarray,
    angles: np.ndarray,
    rates: np.ndarray,
    integral: np.ndarray,
    step: np.ndarray,
    dt: float,
    M_inv: np.ndarray,
    rotor: np.ndarray,
    clipped: np.ndarray,
) -> None:
    """One onboard period of every generator (see :meth:`GimbalControllers.update`); writes the
    rotor thrusts and clipped flags, and advances the integrals in place.
    ``step``: a GIMBAL_STEP."""
    c = step[0]
    ax, az = c.authority_thrust, c.authority_drag
    lim = c.integral_limit
    kp_ = (c.kp_tilt, c.kp_twist)
    kd_ = (c.kd_tilt, c.kd_twist)
    wrench = np.empty(4)
    for i in range(thrust.shape[0]):
        tau = np.empty(2)
        for j in range(2):
            e = cmd[i, j] - angles[i, j]
            if j == 0:  # the tilting angle wraps
                e = (e + math.pi) % (2.0 * math.pi) - math.pi
            integral[i, j] = min(max(integral[i, j] + e * dt, -lim), lim)
            kp = kp_[j]
            tau[j] = kp * e - kd_[j] * rates[i, j] + kp * c.k_i * integral[i, j]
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
        _mix(wrench, M_inv, c.t_min, c.t_max, rotor[i], clipped[i])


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
        g, mx = self.gains, self.mixer
        self.step = pack(  # the compiled step's constants
            GIMBAL_STEP,
            kp_tilt=self.kp[0],
            kp_twist=self.kp[1],
            kd_tilt=self.kd[0],
            kd_twist=self.kd[1],
            k_i=g.k_i,
            integral_limit=g.integral_limit_rad_s,
            authority_thrust=mx.authority[0],
            authority_drag=mx.authority[1],
            t_min=mx.t_min,
            t_max=mx.t_max,
        )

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
        f = np.ascontiguousarray
        measured = (f(thrust, float), f(cmd_angles, float), f(angles, float), f(rates, float))
        gimbal_step(
            *measured, self.integral, self.step, float(dt), self.mixer.M_inv, rotor, clipped
        )
        return rotor, clipped
