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

import math
import signal
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

import numpy as np
import pinocchio as pin

from uamkit.io import write_json_atomic
from uamkit.models.platform import TCP_FRAME, VIRTUAL_BASE_JOINTS, PlatformModel
from uamkit.models.scene import SceneSpec
from uamkit.plan import CarriedAttachment, GripperEvent, Plan
from uamkit.rig import timebase
from uamkit.rig.clock import FlightClock, realtime
from uamkit.rig.config import ArmingRefused, RigConfig, RigError
from uamkit.rig.links import MocapSource, Pose, Radios, Servos
from uamkit.rig.modes import FlightModes, Mode
from uamkit.rig.record import FlightLog, write_pose, write_tick
from uamkit.rig.replan import RemoteSolver
from uamkit.rig.report import FlightRows, flight_metrics, plot_flight
from uamkit.rig.setpoints import quad_attitude, roll_pitch_yaw, thrust_to_command
from uamkit.sim.core import ControlCore, Measurement
from uamkit.sim.reference import HOLD_S, FlightSamples, Reference
from uamkit.sim.replanning import Replanner
from uamkit.spatial import matrix_to_xyz_intrinsic, rotation_angle

NB = len(VIRTUAL_BASE_JOINTS)
Progress = Callable[[str], None]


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
    """Velocity and body rates from successive motion-capture frames (first-order filter);
    ``fresh``: whether the last update had a frame the one before did not (False: the same
    frame again, none new since the last tick)."""

    blend: float = 0.5
    last: Pose | None = None
    v: np.ndarray = field(default_factory=lambda: np.zeros(3))
    w: np.ndarray = field(default_factory=lambda: np.zeros(3))
    fresh: bool = True

    def update(self, pose: Pose) -> None:
        prev = self.last
        self.fresh = prev is None or pose.t > prev.t
        if prev is not None and self.fresh:
            dt = pose.t - prev.t
            v = (pose.p - prev.p) / dt
            w = pin.log3(prev.R.T @ pose.R) / dt
            self.v = self.blend * v + (1 - self.blend) * self.v
            self.w = self.blend * w + (1 - self.blend) * self.w
        self.last = pose


