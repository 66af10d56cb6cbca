"""``uamkit twin``: the simulator's plant in real time, behind the links the hardware has.

The MuJoCo world of the plan (with the disturbance world of ``[sim]``, and a floor) is stepped
on the wall clock. Each quadcopter is a Crazyflie on ``udp://127.0.0.1:PORT`` (the rig's radio
URIs): its stock attitude loop is played by the simulator's onboard gimbal PID, which turns the
gimbal until the quadcopter's thrust axis is the one of the commanded roll and pitch (at its
own yaw, which the gimbal fixes); its thrust is the rig's thrust curve of the command; without a
setpoint for 0.5 s it gives none, as the stock firmware does. The arm is Dynamixel servos on a
pseudo-terminal linked at the rig's servo port (position mode: each servo's loop is played by
the simulator's computed-torque arm control toward the goal, a stiff position servo within the
motors' torque limits); closing and opening the gripper servo triggers the plan's next gripper event. The
platform's pose streams over NatNet at the motion-capture rate. Until the first setpoint
arrives the platform is held at the plan's start, as on a stand (plans start in the air).
"""

from __future__ import annotations

import gc
import signal
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import urlparse

import mujoco
import numpy as np

from uamkit.io import write_json_atomic
from uamkit.models.platform import PlatformModel
from uamkit.models.scene import SceneSpec
from uamkit.plan import GripperEvent, Plan
from uamkit.rig import timebase
from uamkit.rig.config import RigConfig, RigError
from uamkit.rig.links import ADDR_GOAL_POSITION, ADDR_PRESENT_POSITION, ADDR_TORQUE_ENABLE
from uamkit.rig.setpoints import command_to_thrust, gimbal_angles, roll_pitch_yaw, thrust_axis
from uamkit.rig.twin_links import CrazyflieServer, NatNetServer, ServoServer
from uamkit.sim.config import SimConfig
from uamkit.sim.core import GripperSchedule, GripperTargets
from uamkit.sim.loop import Simulator
from uamkit.sim.metrics import containment_checks, task_checks
from uamkit.spatial import quat_wxyz

SERVO_PROFILE_S = 0.04  # the servos' motion profile toward a new goal (time constant)


@dataclass(frozen=True)
class _TwinState:
    """What the task checks read of a run."""

    world: Any
    socket_capture: Any


