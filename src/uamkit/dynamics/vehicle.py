"""Eq. (1): the simplified flying-vehicle dynamics with arm-dependent inertia and CoM shift.

    m  dv_W/dt     = R_WB u_f - m g z_W
    J(q_M) dw_B/dt = u_tau + tau_g(q_M, R_WB) - w_B x J(q_M) w_B

J is the inertia of the whole platform about the body-frame origin, expressed in F_B, with
the gimbals at their nominal (zero) angles; tau_g = c_B x (R_WB^T (-m g z_W)) is the gravity
torque of the CoM c_B displaced from the geometric centre by the arm. The paper writes the
gravity terms of eq. (1) in swapped rows and tau_g as a function of q_M alone; the form
above is the dimensionally consistent one (tau_g also depends on the attitude).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
import pinocchio as pin

from uamkit.dynamics.manipulator import PalmPayload
from uamkit.models.platform import PlatformModel, default_platform
from uamkit.spatial import cross3


@dataclass(frozen=True)
class MassProperties:
    """Whole-platform mass (kg), CoM in F_B (m) and inertia about the F_B origin (kg m^2)."""

    mass_kg: float
    com_B_m: np.ndarray
    inertia_B_kgm2: np.ndarray

    @property
    def inertia_com_kgm2(self) -> np.ndarray:
        """Inertia about the CoM, in F_B."""
        c = self.com_B_m
        return self.inertia_B_kgm2 - self.mass_kg * (float(c @ c) * np.eye(3) - np.outer(c, c))


@numba.njit("Tuple((f8, f8[::1], f8[:, ::1]))(f8[:, ::1])", cache=True)
def _composite(M: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Mass, CoM and inertia about the origin from the base block of CRBA's upper triangle
    (its linear-angular block is m [c]x^T)."""
    m = M[0, 0]
    com = np.array([M[1, 5], M[2, 3], M[0, 4]]) / m
    J = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            J[i, j] = M[3 + min(i, j), 3 + max(i, j)]
    return m, com, J


class VehicleDynamics:
    """m, J(q_M), tau_g(q_M, R_WB) and the eq. (1) accelerations for one platform."""

    def __init__(self, platform: PlatformModel | None = None):
        self.platform = platform or default_platform()
        # the floating-base model with the gimbals locked at zero: the base block of its
        # joint-space inertia (CRBA) is the composite spatial inertia of the whole platform in
        # F_B (the locked joints' bodies merge into their parents; fewer joints, a faster CRBA)
        full = self.platform.floating
        arm = set(self.platform.arm_joint_names)
        lock = [
            j
            for j in range(1, full.njoints)
            if full.names[j] not in arm and 0 < full.nqs[j] < 7  # not the free flyer
        ]
        self._model = pin.buildReducedModel(full, lock, pin.neutral(full)) if lock else full
        self._data = self._model.createData()
        self._q = pin.neutral(self._model)
        self._arm = self.platform.arm_q_indices(self._model)
        self.gravity_m_s2 = self.platform.params.gravity_m_s2
        self.mass_kg = self.platform.params.total_mass_kg
        self._payload = PalmPayload(self.platform, self._model)  # a carried object

    def set_payload(self, inertia: pin.Inertia | None) -> None:
        """Hold ``inertia`` (a carried object, in the palm link's frame, as the arm's model
        takes it) as part of the platform in every later m, CoM and J; None drops it."""
        self._payload.set(inertia)

    def mass_properties(self, q_M: np.ndarray) -> MassProperties:
        """Composite mass properties at arm configuration ``q_M`` (gimbals at zero)."""
        return MassProperties(*self.mass_properties_tuple(q_M))

    def mass_properties_tuple(self, q_M: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        """:meth:`mass_properties` as (mass, CoM, inertia), for the closed loop."""
        self._q[self._arm] = q_M
        M = pin.crba(self._model, self._data, self._q)  # upper triangle is what CRBA fills
        return _composite(M)

    def inertia(self, q_M: np.ndarray) -> np.ndarray:
        """J(q_M): 3x3 inertia about the body origin in F_B (kg m^2)."""
        return self.mass_properties(q_M).inertia_B_kgm2

    def gravity_torque(
        self, q_M: np.ndarray, R_WB: np.ndarray, props: MassProperties | None = None
    ) -> np.ndarray:
        """tau_g (N m, F_B): torque of gravity about the body origin."""
        p = props or self.mass_properties(q_M)
        f_B = np.asarray(R_WB).T @ np.array([0.0, 0.0, -p.mass_kg * self.gravity_m_s2])
        return cross3(p.com_B_m, f_B)

    def accelerations(
        self, q_M: np.ndarray, R_WB: np.ndarray, omega_B: np.ndarray, u: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(dv_W/dt, dw_B/dt) of eq. (1) for body wrench ``u`` = [force; torque] in F_B."""
        p = self.mass_properties(q_M)
        J = p.inertia_B_kgm2
        w = np.asarray(omega_B, dtype=float)
        a_W = (np.asarray(R_WB) @ u[:3]) / p.mass_kg - np.array([0.0, 0.0, self.gravity_m_s2])
        tau = u[3:] + self.gravity_torque(q_M, R_WB, p) - cross3(w, J @ w)
        return a_W, np.linalg.solve(J, tau)
