"""``uamkit fly``: the remote PC of Sec. VII in real time, on the simulator's own controller.

A loop at the rig's rate (100 Hz) on the wall clock reads the platform's pose from motion
capture (velocity and body rates by filtered differences of successive frames), runs the same
feedback linearization and allocation as the simulator (imported from ``uamkit.control``), sends
each quadcopter its attitude and thrust setpoint (``uamkit.rig.setpoints``) and the arm its
servo goals. Before arming, pre-flight checks; while flying, a watchdog, a geofence and an
attitude envelope, any of which switches to hold-and-land (a controlled descent where the pose
is still tracked, a timed descent at a share of the weight where it is not); at the end of the
plan it lands. Everything goes into ``flight.mcap``; ``summary.json`` and the plots are those of
a simulated run.
"""

from __future__ import annotations

import enum
import gc
import math
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from uamkit.control.vehicle import FlightReference
from uamkit.io import write_json_atomic
from uamkit.models.platform import TCP_FRAME, VIRTUAL_BASE_JOINTS, PlatformModel
from uamkit.models.scene import SceneSpec
from uamkit.plan import CarriedAttachment, Plan
from uamkit.rig.config import ArmingRefused, RigConfig, RigError
from uamkit.rig.links import MocapSource, Pose, Radios, Servos
from uamkit.rig.record import FlightLog
from uamkit.rig.report import flight_metrics, plot_flight
from uamkit.rig.setpoints import quad_attitude, roll_pitch_yaw, thrust_to_command
from uamkit.sim.core import ControlCore
from uamkit.sim.reference import HOLD_S, Reference
from uamkit.spatial import matrix_to_xyz_intrinsic, quat_wxyz, rotation_angle

NB = len(VIRTUAL_BASE_JOINTS)
Progress = Callable[[str], None]
RELEASE_S = 0.6  # landing: the gripper opens, the platform holds this long, then descends


class Mode(enum.StrEnum):
    """The flight's modes, in the order they can follow each other."""

    IDLE = "idle"  # before the pre-flight checks passed
    PLAN = "plan"  # flying the plan
    LAND = "land"  # a controlled descent where the pose is tracked, the gripper open
    BLIND = "blind"  # a timed descent at a share of the weight, without a pose
    DONE = "done"  # the motors cut


@dataclass
class Check:
    """One pre-flight check."""

    name: str
    passed: bool
    detail: str

    def as_dict(self) -> dict[str, Any]:
        return {"name": self.name, "passed": self.passed, "detail": self.detail}


@dataclass
class Estimator:
    """Velocity and body rates from successive motion-capture frames (first-order filter)."""

    blend: float = 0.5
    last: Pose | None = None
    v: np.ndarray = field(default_factory=lambda: np.zeros(3))
    w: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def update(self, pose: Pose) -> None:
        prev = self.last
        if prev is not None and pose.t > prev.t:
            dt = pose.t - prev.t
            v = (pose.p - prev.p) / dt
            w = pin.log3(prev.R.T @ pose.R) / dt
            self.v = self.blend * v + (1 - self.blend) * self.v
            self.w = self.blend * w + (1 - self.blend) * self.w
        self.last = pose


