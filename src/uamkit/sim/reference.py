"""Time-parameterized references from a plan: each segment's waypoints become a smooth
minimum-jerk trajectory within the nominal speed and acceleration limits, at rest at both ends
(:mod:`uamkit.trajectory`), with a hold at the end of every segment for the gripper."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from uamkit.control.vehicle import FlightReference
from uamkit.plan import Attachment, GripperEvent, Plan
from uamkit.trajectory import TimedPath, time_path

# the pause at the end of each segment, for the gripper to close or open: the simulator's default
# (``SimConfig.hold_s``) and the real-time remote PC's
HOLD_S = 0.6


def base_rotation(angles: np.ndarray) -> np.ndarray:
    """R_WB = R_x(a) R_y(b) R_z(c) of the virtual base angles (roll a, pitch b, yaw c);
    ``angles`` (..., 3) gives rotations (..., 3, 3)."""
    a = np.asarray(angles, dtype=float)
    sa, sb, sc = np.sin(a[..., 0]), np.sin(a[..., 1]), np.sin(a[..., 2])
    ca, cb, cc = np.cos(a[..., 0]), np.cos(a[..., 1]), np.cos(a[..., 2])
    R = np.empty((*a.shape[:-1], 3, 3))
    R[..., 0, 0], R[..., 0, 1], R[..., 0, 2] = cb * cc, -cb * sc, sb
    R[..., 1, 0] = ca * sc + sa * sb * cc
    R[..., 1, 1] = ca * cc - sa * sb * sc
    R[..., 1, 2] = -sa * cb
    R[..., 2, 0] = sa * sc - ca * sb * cc
    R[..., 2, 1] = sa * cc + ca * sb * sc
    R[..., 2, 2] = ca * cb
    return R


def base_rates(angles: np.ndarray, rates: np.ndarray) -> np.ndarray:
    """Body angular velocity of R_x(a) R_y(b) R_z(c) for angle rates (a', b', c'):
    R_z^T R_y^T a' e_x + R_z^T b' e_y + c' e_z; (..., 3) in, (..., 3) out."""
    a, r = np.asarray(angles, dtype=float), np.asarray(rates, dtype=float)
    sb, cb = np.sin(a[..., 1]), np.cos(a[..., 1])
    sc, cc = np.sin(a[..., 2]), np.cos(a[..., 2])
    w = np.empty(np.broadcast_shapes(a.shape, r.shape))
    w[..., 0] = cc * cb * r[..., 0] + sc * r[..., 1]
    w[..., 1] = -sc * cb * r[..., 0] + cc * r[..., 1]
    w[..., 2] = sb * r[..., 0] + r[..., 2]
    return w


@dataclass(frozen=True, eq=False)
class FlightSamples:
    """The reference sampled at times ``t`` (K,): the body frame's (position, velocity,
    acceleration, rotation, body rates and their derivative) and the robot's planning joints."""

    t: np.ndarray
    p: np.ndarray  # (K, 3)
    v: np.ndarray
    a: np.ndarray
    R: np.ndarray  # (K, 3, 3)
    w: np.ndarray  # (K, 3) body frame
    dw: np.ndarray
    q: np.ndarray  # (K, n): the robot's planning joints
    qd: np.ndarray
    qdd: np.ndarray
    segment: np.ndarray  # (K,) index of the active segment

    def __len__(self) -> int:
        return len(self.t)

    def flight(self, k: int) -> FlightReference:
        """The body-frame reference of sample ``k``."""
        return FlightReference(self.p[k], self.v[k], self.a[k], self.R[k], self.w[k], self.dw[k])


@dataclass(frozen=True, eq=False)
class SegmentReference:
    """One segment in time: spline of the robot's planning joints."""

    name: str
    t0: float
    duration: float
    hold: float
    path: TimedPath
    attachment: Attachment | None = None
    step: int = 0
    events: tuple[GripperEvent, ...] = ()
    # the plan's waypoints, every joint of the segment's chain (the robot's first, then an
    # articulated object's): what replanning an articulation starts from
    waypoints: np.ndarray | None = None

    @property
    def t_end(self) -> float:
        """When the hold after this segment ends."""
        return self.t0 + self.duration + self.hold


class Reference:
    """The whole plan as a function of time."""

    def __init__(self, plan: Plan, hold_s: float):
        self.segments: list[SegmentReference] = []
        self.n_joints = n = len(plan.robot_joints)
        t = 0.0
        for k, step in enumerate(plan.steps):
            for seg in step.segments:
                W = np.asarray(seg.waypoints, dtype=float)
                path = time_path(W[:, :n], seg.joint_names[:n])
                self.segments.append(
                    SegmentReference(
                        seg.name, t, path.duration, hold_s, path, seg.attachment, k, seg.events, W
                    )
                )
                t += path.duration + hold_s
        self.duration = t

    def segment_index(self, t: float | np.ndarray) -> np.ndarray:
        """Index of the segment active at each time (the last one after the end)."""
        ends = np.array([s.t_end for s in self.segments])
        return np.minimum(np.searchsorted(ends, t, side="right"), len(self.segments) - 1)

    def joints_at(self, ts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, q', q'') of the planning joints at each of the times ``ts`` (K,)."""
        ts = np.atleast_1d(np.asarray(ts, dtype=float))
        idx = self.segment_index(ts)
        out = [np.empty((len(ts), self.n_joints)) for _ in range(3)]
        for k in np.unique(idx):
            sel = idx == k
            s = self.segments[k]
            for o, v in zip(out, s.path(ts[sel] - s.t0), strict=True):
                o[sel] = v
        return out[0], out[1], out[2]

    def joints(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, q', q'') of the planning joints at ``t``."""
        q, qd, qdd = self.joints_at(np.array([t]))
        return q[0], qd[0], qdd[0]

    def sample(self, ts: np.ndarray) -> FlightSamples:
        """The reference at each of the times ``ts``, all at once."""
        ts = np.atleast_1d(np.asarray(ts, dtype=float))
        return flight_samples(ts, self.joints_at, self.segment_index(ts))


DW_STEP_S = 1e-3  # the body rates' derivative by a forward difference over this


def flight_samples(
    ts: np.ndarray,
    joints: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]],
    segment: np.ndarray,
) -> FlightSamples:
    """The flight reference at the times ``ts`` of the planning joints' ``joints(ts)`` ->
    (q, q', q''), in segments ``segment``: the body's position, velocity and acceleration,
    rotation, body rates, and their derivative by a forward difference over
    :data:`DW_STEP_S`."""
    q, qd, qdd = joints(ts)
    w = base_rates(q[:, 3:6], qd[:, 3:6])
    q2, qd2, _ = joints(ts + DW_STEP_S)
    dw = (base_rates(q2[:, 3:6], qd2[:, 3:6]) - w) / DW_STEP_S
    R = base_rotation(q[:, 3:6])
    return FlightSamples(ts, q[:, :3], qd[:, :3], qdd[:, :3], R, w, dw, q, qd, qdd, segment)
