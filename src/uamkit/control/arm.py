"""Manipulator control (Sec. V-B, eqs. 15-16): computed torque on the arm's own dynamics.

    tau_M = M_M(q) qdd_d + C_M(q, qd) + G_M(q),
    qdd_d = qdd_r + K_M1 e + K_M2 de + K_M3 int e,   e = q_r - q.

Only the revolute joints are torque-driven; the gripper follows its position servo.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numba
import numpy as np
import pinocchio as pin

from uamkit.dynamics.manipulator import ManipulatorDynamics
from uamkit.models.platform import PlatformModel
from uamkit.records import bundle, pack


@dataclass(frozen=True)
class ArmGains:
    """K_M1 (1/s^2), K_M2 (1/s), K_M3 (1/s^3) of eq. (16), the same on every joint; and K_M1,
    K_M2 while the gripper holds the arm to the world (``*_closed``, see
    :meth:`ArmController.set_anchored`)."""

    k_m1: float = 400.0
    k_m2: float = 40.0
    k_m3: float = 200.0
    integral_limit: float = 0.2
    k_m1_closed: float = 3600.0
    k_m2_closed: float = 120.0


# eq. (16)'s gains as the compiled step takes them: ArmGains' fields, and whether the integral
# advances (1; 0: held, while the gripper holds the arm to the world, see ArmController)
ARM_GAINS, ARM_GAINS_T = bundle(*(f.name for f in dataclasses.fields(ArmGains)), "integrating")
F1 = numba.float64[::1]


class ArmController:
    """Eqs. (15)-(16) for the arm's revolute joints (the gripper keeps its reference)."""

    def __init__(self, platform: PlatformModel, gains: ArmGains | None = None):
        self.gains = gains or ArmGains()
        self.dynamics = ManipulatorDynamics(platform)
        self.n = self.dynamics.model.nv
        self.integral = np.zeros(self.n)
        self.effort = np.array([j.effort_max_nm for j in platform.params.arm.joints])
        k = self.gains
        # the compiled step's
        self.kernel_gains = pack(ARM_GAINS, **dataclasses.asdict(k), integrating=1.0)

    def set_anchored(self, anchored: bool) -> None:
        """The gripper holds (True) or lets go of (False) an object anchored to the world (a
        door, a drawer): the chain closes through the world. While it is closed, the integral
        of eq. (16) is held where it was: the arm's tracking error is then not the arm model's
        error, which the integral is for, but what the object and the platform's own
        controller impose on the closed chain; integrating it winds the integral up against
        the platform's (measured on a cabinet door in still air: the door 0.025 rad past its
        planned opening and the closing 0.012 rad short; 0.0048 with the integral held).

        Without the integral, what holds the arm to its reference against the chain's loads
        (the object's friction and damping, the platform leaning on it) is K_M1 and K_M2
        alone, through the arm's own inertia: on links of 40-45 g, K_M1 = 400 is a stiffness
        near 1 N m/rad, which the chain bent by 30-50 mrad and the door stopped 0.0127 rad
        short of its opening; so they are raised to ``k_m1_closed`` and ``k_m2_closed``
        (the same damping ratio, 1) while it is closed: 5-8 mrad, the door 0.0067 rad short
        (the documentation: control)."""
        k, g = self.gains, self.kernel_gains[0]
        g["integrating"] = 0.0 if anchored else 1.0
        g["k_m1"] = k.k_m1_closed if anchored else k.k_m1
        g["k_m2"] = k.k_m2_closed if anchored else k.k_m2

    def set_payload(self, inertia: pin.Inertia | None) -> None:
        """A carried object's inertia in the palm link's frame (None: nothing held): with it in
        the model, eq. (15) compensates the payload's weight and inertia."""
        self.dynamics.set_payload(inertia)

    def update(
        self,
        q_r: np.ndarray,
        qd_r: np.ndarray,
        qdd_r: np.ndarray,
        q: np.ndarray,
        qd: np.ndarray,
        R_WB: np.ndarray,
        dt: float,
    ) -> np.ndarray:
        """Torques of the revolute joints (N m), saturated at the motors' limits."""
        f = np.ascontiguousarray
        q_r, qd_r, qdd_r, q, qd = (
            f(q_r, float),
            f(qd_r, float),
            f(qdd_r, float),
            f(q, float),
            f(qd, float),
        )
        qdd = np.empty_like(q)
        desired_acceleration_into(
            q_r, qd_r, qdd_r, q, qd, self.integral, self.kernel_gains, float(dt), qdd
        )
        tau = self.dynamics.inverse_dynamics(q, qd, qdd, R_WB)  # M qdd + C + G, eq. (15)
        return np.clip(tau[: len(self.effort)], -self.effort, self.effort)


@numba.njit(numba.void(F1, F1, F1, F1, F1, F1, ARM_GAINS_T, numba.float64, F1), cache=True)
def desired_acceleration_into(
    q_r: np.ndarray,
    qd_r: np.ndarray,
    qdd_r: np.ndarray,
    q: np.ndarray,
    qd: np.ndarray,
    integral: np.ndarray,
    gains: np.ndarray,
    dt: float,
    qdd: np.ndarray,
) -> None:
    """Eq. (16) into ``qdd`` (advances the integral in place; ``gains``: an ARM_GAINS)."""
    k = gains[0]
    lim = k.integral_limit
    for i in range(q.shape[0]):
        qdd[i] = qdd_r[i]
        e = q_r[i] - q[i]
        integral[i] = min(max(integral[i] + k.integrating * e * dt, -lim), lim)
        qdd[i] += k.k_m1 * e + k.k_m2 * (qd_r[i] - qd[i]) + k.k_m3 * integral[i]