class RigFlight:
    """One flight of a plan on a rig: links, checks, the loop and its log."""

    def __init__(
        self,
        platform: PlatformModel,
        plan: Plan,
        rig: RigConfig,
        out: Path,
        allocator: str = "downwash",
        progress: Progress | None = None,
        world: SceneSpec | None = None,
    ):
        self.platform, self.plan, self.rig, self.out = platform, plan, rig, out
        self.progress = progress or (lambda _m: None)
        self.reference = Reference(plan, HOLD_S)
        self.dt = 1.0 / rig.rate_hz
        times = np.arange(0.0, self.reference.duration + 1e-9, self.dt)
        self.refs = self.reference.sample(times)
        # the simulator's controllers: control, allocation, grasp offset, gripper events
        self.core = ControlCore(
            platform, self.reference, self.refs, allocator, rig.grasp_compensation
        )
        # what each closing of the gripper carries, fed forward as the simulator does
        self.payloads = carried_payloads(platform, plan, world) if world is not None else []
        self.Rz = self.core.allocator.Rz
        self.weight = platform.params.total_mass_kg * platform.params.gravity_m_s2
        out.mkdir(parents=True, exist_ok=True)
        self.log = FlightLog(out / "flight.mcap")
        self.mocap = MocapSource(rig.mocap)
        self.radios = Radios(rig.radios, on_console=self._console)
        self.servos = Servos(rig.servos)
        self.estimator = Estimator()
        self.mode = Mode.IDLE
        self.events_log: list[dict[str, Any]] = []
        self.rows: dict[str, list[Any]] = {
            k: [] for k in ("t", "ref", "state", "cmd", "seg", "attitude_error")
        }
        self.timing: list[tuple[float, float]] = []  # (late, work) per tick
        self.stop_requested = False
        self.q_arm = self.refs.q[0, NB:-1].copy()
        self.land_from: np.ndarray | None = None
        self.t_mode = 0.0
        self.t0 = 0.0
        self.skipped: list[float] = []  # when ticks were skipped

    # --- links and checks --------------------------------------------------------------------
    def _console(self, i: int, text: str) -> None:
        self.log.write("/console", {"t": time.monotonic(), "quadcopter": i, "text": text})

    def preflight(self) -> list[Check]:
        """Connect everything and check it; stop at the first link that is not there."""
        checks: list[Check] = []
        for name, connect in (
            ("motion capture", self.mocap.connect),
            ("radio links", self.radios.connect),
            ("servos", self.servos.connect),
        ):
            try:
                connect()
            except RigError as exc:
                checks.append(Check(name, False, str(exc)))
                return checks
            checks.append(Check(name, True, "connected"))
        deadline = time.monotonic() + 1.5
        while time.monotonic() < deadline and (
            self.mocap.latest() is None or None in self.radios.battery_v
        ):
            time.sleep(0.05)
        pose = self.mocap.latest()
        checks.append(
            Check(
                "pose tracked",
                pose is not None and pose.valid,
                "frames arriving" if pose else "no frame",
            )
        )
        volts = self.radios.battery_v
        low = [
            f"{uri}: {v:.2f} V"
            for uri, v in zip(self.rig.radios.uris, volts, strict=True)
            if v is not None and v < self.rig.radios.min_battery_v
        ]
        checks.append(Check("batteries", not low, ", ".join(low) or "ok where reported"))
        off = self.servos.torque_on()
        checks.append(Check("servo torque on", not off, f"off: {off}" if off else "all on"))
        self.servos.start()
        if pose is not None:
            dist = float(np.linalg.norm(pose.p - self.refs.p[0]))
            near = dist <= self.rig.safety.max_start_distance_m
            checks.append(Check("near the plan's start", near, f"{dist:.3f} m from it"))
        return checks

    # --- the loop ---------------------------------------------------------------------------
    def _trip(self, event: str, detail: str, mode: Mode, now: float) -> None:
        if self.mode in (Mode.BLIND, Mode.DONE) or (self.mode == Mode.LAND and mode == Mode.LAND):
            return
        self.mode, self.t_mode = mode, now
        if mode in (Mode.LAND, Mode.BLIND):
            # let go of whatever is held first (a handle would hold the platform up, or be
            # dragged down with it): the gripper opens, the descent starts RELEASE_S later
            self.core.gripper.abandon()
            self.servos.write(self.q_arm, self.core.gripper.target)
        self.events_log.append({"t": now, "event": event, "detail": detail, "mode": mode})
        self.log.write("/watchdog", {"t": now, "event": event, "detail": detail, "mode": mode})
        t = now - self.t0 if self.t0 else 0.0
        self.progress(f"watchdog at {t:.1f} s: {event} ({detail}): {mode}")

    def _watch(self, now: float, pose: Pose | None, k: int) -> None:
        s = self.rig.safety
        if pose is None or now - pose.t > s.mocap_timeout_s:
            age = "never" if pose is None else f"{now - pose.t:.2f} s ago"
            self._trip("motion capture lost", f"last frame {age}", Mode.BLIND, now)
            return
        if self.radios.lost:
            uri, msg = next(iter(self.radios.lost.items()))
            self._trip("radio link down", f"{uri}: {msg}", Mode.LAND, now)
        if self.servos.error:
            self._trip("servo link lost", self.servos.error, Mode.LAND, now)
        recent = self.timing[-self.rig.rate_hz :]
        if len(recent) >= self.rig.rate_hz // 2:
            missed = sum(late > self.dt for late, _ in recent) / len(recent)
            missed += self.skipped_recent(now) / self.rig.rate_hz
            if missed > s.max_missed_deadlines:
                self._trip(
                    "deadlines missed", f"{100 * missed:.0f} % of the last ticks", Mode.LAND, now
                )
        if self.mode == Mode.PLAN:
            err = float(np.linalg.norm(self.refs.p[min(k, len(self.refs.p) - 1)] - pose.p))
            if err > s.max_position_error_m:
                self._trip("tracking error", f"{err:.3f} m", Mode.LAND, now)
        lo, hi = np.array(s.geofence_min_m), np.array(s.geofence_max_m)
        if np.any(pose.p < lo) or np.any(pose.p > hi):
            self._trip("geofence", f"at {np.round(pose.p, 3).tolist()}", Mode.LAND, now)
        tilt = math.acos(max(-1.0, min(1.0, float(pose.R[2, 2]))))
        if tilt > s.max_tilt_rad:
            self._trip("attitude envelope", f"tilt {math.degrees(tilt):.0f} deg", Mode.LAND, now)

    def skipped_recent(self, now: float) -> int:
        """Ticks skipped in the last second."""
        return sum(1 for t in self.skipped if now - t < 1.0)

    def _reference(self, k: int, pose: Pose, now: float) -> tuple[FlightReference, np.ndarray]:
        """The plan's reference at tick k, or the descent's from where landing began."""
        if self.mode == Mode.PLAN:
            return self.refs.flight(k), self.refs.q[k, NB:-1]
        if self.land_from is None:
            self.land_from = pose.p.copy()
            self.land_yaw = roll_pitch_yaw(pose.R)[2]
        s = self.rig.safety
        t = max(0.0, now - self.t_mode - RELEASE_S)
        z = max(s.land_height_m, self.land_from[2] - s.land_speed_m_s * t)
        vz = -s.land_speed_m_s if s.land_height_m < z < self.land_from[2] else 0.0
        c, sn = math.cos(self.land_yaw), math.sin(self.land_yaw)
        R = np.array([[c, -sn, 0.0], [sn, c, 0.0], [0.0, 0.0, 1.0]])
        p = np.array([self.land_from[0], self.land_from[1], z])
        zero = np.zeros(3)
        return FlightReference(p, np.array([0.0, 0.0, vz]), zero, R, zero, zero), self.q_arm

    def _command(self, k: int, now: float, pose: Pose) -> None:
        """Control and allocation on the pose; the setpoints sent."""
        ref, q_arm = self._reference(k, pose, now)
        self.q_arm = np.array(q_arm, dtype=float)
        present = self.servos.read()
        q_present = present[0] if present else self.q_arm
        q_M = np.r_[q_present, self.core.gripper.target]
        self.estimator.update(pose)
        e = self.estimator
        u, alloc = self.core.command(ref, pose.p, e.v, pose.R, e.w, q_present, self.dt)
        cmd = alloc.command
        rolls, pitches, thrusts = [], [], []
        for i in range(len(self.Rz)):
            roll, pitch, _ = roll_pitch_yaw(
                quad_attitude(pose.R, self.Rz[i], cmd.alpha[i], cmd.beta[i])
            )
            thrust = thrust_to_command(self.rig.radios, float(cmd.thrust[i]))
            self.radios.send(i, math.degrees(roll), math.degrees(pitch), thrust)
            rolls.append(math.degrees(roll))
            pitches.append(math.degrees(pitch))
            thrusts.append(thrust)
        self.servos.write(self.q_arm, self.core.gripper.target)
        t = now
        self.log.write(
            "/allocation",
            {"t": t, "wrench": u, "thrust_n": cmd.thrust, "alpha": cmd.alpha, "beta": cmd.beta},
        )
        self.log.write(
            "/setpoints", {"t": t, "roll_deg": rolls, "pitch_deg": pitches, "thrust": thrusts}
        )
        self.log.write(
            "/reference",
            {"t": t, "position": ref.p, "rpy": matrix_to_xyz_intrinsic(ref.R), "arm": self.q_arm},
        )
        self.log.write(
            "/servos",
            {"t": t, "goal": self.q_arm, "present": q_M[:-1], "gripper_goal_m": q_M[-1]},
        )
        if self.mode == Mode.PLAN:
            state = np.r_[pose.p, matrix_to_xyz_intrinsic(pose.R), q_M]
            self.rows["t"].append(k * self.dt)
            self.rows["ref"].append(self.refs.q[k])
            self.rows["state"].append(state)
            self.rows["cmd"].append(np.r_[cmd.thrust, cmd.alpha, cmd.beta])
            self.rows["seg"].append(int(self.refs.segment[k]))
            self.rows["attitude_error"].append(float(rotation_angle(ref.R, pose.R)))

    def _landed(self, now: float, pose: Pose) -> bool:
        """Down at the landing height, or resting on something: the descent's reference has
        reached the landing height a second ago and the platform no longer sinks."""
        s = self.rig.safety
        if pose.p[2] <= s.land_height_m + 0.03:
            return True
        if self.land_from is None:
            return False
        ramp_s = RELEASE_S + max(0.0, self.land_from[2] - s.land_height_m) / s.land_speed_m_s
        return now - self.t_mode > ramp_s + 1.0 and abs(self.estimator.v[2]) < 0.05

    def _blind(self, now: float) -> None:
        """Level setpoints at a share of the weight, then nothing: landing without a pose."""
        s = self.rig.safety
        if now - self.t_mode > s.blind_land_s:
            self._finish(now, "blind descent over")
            return
        thrust = thrust_to_command(
            self.rig.radios, s.blind_land_thrust * self.weight / len(self.Rz)
        )
        for i in range(len(self.Rz)):
            self.radios.send(i, 0.0, 0.0, thrust)

    def _finish(self, now: float, why: str) -> None:
        self.radios.cut()
        if self.mode != Mode.DONE:
            cut = {"t": now, "event": "motors cut", "detail": why, "mode": Mode.DONE.value}
            self.events_log.append(cut)
            self.log.write("/watchdog", cut)
        self.mode = Mode.DONE

    def _gripper_events(self, t_plan: float, now: float, pose: Pose | None) -> None:
        """The plan's gripper events due by ``t_plan``: the payload each closing carries (from
        the object's model) fed forward, the grasp offset measured where the pose is known."""
        for ev in self.core.gripper.due(t_plan):
            closing = ev.action == "close"
            payload = self.payloads.pop(0) if closing and self.payloads else None
            measured = None
            if closing and pose is not None:
                present = self.servos.read()
                q_arm = present[0] if present else self.q_arm
                measured = (pose.p, pose.R, np.r_[q_arm, self.core.gripper.target])
            delta = self.core.on_gripper(ev, t_plan, payload, measured)
            if delta is not None:
                self.log.write("/grasp", {"t": now, "object": ev.object, "offset_tcp_m": delta})

    def _tick(self, k: int, now: float) -> None:
        pose = self.mocap.latest()
        if pose is not None and self.mode != Mode.BLIND:
            w, x, y, z = quat_wxyz(pose.R)
            self.log.write(
                "/mocap/pose",
                {
                    "t": now,
                    "position": pose.p,
                    "quaternion_wxyz": [w, x, y, z],
                    "age_s": now - pose.t,
                },
            )
        if self.stop_requested:
            self.stop_requested = False
            if self.rig.safety.on_stop == "cut":
                self._finish(now, "stop requested")
                return
            self._trip("stop requested", "Ctrl-C or SIGTERM", Mode.LAND, now)
        self._watch(now, pose, k)
        t_plan = k * self.dt
        if self.mode == Mode.PLAN:
            self._gripper_events(t_plan, now, pose)
        if self.mode == Mode.PLAN and k >= len(self.refs.p) - 1:
            self._trip("plan done", f"{t_plan:.1f} s", Mode.LAND, now)
        if self.mode == Mode.BLIND:
            self._blind(now)
        elif self.mode in (Mode.PLAN, Mode.LAND) and pose is not None:
            self._command(min(k, len(self.refs.p) - 1), now, pose)
            if self.mode == Mode.LAND and self._landed(now, pose):
                self._finish(now, "landed")

    def fly(self) -> dict[str, Any]:
        """Pre-flight, then fly until landed or cut; the summary."""
        checks = self.preflight()
        summary: dict[str, Any] = {
            "rig": self.rig.name,
            "grasp_compensation": self.rig.grasp_compensation,
            "preflight": [c.as_dict() for c in checks],
        }
        failed = [c for c in checks if not c.passed]
        if failed:
            summary |= {"armed": False, "success": False}
            self._close(summary)
            c = failed[0]
            why = (
                c.detail
                if not c.passed and c.name in ("motion capture", "radio links", "servos")
                else f"{c.name}: {c.detail}"
            )
            raise ArmingRefused(f"refused to arm: {why}")
        self.progress("pre-flight passed; flying")
        # no full garbage collection mid-flight (one stalled the loop by 90 ms): what exists is
        # frozen, the young generation is collected in the ticks' spare time
        gc.collect()
        gc.freeze()
        gc.disable()
        # the link threads (the servo SDK polls its port) hand the interpreter back often
        switch = sys.getswitchinterval()
        sys.setswitchinterval(0.0005)
        old = {s: signal.signal(s, self._on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        self.mode = Mode.PLAN
        t0 = self.t0 = time.monotonic()
        k = 0
        try:
            while self.mode != Mode.DONE:
                deadline = t0 + k * self.dt
                start = time.monotonic()
                self._tick(k, start)
                work = time.monotonic() - start
                self.timing.append((start - deadline, work))
                self.log.write(
                    "/timing",
                    {
                        "t": start,
                        "tick": k,
                        "late_s": start - deadline,
                        "period_s": self.dt,
                        "work_s": work,
                    },
                )
                if k % self.rig.rate_hz == 0 and None not in self.radios.battery_v:
                    self.log.write("/battery", {"t": start, "volts": self.radios.battery_v})
                # real time: a tick that cannot start by its deadline is skipped (counted)
                k_next = max(k + 1, int((time.monotonic() - t0) / self.dt))
                self.skipped += [time.monotonic()] * (k_next - k - 1)
                k = k_next
                pause = t0 + k * self.dt - time.monotonic()
                if pause > 0.004:
                    gc.collect(0)
                pause = t0 + k * self.dt - time.monotonic()
                if pause > 0:
                    time.sleep(pause)
        finally:
            gc.enable()
            gc.unfreeze()
            sys.setswitchinterval(switch)
            for s, h in old.items():
                signal.signal(s, h)
            self.radios.cut()
            self.servos.stop()
        summary |= {"armed": True, **self._metrics()}
        self._close(summary)
        return summary

    def _on_signal(self, _sig: int, _frame: Any) -> None:
        self.stop_requested = True

    def _metrics(self) -> dict[str, Any]:
        rows = {k: np.array(v) for k, v in self.rows.items()}
        report = flight_metrics(rows, self.timing, len(self.skipped), self.events_log, self.dt)
        if len(rows["t"]):
            plot_flight(rows, self.out, f"{self.plan.scenario} on {self.rig.name}")
        return report

    def _close(self, summary: dict[str, Any]) -> None:
        for link in (self.radios, self.servos, self.mocap):
            link.close()
        summary["log"] = str(self.log.close())
        summary["log_messages"] = dict(self.log.counts)
        write_json_atomic(self.out / "summary.json", summary)


def carried_payloads(
    platform: PlatformModel, plan: Plan, world: SceneSpec
) -> list[pin.Inertia | None]:
    """For each closing of the gripper in ``plan``, in order: the inertia of what it then
    carries, in the palm link's frame (the child of the last revolute arm joint), as the
    flight controller takes it (:meth:`~uamkit.control.vehicle.FlightController.set_payload`),
    from the object's model and the plan's attachment (``X_tcp_root``) of the first carry of
    that object after the closing; None where it closes on what stays (a handle). The real
    rig's counterpart of what the simulator measures at the weld."""
    poses = platform.tree.link_poses()
    X_palm_tcp = poses[platform.tree.joint(platform.palm_joint).child].actInv(poses[TCP_FRAME])
    segments = list(plan.segments())
    out: list[pin.Inertia | None] = []
    for i, seg in enumerate(segments):
        for event in seg.events:
            if event.action != "close":
                continue
            carry = next(
                (
                    s.attachment
                    for s in segments[i:]
                    if isinstance(s.attachment, CarriedAttachment)
                    and s.attachment.object == event.object
                ),
                None,
            )
            obj = world.object(event.object)
            if carry is None or not obj.movable:
                out.append(None)
                continue
            links = obj.tree.link_poses(obj.q)
            I_root = pin.Inertia.Zero()
            for link in obj.tree.links:
                if link.inertial is not None:
                    I_root += links[link.name].act(link.inertial.as_pinocchio())
            out.append((X_palm_tcp * carry.X_tcp_root).act(I_root))
    return out


def fly_plan(
    platform: PlatformModel,
    plan: Plan,
    rig: RigConfig,
    out: Path,
    allocator: str = "downwash",
    progress: Progress | None = None,
    world: SceneSpec | None = None,
) -> dict[str, Any]:
    """Fly ``plan`` on ``rig``; ``out`` gets ``flight.mcap``, ``summary.json`` and the plots.
    With the scenario's ``world``, what the gripper carries is fed forward to the flight
    controller (:func:`carried_payloads`)."""
    return RigFlight(platform, plan, rig, out, allocator, progress, world).fly()