class Twin:
    """The plant of one plan in real time, and the servers in front of it."""

    def __init__(
        self,
        platform: PlatformModel,
        world: SceneSpec,
        plan: Plan,
        rig: RigConfig,
        config: SimConfig | None = None,
        cut_mocap_at_s: float | None = None,
        placements: list[tuple[str, str, str]] | None = None,
    ):
        self.placements = placements or []
        self.sim = Simulator(platform, world, plan, config or SimConfig(), floor=True)
        self.plant = self.sim.start()  # the world, its effects, the platform's own loops
        self.rig, self.plan, self.spec = rig, plan, world
        self.cut_mocap_at_s = cut_mocap_at_s
        self.cfs = []
        for i, uri in enumerate(rig.radios.uris):
            u = urlparse(uri)
            if u.scheme != "udp" or u.hostname is None or u.port is None:
                raise RigError(
                    f"radios.uris[{i}]: the twin serves udp://HOST:PORT links, got {uri}"
                )
            try:
                self.cfs.append(CrazyflieServer(i, u.hostname, u.port))
            except OSError as exc:
                raise RigError(f"radios.uris[{i}]: cannot listen on {uri}: {exc}") from None
        self.servo_ids = [*rig.servos.ids, rig.servos.gripper_id]
        self.servos = ServoServer(self.servo_ids, rig.servos.port)
        self.mocap = NatNetServer(rig.mocap.host, rig.mocap.command_port, rig.mocap.rigid_body_id)
        r, m = self.plant, self.sim.world.model
        h = r.h
        self.h = h
        self.Rz = r.Rz
        self.gen_bodies = [int(m.site_bodyid[s]) for s in r.env.sites[::4]]
        # the plan's gripper events, taken as the gripper servo is sent closed or open: closed
        # below the threshold midway between the remote PC's two targets, open above it
        grip_open = float(self.sim.world.data.qpos[self.plant.h.arm_q][-1])
        self.schedule = GripperSchedule(self.sim.reference, GripperTargets.of(platform, grip_open))
        self.grip_threshold = self.schedule.targets.threshold_m
        self.gripper_closed = False
        self.goal_ref: np.ndarray | None = None
        self.gripper_log: list[dict[str, Any]] = []
        self.held: str | None = None
        self.goal_rate = np.zeros(len(rig.servos.ids))
        self.sim_time = 0.0
        self.hold_qpos = self.sim.world.data.qpos.copy()
        self.released_at: float | None = None
        self.lag_max = 0.0
        self.steps = 0
        arm_q0 = self.sim.world.data.qpos[h.arm_q]
        for k, i in enumerate(self.servo_ids):
            s = self.servos.servos[i]
            s.set(ADDR_GOAL_POSITION, 4, self._ticks(k, float(arm_q0[k])))
            s.set(ADDR_PRESENT_POSITION, 4, self._ticks(k, float(arm_q0[k])))

    # --- the servos ------------------------------------------------------------------------
    def _ticks(self, k: int, value: float) -> int:
        c = self.rig.servos
        if k < len(c.ids):
            return round(c.zero_ticks[k] + c.directions[k] * c.ticks_per_rad * value)
        return round(c.gripper_zero_ticks + c.gripper_ticks_per_m * value)

    def _value(self, k: int, ticks: int) -> float:
        c = self.rig.servos
        if k < len(c.ids):
            return (ticks - c.zero_ticks[k]) / (c.directions[k] * c.ticks_per_rad)
        return (ticks - c.gripper_zero_ticks) / c.gripper_ticks_per_m

    def _arm(self, dt: float) -> None:
        """Each servo's position loop (torque on) toward its goal; the gripper's events."""
        d, h, m = self.sim.world.data, self.h, self.sim.world.model
        q, qd = d.qpos[h.arm_q], d.qvel[h.arm_v]
        n = h.n_arm
        with self.servos.lock:
            tables = [self.servos.servos[i] for i in self.servo_ids]
            goal = [self._value(k, s.get(ADDR_GOAL_POSITION, 4)) for k, s in enumerate(tables)]
            on = [s.get(ADDR_TORQUE_ENABLE, 1) == 1 for s in tables]
            for k, s in enumerate(tables):
                s.set(ADDR_PRESENT_POSITION, 4, self._ticks(k, float(q[k])))
        # the servos' position loops: each goal through the servo's motion profile (a first-
        # order approach, SERVO_PROFILE_S) tracked stiffly by the simulator's computed torque;
        # no torque where the torque is off
        g = np.array(goal[:n])
        if self.goal_ref is None:
            self.goal_ref = g.copy()
        step = (g - self.goal_ref) * min(1.0, dt / SERVO_PROFILE_S)
        self.goal_ref = self.goal_ref + step
        self.goal_rate = step / dt
        R = d.xmat[h.base].reshape(3, 3)
        grip = float(q[n])
        tau = self.plant.arm.update(
            np.r_[self.goal_ref, grip],
            np.r_[self.goal_rate, 0.0],
            np.zeros(n + 1),
            q.copy(),
            qd.copy(),
            R,
            dt,
        )
        d.ctrl[h.arm_ctrl] = np.where(on[:n], tau, 0.0)
        lo, hi = m.actuator_ctrlrange[h.grip_act]
        d.ctrl[h.grip_act] = min(max(goal[n], lo), hi)
        closing = goal[n] < self.grip_threshold
        if closing != self.gripper_closed:
            self.gripper_closed = closing
            want = "close" if closing else "open"
            event = self.schedule.next_of(want)
            if event is None and want == "open" and self.held is not None:
                # opened beyond the plan (before landing): it lets go of what it holds
                event = GripperEvent("open", "end", self.held)
            if event is not None:
                self.held = event.object if event.action == "close" else None
                self.gripper_log.append(self._event_record(event))
                self.plant.take(event)

    # --- the quadcopters -------------------------------------------------------------------
    def _onboard(self, now: float, dt: float) -> None:
        d, h = self.sim.world.data, self.h
        R_WB = d.xmat[h.base].reshape(3, 3)
        q_g = d.qpos[h.gimbal_q].reshape(4, 2)
        thrust, angles = np.zeros(4), np.zeros((4, 2))
        for i, cf in enumerate(self.cfs):
            sp = cf.thrust_command(now)
            thrust[i] = command_to_thrust(self.rig.radios, sp.thrust)
            yaw = roll_pitch_yaw(d.xmat[self.gen_bodies[i]].reshape(3, 3))[2]
            axis = thrust_axis(sp.roll, sp.pitch, yaw)
            angles[i] = gimbal_angles(R_WB, self.Rz[i], axis, float(q_g[i, 0]))
        rotor_cmd, _ = self.plant.gimbals.update(
            thrust, angles, q_g.copy(), d.qvel[h.gimbal_v].reshape(4, 2).copy(), dt
        )
        d.ctrl[h.rotor_ctrl] = rotor_cmd.ravel()

    def _event_record(self, e: Any) -> dict[str, Any]:
        """A gripper event as applied: when, and where every free object was."""
        from uamkit.sim.events import object_pose

        where = {
            o.name: object_pose(self.sim.world, self.spec, o.name)[0].round(4).tolist()
            for o in self.spec.objects
            if o.movable
        }
        return {
            "t": round(self.sim_time, 3),
            "action": e.action,
            "object": e.object,
            "objects": where,
        }

    def _stream_pose(self, t_flight: float | None) -> None:
        cut = self.cut_mocap_at_s
        if cut is not None and t_flight is not None and t_flight >= cut:
            return
        d, h = self.sim.world.data, self.h
        w, x, y, z = quat_wxyz(d.xmat[h.base].reshape(3, 3))
        self.mocap.send(d.xpos[h.base].astype(np.float32), np.array([x, y, z, w]))

    # --- the clock ---------------------------------------------------------------------------
    def serve(self, duration_s: float | None = None, exit_after_idle_s: float | None = None):
        """Step the plant on the wall clock until stopped (SIGINT/SIGTERM), ``duration_s`` of
        flight, or ``exit_after_idle_s`` without setpoints after some arrived."""
        r, cfg = self.plant, self.sim.config
        m, d = self.sim.world.model, self.sim.world.data
        stride = cfg.ticks(cfg.onboard_hz)
        mocap_every = cfg.ticks(cfg.mocap_hz)
        dt_stride = stride / cfg.physics_hz
        stop = {"now": False}

        def on_signal(_sig: int, _frame: Any) -> None:
            stop["now"] = True

        old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        sys.setswitchinterval(0.0005)  # the servo thread answers within a millisecond
        gc.collect()
        gc.freeze()  # a full collection would stall the clock
        t0 = timebase.now()
        tick = 0
        try:
            while not stop["now"]:
                now = timebase.now()
                for cf in self.cfs:
                    cf.poll(now)
                self.mocap.poll()
                last = max(cf.setpoint.t for cf in self.cfs)
                if self.released_at is None and last >= 0:
                    self.released_at = now
                flight = None if self.released_at is None else now - self.released_at
                if duration_s is not None and flight is not None and flight > duration_s:
                    break
                if exit_after_idle_s is not None and last >= 0 and now - last > exit_after_idle_s:
                    break
                t_sim = tick / cfg.physics_hz
                if t_sim > now - t0:
                    timebase.sleep(min(0.001, t_sim - (now - t0)))
                    continue
                self.lag_max = max(self.lag_max, now - t0 - t_sim)
                if tick % mocap_every == 0:
                    r.env.update(d, t_sim)
                    self._stream_pose(flight)
                self.sim_time = t_sim
                self._onboard(now, dt_stride)
                self._arm(dt_stride)
                if self.released_at is None:  # on the stand
                    d.qpos[:7] = self.hold_qpos[:7]
                    d.qvel[:6] = 0.0
                mujoco.mj_step(m, d, stride)
                tick += stride
                self.steps += 1
        finally:
            for s, h in old.items():
                signal.signal(s, h)
        return tick / cfg.physics_hz

    def report(self, simulated_s: float) -> dict[str, Any]:
        """The twin's summary: the simulator's task checks of the world as it ended, whether
        each placed object is inside what it was put into, and the clock."""
        state = _TwinState(self.sim.world, self.plant.gripper.capture)
        checks = task_checks(state, self.spec, self.plan)  # type: ignore[arg-type]
        checks += containment_checks(state, self.spec, self.placements)
        d, h = self.sim.world.data, self.h
        return {
            "success": bool(checks) and all(c.passed for c in checks),
            "task_checks": [c.as_dict() for c in checks],
            "simulated_s": simulated_s,
            "max_lag_s": self.lag_max,
            "setpoints_received": [cf.setpoints_received for cf in self.cfs],
            "final_base_position_m": d.xpos[h.base].tolist(),
            "final_base_speed_m_s": float(np.linalg.norm(d.qvel[h.free_v : h.free_v + 3])),
            "floor_contact": self._touching_floor(),
            "gripper_events": self.gripper_log,
            "final_objects": self._event_record(type("End", (), {"action": "end", "object": ""}))[
                "objects"
            ],
            "landed": self._on_floor(),
        }

    def _touching_floor(self) -> bool:
        m, d = self.sim.world.model, self.sim.world.data
        floor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "uamkit_floor")
        return any(floor in (c.geom1, c.geom2) for c in d.contact[: d.ncon])

    def _on_floor(self) -> bool:
        """The platform down on the floor: touching it and no longer falling. Only the vertical
        speed counts: a platform that came down drifting may still roll on its passive gimbals
        or slide for a few seconds after the motors are cut (seen at 0.3 m/s 3 s later)."""
        d = self.sim.world.data
        touching = self._touching_floor()
        falling = float(d.qvel[self.h.free_v + 2])
        return bool(touching and abs(falling) < 0.5)

    def close(self) -> None:
        for cf in self.cfs:
            cf.close()
        self.servos.close()
        self.mocap.close()


def run_twin(
    twin: Twin,
    out: Path,
    duration_s: float | None = None,
    exit_after_idle_s: float | None = None,
    ready: Any = None,
) -> dict[str, Any]:
    """Serve ``twin`` until stopped (see :meth:`Twin.serve`), calling ``ready(twin)`` once it
    listens; write ``twin_summary.json`` into ``out``. The twin is closed in any case."""
    try:
        if ready is not None:
            ready(twin)
        with timebase.scaled_time(twin.rig.time_scale):
            simulated = twin.serve(duration_s, exit_after_idle_s)
        summary = twin.report(simulated)
    finally:
        twin.close()
    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out / "twin_summary.json", summary)
    return summary
