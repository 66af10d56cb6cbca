"""Eq. (3): manipulator dynamics M_M(q) q'' + C_M(q, q') + G_M(q) = tau_M + J_ext F_ext.

Computed by Pinocchio on the arm with the body frame as its fixed base (gimbals locked at
zero): q_M are the arm joints and the gripper. Gravity is expressed in F_B, so G_M depends on
the attitude R_WB of the flying vehicle (identity: level flight).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from uamkit.errors import ModelError
from uamkit.models.platform import TCP_FRAME, PlatformModel, default_platform


class PalmPayload:
    """A carried object on the palm link (the child of the last revolute arm joint) of a
    Pinocchio model of the platform: added to, or dropped from, that link's inertia."""

    def __init__(self, platform: PlatformModel, model: pin.Model):
        self.model = model
        self.joint = model.getJointId(platform.palm_joint)
        self._bare = pin.Inertia(model.inertias[self.joint])

    def set(self, inertia: pin.Inertia | None) -> None:
        """The link's own inertia plus ``inertia`` (in the link's frame; None: its own)."""
        total = pin.Inertia(self._bare)
        if inertia is not None:
            total += inertia
        self.model.inertias[self.joint] = total


class ManipulatorDynamics:
    """M_M, C_M, G_M and J_ext of the arm, through Pinocchio."""

    def __init__(self, platform: PlatformModel | None = None):
        self.platform = platform or default_platform()
        full = self.platform.model
        arm = set(self.platform.arm_joint_names)
        lock = [
            jid
            for jid in range(1, full.njoints)
            if full.names[jid] not in arm and full.nqs[jid] > 0
        ]
        self.model = pin.buildReducedModel(full, lock, pin.neutral(full))
        self.data = self.model.createData()
        self.tcp_frame_id = self.model.getFrameId(TCP_FRAME)
        self.gravity_m_s2 = self.platform.params.gravity_m_s2
        self._gravity = self.model.gravity.linear  # a view into the model's gravity
        self._g_level = np.array([0.0, 0.0, -self.gravity_m_s2])
        self._lower = np.tril_indices(self.model.nv, -1)
        names = [self.model.names[self.model.joints[i].id] for i in range(1, self.model.njoints)]
        if tuple(n for n in names if n in arm) != self.platform.arm_joint_names:
            raise ModelError(
                f"the arm joints must come in the order {list(self.platform.arm_joint_names)}; "
                f"the model has {names}"
            )
        # a held payload rides on the last revolute joint's link (the gripper's palm)
        self._payload = PalmPayload(self.platform, self.model)
        self.payload_joint = self._payload.joint

    def _set_gravity(self, R_WB: np.ndarray | None) -> None:
        # gravity in F_B: -g times the world z axis seen from the body (R_WB's last row)
        if R_WB is None:
            self._gravity[:] = self._g_level
        else:
            np.multiply(np.asarray(R_WB)[2], -self.gravity_m_s2, out=self._gravity)

    def set_payload(self, inertia: pin.Inertia | None) -> None:
        """Hold ``inertia`` (a carried object, in the frame of the palm link: the child of the
        last revolute joint) as part of that link in every later M_M, C_M, G_M; None drops it."""
        self._payload.set(inertia)

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """M_M(q), symmetric positive definite (n x n)."""
        M = np.array(pin.crba(self.model, self.data, np.asarray(q, dtype=float)))
        M[self._lower] = M.T[self._lower]  # CRBA fills the upper triangle
        return M

    def gravity(self, q: np.ndarray, R_WB: np.ndarray | None = None) -> np.ndarray:
        """G_M(q): joint torques (N m / N) that hold the arm against gravity."""
        self._set_gravity(R_WB)
        return np.array(
            pin.computeGeneralizedGravity(self.model, self.data, np.asarray(q, dtype=float))
        )

    def coriolis(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """C_M(q, v): Coriolis and centrifugal torques."""
        self._gravity[:] = 0.0
        return np.array(
            pin.nonLinearEffects(self.model, self.data, np.asarray(q, float), np.asarray(v, float))
        )

    def inverse_dynamics(
        self, q: np.ndarray, v: np.ndarray, a: np.ndarray, R_WB: np.ndarray | None = None
    ) -> np.ndarray:
        """M_M(q) a + C_M(q, v) + G_M(q): eq. (3) solved for the torques, in one RNEA pass."""
        self._set_gravity(R_WB)
        f = np.ascontiguousarray
        return np.array(pin.rnea(self.model, self.data, f(q, float), f(v, float), f(a, float)))

    def inverse_dynamics_into(
        self, q: np.ndarray, v: np.ndarray, a: np.ndarray, gravity_B: np.ndarray
    ) -> np.ndarray:
        """:meth:`inverse_dynamics` for gravity ``gravity_B`` (m/s^2, in F_B), every array
        C-contiguous float64 already (the closed loop's form). Returns Pinocchio's own torque
        buffer: read it before the next call."""
        self._gravity[:] = gravity_B
        return pin.rnea(self.model, self.data, q, v, a)

    def external_jacobian(self, q: np.ndarray) -> np.ndarray:
        """J_ext (n x 6): joint torques from a wrench [force; torque] at the TCP, in F_B axes."""
        J = pin.computeFrameJacobian(
            self.model, self.data, np.asarray(q, float), self.tcp_frame_id, pin.LOCAL_WORLD_ALIGNED
        )
        return np.array(J).T

    def forward(
        self,
        q: np.ndarray,
        v: np.ndarray,
        tau: np.ndarray,
        R_WB: np.ndarray | None = None,
        f_ext: np.ndarray | None = None,
    ) -> np.ndarray:
        """q'' from eq. (3) for torques ``tau`` and an optional TCP wrench ``f_ext``."""
        rhs = np.asarray(tau, float) - self.coriolis(q, v) - self.gravity(q, R_WB)
        if f_ext is not None:
            rhs = rhs + self.external_jacobian(q) @ f_ext
        return np.linalg.solve(self.mass_matrix(q), rhs)