class RigFlight:
    """One flight of a plan on a rig: the links (:mod:`uamkit.rig.links`), the pre-flight
    checks, the controllers (:class:`~uamkit.sim.core.ControlCore`, as the simulator has
    them), the modes and watchdog (:mod:`uamkit.rig.modes`), the loop on the wall clock, the
    log (:mod:`uamkit.rig.record`) and the report (:mod:`uamkit.rig.report`)."""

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
        reference = Reference(plan, HOLD_S)
        self.dt = 1.0 / rig.rate_hz
        refs = reference.sample(np.arange(0.0, reference.duration + 1e-9, self.dt))
        # the simulator's controllers: control, allocation, grasp offset, gripper events
        self.core = ControlCore(
            platform, reference, refs, self.dt, allocator, rig.grasp_compensation
        )
        # what each closing of the gripper carries, fed forward as the simulator does
        self.payloads = carried_payloads(platform, plan, world) if world is not None else []
        out.mkdir(parents=True, exist_ok=True)
        self.log = FlightLog(out / "flight.mcap")
        self.mocap = MocapSource(rig.mocap)
        self.radios = Radios(rig.radios, on_console=self._console)
        self.servos = Servos(rig.servos)
        self.estimator = Estimator()
        self.modes = FlightModes(rig.safety, self._on_event, self._let_go)
        self.rows = FlightRows()
        self.clock = FlightClock(self.dt)
        # replanning in flight: its solver in a process of its own, started now (it plans the
        # scenario again while the links connect), the policy in the loop once it is ready
        self.remote = RemoteSolver(plan) if rig.replan_hz > 0 else None
        self.reference = reference
        self.stop_requested = False
        self.q_arm = refs.q[0, NB:-1].copy()  # the servos' goals

    @property
    def refs(self) -> FlightSamples:
        """The plan's reference at every tick."""
        return self.core.refs

    @property
    def mode(self) -> Mode:
        return self.modes.mode

    # --- links and checks --------------------------------------------------------------------
    def _console(self, i: int, text: str) -> None:
        self.log.write("/console", {"t": timebase.now(), "quadcopter": i, "text": text})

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
        deadline = timebase.now() + 3.0
        while timebase.now() < deadline and (
            self.mocap.rate_hz() is None or None in self.radios.battery_v
        ):
            timebase.sleep(0.05)
        pose = self.mocap.latest()
        checks.append(
            Check(
                "pose tracked",
                pose is not None and pose.valid,
                "frames arriving" if pose else "no frame",
            )
        )
        if pose is not None:
            checks.append(self._mocap_rate())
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
        if self.remote is not None:
            checks.append(self._replanning_ready())
        if pose is not None:
            dist = float(np.linalg.norm(pose.p - self.refs.p[0]))
            near = dist <= self.rig.safety.max_start_distance_m
            checks.append(Check("near the plan's start", near, f"{dist:.3f} m from it"))
        return checks

    def _mocap_rate(self) -> Check:
        """The frames arrive at ``[mocap] rate_hz`` on the loop's clock, within a factor 1.5
        (off: the rate is not the rig file's, or a twin runs at another ``time_scale``)."""
        rate, want = self.mocap.rate_hz(), self.rig.mocap.rate_hz
        if rate is None:
            return Check("motion-capture rate", True, "too few frames to measure")
        ok = want / 1.5 <= rate <= 1.5 * want
        detail = f"{rate:.0f} Hz on the rig's time, [mocap] rate_hz = {want:g}"
        if not ok and self.rig.radios.uris[0].startswith("udp://"):
            detail += f"; time_scale {self.rig.time_scale:g} here: does the twin run at it?"
        return Check("motion-capture rate", ok, detail)

    def _replanning_ready(self) -> Check:
        """Wait for the replanner's process; once ready, the loop's replanner on it."""
        if self.remote is None:
            return Check("replanning ready", False, "no replanner was started")
        why = self.remote.ready()
        if why is not None:
            return Check("replanning ready", False, why)
        self.core.replanner = Replanner(
            self.reference, self.remote, self.rig, self.plan.robot_joints, log=self._replanned
        )
        n = sum(self.remote.replannable)
        took = self.remote.t_ready or 0.0
        return Check("replanning ready", True, f"{n} segments replan (ready in {took:.1f} s)")

    def _replanned(self, outcome: dict[str, Any]) -> None:
        self.log.write("/replan", {"t": timebase.now(), **outcome})

    # --- the modes' hooks ----------------------------------------------------------------------
    def _on_event(self, event: dict[str, Any]) -> None:
        self.log.write("/watchdog", event)
        if event["mode"] != Mode.DONE:
            t = event["t"] - self.clock.t0 if self.clock.t0 else 0.0
            self.progress(
                f"watchdog at {t:.1f} s: {event['event']} ({event['detail']}): {event['mode']}"
            )

    def _let_go(self) -> None:
        """A descent begins: the gripper opens before it."""
        self.core.gripper.abandon()
        self.servos.write(self.q_arm, self.core.gripper.target)

    def _link_faults(self, now: float) -> list[tuple[str, str]]:
        """The links' faults the watchdog lands for: a radio or the servo link lost, deadlines
        missed."""
        faults = []
        if self.radios.lost:
            uri, msg = next(iter(self.radios.lost.items()))
            faults.append(("radio link down", f"{uri}: {msg}"))
        if self.servos.error:
            faults.append(("servo link lost", self.servos.error))
        missed = self.clock.missed(now, self.rig.rate_hz)
        if missed is not None and missed > self.rig.safety.max_missed_deadlines:
            faults.append(("deadlines missed", f"{100 * missed:.0f} % of the last ticks"))
        return faults

    # --- the loop ---------------------------------------------------------------------------
    def _measure(self, pose: Pose) -> Measurement:
        present = self.servos.read()
        q_present = present[0] if present else self.q_arm
        e, f = self.estimator, np.ascontiguousarray
        return Measurement(
            f(pose.p, float),
            f(pose.R, float),
            f(e.v, float),
            f(e.w, float),
            f(q_present, float),
            fresh=e.fresh,
        )

    def _command(self, k: int, now: float, pose: Pose) -> None:
        """Control and allocation on the pose; the setpoints sent."""
        self.estimator.update(pose)
        m = self._measure(pose)
        landing = None if self.mode == Mode.PLAN else self.modes.descent(pose, now)
        c = self.core.step(m, k * self.dt, landing)
        self.q_arm = np.array(c.arm_q[:-1], dtype=float)
        cmd = c.allocation.command
        Rz = self.core.allocator.Rz
        setpoints = []
        for i in range(len(Rz)):
            roll, pitch, _ = roll_pitch_yaw(quad_attitude(pose.R, Rz[i], cmd.alpha[i], cmd.beta[i]))
            thrust = thrust_to_command(self.rig.radios, float(cmd.thrust[i]))
            self.radios.send(i, math.degrees(roll), math.degrees(pitch), thrust)
            setpoints.append((math.degrees(roll), math.degrees(pitch), thrust))
        self.servos.write(self.q_arm, c.gripper_m)
        ref = landing if landing is not None else self.refs.flight(cast(int, c.row))
        write_tick(self.log, now, c, ref, setpoints, m.q_M(c.gripper_m))
        if c.row is not None:
            state = np.r_[pose.p, matrix_to_xyz_intrinsic(pose.R), m.q_M(c.gripper_m)]
            self.rows.add(k * self.dt, self.refs, c, state, float(rotation_angle(ref.R, pose.R)))

    def _blind(self, now: float) -> None:
        """Level setpoints at a share of the weight, then nothing: landing without a pose."""
        if self.modes.blind_over(now):
            self._finish(now, "blind descent over")
            return
        s, params = self.rig.safety, self.platform.params
        n = len(self.core.allocator.Rz)
        weight = params.total_mass_kg * params.gravity_m_s2
        thrust = thrust_to_command(self.rig.radios, s.blind_land_thrust * weight / n)
        for i in range(n):
            self.radios.send(i, 0.0, 0.0, thrust)

    def _finish(self, now: float, why: str) -> None:
        self.radios.cut()
        self.modes.finish(now, why)

    def _gripper_events(self, t_plan: float, now: float, pose: Pose | None) -> None:
        """The plan's gripper events due by ``t_plan``: the payload each closing carries (from
        the object's model) fed forward, the grasp offset measured where the pose is known."""
        if t_plan < self.core.gripper.next_t:
            return
        measured = None if pose is None else self._measure(pose)
        for event, delta in self.core.gripper_events(t_plan, measured, self._carry):
            if delta is not None:
                self.log.write("/grasp", {"t": now, "object": event.object, "offset_tcp_m": delta})

    def _carry(self, event: GripperEvent) -> pin.Inertia | None:
        """What the gripper holds after ``event``: the next closing's payload (None: a handle,
        or an opening)."""
        if event.action == "close" and self.payloads:
            return self.payloads.pop(0)
        return None

    def _tick(self, k: int, now: float) -> None:
        pose = self.mocap.latest()
        if pose is not None and self.mode != Mode.BLIND:
            write_pose(self.log, now, pose)
        if self.stop_requested:
            self.stop_requested = False
            if self.rig.safety.on_stop == "cut":
                self._finish(now, "stop requested")
                return
            self.modes.trip("stop requested", "Ctrl-C or SIGTERM", Mode.LAND, now)
        last = len(self.refs.p) - 1
        planned = self.refs.p[min(k, last)]
        self.modes.watch(now, pose, self._link_faults(now), planned)
        t_plan = k * self.dt
        if self.mode == Mode.PLAN:
            self._gripper_events(t_plan, now, pose)
        if self.mode == Mode.PLAN and k >= last:
            self.modes.trip("plan done", f"{t_plan:.1f} s", Mode.LAND, now)
        if self.mode == Mode.BLIND:
            self._blind(now)
        elif self.mode in (Mode.PLAN, Mode.LAND) and pose is not None:
            self._command(min(k, last), now, pose)
            if self.mode == Mode.LAND and self.modes.landed(now, pose, self.estimator.v[2]):
                self._finish(now, "landed")

    def fly(self) -> dict[str, Any]:
        """Pre-flight, then fly until landed or cut, on the rig's time; the summary."""
        with timebase.scaled_time(self.rig.time_scale):
            return self._fly()

    def _fly(self) -> dict[str, Any]:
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
            links = ("motion capture", "radio links", "servos")
            why = c.detail if c.name in links else f"{c.name}: {c.detail}"
            raise ArmingRefused(f"refused to arm: {why}")
        self.progress("pre-flight passed; flying")
        old = {s: signal.signal(s, self._on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            with realtime():
                self.modes.start(self.clock.start())
                k = 0
                while self.mode != Mode.DONE:
                    start = timebase.now()
                    self._tick(k, start)
                    self.clock.record(k, start, self.log)
                    if k % self.rig.rate_hz == 0 and None not in self.radios.battery_v:
                        self.log.write("/battery", {"t": start, "volts": self.radios.battery_v})
                    k = self.clock.next(k)
        finally:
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
        rows = self.rows.arrays()
        c = self.clock
        report = flight_metrics(rows, c.timing, len(c.skipped), self.modes.events, self.dt)
        if len(rows["t"]):
            plot_flight(rows, self.out, f"{self.plan.scenario} on {self.rig.name}")
        return report

    def _close(self, summary: dict[str, Any]) -> None:
        for link in (self.radios, self.servos, self.mocap):
            link.close()
        summary["replanning"] = self._replanning()
        if self.remote is not None:
            self.remote.close()
        summary["log"] = str(self.log.close())
        summary["log_messages"] = dict(self.log.counts)
        write_json_atomic(self.out / "summary.json", summary)

    def _replanning(self) -> dict[str, Any]:
        """What the replanner did (``summary.json``'s ``replanning``), or that it was off."""
        replanner = self.core.replanner
        if replanner is not None:
            # a replan asked as the flight ended has no outcome
            unanswered = int(replanner.pending is not None)
            return {"on": True, **replanner.stats.as_dict(), "unanswered": unanswered}
        if self.remote is not None:
            return {"on": False, "why": "the replanner was not ready (see the pre-flight checks)"}
        return {"on": False, "why": "replan_hz = 0 in the rig file"}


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
