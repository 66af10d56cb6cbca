"""Time-parameterized references from a plan: each segment's waypoints become a smooth
minimum-jerk trajectory within the nominal speed and acceleration limits, at rest at both ends
(:mod:`uamkit.trajectory`), with a hold at the end of every segment for the gripper."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from uamkit.control.vehicle import FlightReference
from uamkit.spatial import rot_x, rot_y, rot_z
from uamkit.trajectory import TimedPath, time_path


def base_rotation(angles: np.ndarray) -> np.ndarray:
    """R_WB of the virtual base angles (roll, pitch, yaw): R_x R_y R_z."""
    return rot_x(angles[0]) @ rot_y(angles[1]) @ rot_z(angles[2])


def base_rates(angles: np.ndarray, rates: np.ndarray) -> np.ndarray:
    """Body angular velocity of R_x(a) R_y(b) R_z(c) for angle rates (a', b', c')."""
    _, b, c = angles
    Rz, Ry = rot_z(c), rot_y(b)
    return (
        Rz.T @ Ry.T @ np.array([rates[0], 0, 0])
        + Rz.T @ np.array([0, rates[1], 0])
        + np.array([0, 0, rates[2]])
    )


@dataclass(frozen=True, eq=False)
class SegmentReference:
    """One segment in time: spline of the robot's 10 planning joints."""

    name: str
    t0: float
    duration: float
    hold: float
    path: TimedPath
    attachment: dict[str, Any] = field(default_factory=dict)
    step: int = 0
    events: tuple[str, ...] = ()

    @property
    def t_end(self) -> float:
        """When the hold after this segment ends."""
        return self.t0 + self.duration + self.hold


class Reference:
    """The whole plan as a function of time."""

    def __init__(self, plan: dict[str, Any], hold_s: float):
        self.segments: list[SegmentReference] = []
        t = 0.0
        for k, step in enumerate(plan["steps"]):
            for seg in step["segments"]:
                X = np.asarray(seg["waypoints"])[:, :10]
                path = time_path(X, seg["joint_names"][:10])
                self.segments.append(
                    SegmentReference(
                        seg["name"],
                        t,
                        path.duration,
                        hold_s,
                        path,
                        seg.get("attachment", {}),
                        k,
                        tuple(step.get("events", ())),
                    )
                )
                t += path.duration + hold_s
        self.duration = t

    def segment_at(self, t: float) -> SegmentReference:
        """The segment active at time ``t`` (the last one after the end)."""
        for s in self.segments:
            if t < s.t_end:
                return s
        return self.segments[-1]

    def joints(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, q', q'') of the 10 planning joints at ``t``."""
        s = self.segment_at(t)
        q, qd, qdd = s.path(t - s.t0)
        return q, qd, qdd

    def flight(
        self, t: float
    ) -> tuple[FlightReference, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The body-frame reference, the arm's (q, q', q''), and all 10 planning joints at ``t``."""
        q, qd, qdd = self.joints(t)
        h = 1e-3
        w = base_rates(q[3:6], qd[3:6])
        q2, qd2, _ = self.joints(t + h)
        dw = (base_rates(q2[3:6], qd2[3:6]) - w) / h
        ref = FlightReference(q[:3], qd[:3], qdd[:3], base_rotation(q[3:6]), w, dw)
        return ref, q[6:], qd[6:], qdd[6:], q
