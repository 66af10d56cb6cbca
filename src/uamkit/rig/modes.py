"""The real-time flight's state machine: its modes, the watchdog that switches them, and the
descent it lands by.

The flight starts :attr:`Mode.IDLE`, flies the plan in :attr:`Mode.PLAN` and ends
:attr:`Mode.DONE` (the motors cut). A watchdog trip (motion capture, a radio or the servo link
lost, deadlines missed, a tracking error, the geofence, the attitude envelope, a stop asked
for) or the plan's end switches to :attr:`Mode.LAND`, a controlled descent where the pose is
still tracked, or :attr:`Mode.BLIND`, a timed descent at a share of the weight where it is
not. Before any descent the gripper lets go (a handle would hold the platform up, or be
dragged down with it) and the platform holds :data:`RELEASE_S`.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from uamkit.control.vehicle import FlightReference
from uamkit.rig.config import SafetyConfig
from uamkit.rig.links import Pose
from uamkit.rig.setpoints import roll_pitch_yaw

RELEASE_S = 0.6  # landing: the gripper opens, the platform holds this long, then descends


class Mode(enum.StrEnum):
    """The flight's modes, in the order they can follow each other."""

    IDLE = "idle"  # before the pre-flight checks passed
    PLAN = "plan"  # flying the plan
    LAND = "land"  # a controlled descent where the pose is tracked, the gripper open
    BLIND = "blind"  # a timed descent at a share of the weight, without a pose
    DONE = "done"  # the motors cut


Event = dict[str, Any]


class FlightModes:
    """The mode, when it was entered, the events that switched it (``events``: each a dict of
    ``t``, ``event``, ``detail``, ``mode``), and the descent's reference from where landing
    began. ``on_event`` hears of each event as it happens, ``let_go`` is called as a descent
    begins."""

    def __init__(
        self,
        safety: SafetyConfig,
        on_event: Callable[[Event], None],
        let_go: Callable[[], None],
    ):
        self.safety, self.on_event, self.let_go = safety, on_event, let_go
        self.mode = Mode.IDLE
        self.t_mode = 0.0
        self.events: list[Event] = []
        self.land_from: np.ndarray | None = None
        self.land_yaw = 0.0

    def start(self, now: float) -> None:
        """The pre-flight checks passed: fly the plan."""
        self.mode, self.t_mode = Mode.PLAN, now

    def trip(self, event: str, detail: str, mode: Mode, now: float) -> None:
        """Switch to a descent (``mode``: land or blind) for ``event``; a blind descent or the
        end is final, a landing is not restarted."""
        if self.mode in (Mode.BLIND, Mode.DONE) or (self.mode == Mode.LAND and mode == Mode.LAND):
            return
        self.mode, self.t_mode = mode, now
        if mode in (Mode.LAND, Mode.BLIND):
            self.let_go()
        self._event(now, event, detail, mode)

    def finish(self, now: float, why: str) -> None:
        """The motors are cut (``why``: landed, the blind descent over, a stop)."""
        if self.mode != Mode.DONE:
            self._event(now, "motors cut", why, Mode.DONE)
        self.mode = Mode.DONE

    def _event(self, now: float, event: str, detail: str, mode: Mode) -> None:
        record = {"t": now, "event": event, "detail": detail, "mode": mode.value}
        self.events.append(record)
        self.on_event(record)

    def watch(
        self,
        now: float,
        pose: Pose | None,
        faults: list[tuple[str, str]],
        planned_p: np.ndarray | None,
    ) -> None:
        """The watchdog at ``now``: the motion capture's last frame ``pose``, the links'
        ``faults`` (event, detail), and the tracking error against the plan's position
        ``planned_p`` while flying the plan; the geofence and the attitude envelope."""
        s = self.safety
        if pose is None or now - pose.t > s.mocap_timeout_s:
            age = "never" if pose is None else f"{now - pose.t:.2f} s ago"
            self.trip("motion capture lost", f"last frame {age}", Mode.BLIND, now)
            return
        for event, detail in faults:
            self.trip(event, detail, Mode.LAND, now)
        if self.mode == Mode.PLAN and planned_p is not None:
            err = float(np.linalg.norm(planned_p - pose.p))
            if err > s.max_position_error_m:
                self.trip("tracking error", f"{err:.3f} m", Mode.LAND, now)
        lo, hi = np.array(s.geofence_min_m), np.array(s.geofence_max_m)
        if np.any(pose.p < lo) or np.any(pose.p > hi):
            self.trip("geofence", f"at {np.round(pose.p, 3).tolist()}", Mode.LAND, now)
        tilt = math.acos(max(-1.0, min(1.0, float(pose.R[2, 2]))))
        if tilt > s.max_tilt_rad:
            self.trip("attitude envelope", f"tilt {math.degrees(tilt):.0f} deg", Mode.LAND, now)

    def descent(self, pose: Pose, now: float) -> FlightReference:
        """The controlled descent's reference: held level at the yaw and place where landing
        began for :data:`RELEASE_S`, then down at the landing speed to the landing height."""
        if self.land_from is None:
            self.land_from = pose.p.copy()
            self.land_yaw = roll_pitch_yaw(pose.R)[2]
        s = self.safety
        t = max(0.0, now - self.t_mode - RELEASE_S)
        z = max(s.land_height_m, self.land_from[2] - s.land_speed_m_s * t)
        vz = -s.land_speed_m_s if s.land_height_m < z < self.land_from[2] else 0.0
        c, sn = math.cos(self.land_yaw), math.sin(self.land_yaw)
        R = np.array([[c, -sn, 0.0], [sn, c, 0.0], [0.0, 0.0, 1.0]])
        p = np.array([self.land_from[0], self.land_from[1], z])
        zero = np.zeros(3)
        return FlightReference(p, np.array([0.0, 0.0, vz]), zero, R, zero, zero)

    def landed(self, now: float, pose: Pose, vz: float) -> bool:
        """Down at the landing height, or resting on something: the descent's reference has
        reached the landing height a second ago and the platform (vertical speed ``vz``) no
        longer sinks."""
        s = self.safety
        if pose.p[2] <= s.land_height_m + 0.03:
            return True
        if self.land_from is None:
            return False
        ramp_s = RELEASE_S + max(0.0, self.land_from[2] - s.land_height_m) / s.land_speed_m_s
        return now - self.t_mode > ramp_s + 1.0 and abs(vz) < 0.05

    def blind_over(self, now: float) -> bool:
        """The blind descent has lasted its time."""
        return now - self.t_mode > self.safety.blind_land_s


__all__ = ["RELEASE_S", "FlightModes", "Mode"]
