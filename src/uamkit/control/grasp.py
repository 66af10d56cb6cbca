"""Grasp-offset compensation: the object held where the plan holds it, whatever the tracking
error was when the gripper closed.

A gripper that closes while the platform is off its reference by ``e`` (wind, the controller's
lag) holds the handle or the object ``e`` away from where the plan holds it; from then on a
perfectly tracked plan moves the object along a path shifted by ``e``, and a door closed that
way stays open by ``e`` over its radius (8 mm at 0.44 m: 18 mrad). What a manipulator does about
it (and what the platform can measure at the instant it closes: its motion-capture pose and its
arm's encoders) is to take the offset between the measured and the planned tool centre point,
expressed in the planned TCP frame, and carry it with the TCP for as long as the grasp holds:
the flight reference's position becomes ``p_plan(t) + R_tcp_plan(t) delta``, which is where the
body must be for the held thing to follow its planned path. At the release, the offset fades to
zero over :data:`FADE_S`; it comes in over :data:`RAMP_S` after the closing (the hold before the
next motion), both as smoothsteps, so that the reference stays smooth in velocity.

The reference is shifted in place (:class:`~uamkit.sim.reference.FlightSamples` arrays), so the
simulator's and the rig's loops fly it, and log it, unchanged.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from uamkit.control.vehicle import SampledFlightReference as SampledReference
from uamkit.dynamics.manipulator import ManipulatorDynamics
from uamkit.models.platform import VIRTUAL_BASE_JOINTS, PlatformModel

FADE_S = 1.0  # after the release, the offset goes to zero over this long
RAMP_S = 0.5  # after the closing, the offset comes in over this long
MAX_OFFSET_M = 0.05  # an offset larger than this is not a grasp error; it is left alone
NB = len(VIRTUAL_BASE_JOINTS)


def _smoothstep(s: np.ndarray) -> np.ndarray:
    s = np.clip(s, 0.0, 1.0)
    return s * s * (3.0 - 2.0 * s)


class GraspCompensation:
    """Shifts a sampled flight reference ``refs`` by the grasp offset measured at each closing
    (:meth:`closed`); ``open_times`` are when the gripper opens (each grasp's offset fades out
    after the first of them that follows it)."""

    def __init__(
        self, platform: PlatformModel, refs: SampledReference, open_times: Sequence[float]
    ):
        arm = ManipulatorDynamics(platform)  # the arm on the body frame, as the controller has it
        self.model, self.tcp = arm.model, arm.tcp_frame_id
        self.data = self.model.createData()  # its own: the controller's stays untouched
        self.refs = refs
        self.p_plan = np.array(refs.p)
        self.t = np.asarray(refs.t)
        self.dt = float(self.t[1] - self.t[0]) if len(self.t) > 1 else 1.0
        self.opens = sorted(float(t) for t in open_times)
        self.offsets: list[tuple[float, np.ndarray]] = []  # (time, delta in the TCP frame)

    def tcp_in_body(self, q_M: np.ndarray) -> pin.SE3:
        """The TCP in the body frame for arm joints (and gripper) ``q_M``."""
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q_M, dtype=float))
        return pin.SE3(self.data.oMf[self.tcp])

    def _planned_tcp(self, k: int) -> pin.SE3:
        r = self.refs
        X_B = self.tcp_in_body(r.q[k, NB:])
        return pin.SE3(r.R[k], self.p_plan[k]) * X_B

    def closed(self, t: float, p: np.ndarray, R: np.ndarray, q_M: np.ndarray) -> np.ndarray:
        """The gripper closed at ``t`` with the body measured at (``p``, ``R``) and the arm at
        ``q_M``: shift the reference from then to the next release (and its fade) by the
        offset. Returns the offset (m, in the planned TCP frame; zeros if it was too large to
        be a grasp error)."""
        r = self.refs
        n = len(self.t)
        k0 = min(int(np.searchsorted(self.t, t - 1e-9)), n - 1)
        X_plan = self._planned_tcp(k0)
        p_meas = np.asarray(p) + np.asarray(R) @ self.tcp_in_body(q_M).translation
        e_W = p_meas - X_plan.translation
        if not np.all(np.isfinite(e_W)) or np.linalg.norm(e_W) > MAX_OFFSET_M:
            return np.zeros(3)
        delta = X_plan.rotation.T @ e_W
        t_open = next((to for to in self.opens if to > t), None)
        k1 = n if t_open is None else min(int(np.searchsorted(self.t, t_open - 1e-9)), n)
        k1 = max(k1, k0 + 1)
        shift = np.empty((n - k0, 3))
        for k in range(k0, k1):
            shift[k - k0] = self._planned_tcp(k).rotation @ delta
        shift[k1 - k0 :] = shift[k1 - k0 - 1]
        ts = self.t[k0:]
        weight = _smoothstep((ts - ts[0]) / RAMP_S)
        if k1 < n:
            weight *= 1.0 - _smoothstep((ts - self.t[k1]) / FADE_S)
        shift *= weight[:, None]
        if len(ts) > 1:
            v = np.gradient(shift, self.dt, axis=0)
            r.v[k0:] += v
            r.a[k0:] += np.gradient(v, self.dt, axis=0)
        r.p[k0:] += shift
        self.offsets.append((t, delta))
        return delta
