"""The closed loop (Fig. 3) at the paper's rates, with delay, noise and saturation.

Per physics tick (``physics_hz``): MuJoCo steps. Every ``mocap_hz`` tick the motion capture
samples the body's pose and twist (noisy); every ``remote_hz`` tick the remote PC takes the
latest sample, runs feedback linearization and the allocation, and sends the
generator commands and the arm reference, which arrive ``delay_s`` later. Every ``onboard_hz``
tick each quadcopter turns its gimbal (PID on noisy angle estimates) and mixes its rotor
thrusts (clipped at 0..t_max; the motors then lag). Every ``arm_hz`` tick the arm controller
applies computed torque. Gripper events at segment ends engage or release the welds.
The loop returns a result object and never plots.
"""

from __future__ import annotations

import collections
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
import pinocchio as pin

from uamkit.control.allocation import ALLOCATORS
from uamkit.control.allocation.base import GeneratorCommand
from uamkit.control.arm import ArmController
from uamkit.control.onboard import GimbalControllers
from uamkit.control.vehicle import FlightController
from uamkit.models.mjcf import rotor_actuator_name
from uamkit.models.platform import PlatformModel, gimbal_joint_names
from uamkit.sim.config import SimConfig
from uamkit.sim.reference import FlightSamples, Reference, base_rotation
from uamkit.sim.world import (
    GRIP_BODY,
    World,
    build_world,
    engage_weld,
    engage_weld_at,
    release_weld,
)
from uamkit.spatial import matrix_to_xyz_intrinsic
from uamkit.tasks.scenario import Scenario
from uamkit.vkc.chain import object_link

Progress = Callable[[str], None]
FRAME_HZ = 10  # world snapshots kept for keyframes and the animation


@dataclass(frozen=True, eq=False)
class SimLog:
    """Time series at the remote-PC rate. Columns are documented in ``uamkit.sim.io``."""

    t: np.ndarray  # (K,)
    reference: np.ndarray  # (K, 10) planning joints: base x y z roll pitch yaw, arm 1-3, gripper
    state: np.ndarray  # (K, 10) the same, measured (true state)
    position_error: np.ndarray  # (K,) m
    attitude_error: np.ndarray  # (K,) rad
    thrust_cmd: np.ndarray  # (K, 4) N
    alpha_cmd: np.ndarray  # (K, 4) rad
    beta_cmd: np.ndarray  # (K, 4) rad
    alpha: np.ndarray  # (K, 4) rad, gimbal angles reached
    beta: np.ndarray  # (K, 4)
    rotor_thrust: np.ndarray  # (K, 16) N, after the motor lag
    rotor_saturated: np.ndarray  # (K, 16) bool
    segment: np.ndarray  # (K,) index of the plan segment


@dataclass(frozen=True, eq=False)
class SimResult:
    """Outcome of one closed-loop run."""

    log: SimLog
    duration_s: float
    wall_time_s: float
    segments: tuple[str, ...]
    final_qpos: np.ndarray
    world: World
    stable: bool
    saturation_fraction: float = 0.0  # share of rotor commands clipped at 0 or t_max
    frames: tuple[tuple[float, np.ndarray], ...] = ()  # (t, qpos) at FRAME_HZ, for pictures
    segment_ends: tuple[float, ...] = ()  # when each segment's motion and hold ended (s)
    segment_steps: tuple[int, ...] = ()  # the plan step each segment belongs to
    socket_capture: SocketCapture | None = None  # the bulb against its socket when let go

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall-clock second."""
        return self.duration_s / max(self.wall_time_s, 1e-9)


class _Delay:
    """A queue that delivers what was sent ``ticks`` physics ticks earlier."""

    def __init__(self, ticks: int, initial: Any):
        self.ticks = ticks
        self.queue: collections.deque[tuple[int, Any]] = collections.deque()
        self.current = initial

    def send(self, tick: int, value: Any) -> None:
        self.queue.append((tick + self.ticks, value))

    def receive(self, tick: int) -> Any:
        while self.queue and self.queue[0][0] <= tick:
            self.current = self.queue.popleft()[1]
        return self.current


def _set_robot_state(world: World, platform: PlatformModel, q: np.ndarray) -> None:
    d = world.data
    free = world.model.joint("base_link_free")
    adr = free.qposadr[0]
    R = base_rotation(q[3:6])
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, R.ravel())
    d.qpos[adr : adr + 3] = q[:3]
    d.qpos[adr + 3 : adr + 7] = quat
    for k, name in enumerate(platform.arm_joint_names):
        d.joint(name).qpos = q[6 + k]
    d.joint("gripper_right").qpos = q[9]


class Simulator:
    """One closed-loop run of a plan in its scenario's world."""

    def __init__(
        self,
        platform: PlatformModel,
        scenario: Scenario,
        plan: dict[str, Any],
        config: SimConfig | None = None,
    ):
        self.platform = platform
        self.scenario = scenario
        self.plan = plan
        self.config = config or SimConfig()
        self.rng = np.random.default_rng(self.config.seed)
        self.world = build_world(platform.params, scenario, plan, self.config.physics_hz)
        self.reference = Reference(plan, self.config.hold_s)
        m = self.world.model
        self.base = self.world.body("base_link")
        self.rotor_ids = np.array(
            [[m.actuator(rotor_actuator_name(i, k)).id for k in range(4)] for i in range(4)]
        )
        self.gimbal_qpos = np.array(
            [[m.joint(n).qposadr[0] for n in gimbal_joint_names(i)] for i in range(4)]
        )
        self.gimbal_qvel = np.array(
            [[m.joint(n).dofadr[0] for n in gimbal_joint_names(i)] for i in range(4)]
        )
        self.arm_names = platform.arm_joint_names[:3]
        self.arm_qpos = np.array([m.joint(n).qposadr[0] for n in self.arm_names])
        self.arm_qvel = np.array([m.joint(n).dofadr[0] for n in self.arm_names])
        self.arm_act = np.array([m.actuator(n).id for n in self.arm_names])
        self.grip_act = m.actuator("gripper").id
        self.free_qvel = m.joint("base_link_free").dofadr[0]
        self.capture: SocketCapture | None = None  # set when a bulb is let go in its socket

    def _socket_capture(self, step: Any) -> SocketCapture:
        """Where the bulb's tip is, against the socket's receptacle axis, as the gripper lets
        go; within the capture funnel the socket's thread takes it to its seat (the pose the
        plan put it in), outside it the bulb is not held."""
        scenario, w = self.scenario, self.world
        bulb, socket = scenario.object(step.object), scenario.object(step.into)
        X_bulb = pin.SE3(*object_pose(w, scenario, bulb.name)[::-1])
        X_sock = pin.SE3(*object_pose(w, scenario, socket.name)[::-1])
        tip = X_bulb * bulb.tree.link_poses({})[step.link]
        rec = X_sock * socket.tree.link_poses({})[step.into_link]
        local = rec.actInv(tip.translation)
        lateral = float(np.hypot(local[0], local[1]))
        axial = float(local[2])
        captured = lateral <= CAPTURE_RADIUS_M and axial >= -CAPTURE_DEPTH_M
        final = self.plan["objects_final"][bulb.name]
        X_seated = pin.SE3(
            pin.Quaternion(*final["quat_wxyz"]).toRotationMatrix(),
            np.asarray(final["position"], dtype=float),
        )
        return SocketCapture(captured, lateral, axial, X_sock.actInv(X_seated))

    def _events(self) -> list[tuple[float, str, Any]]:
        """(time, kind, payload) of the gripper events, from the scenario's steps."""
        events: list[tuple[float, str, Any]] = []
        for seg in self.reference.segments:
            step = self.scenario.steps[seg.step]
            if seg.name.endswith(": retreat"):
                events.append((seg.t0, "release", step))
            if step.action == "grasp" and seg.name.endswith(": approach"):
                events.append((seg.t0 + seg.duration, "grasp", step))
        return sorted(events, key=lambda e: e[0])

    def _grip_event(self, kind: str, step: Any, carried: str | None) -> str | None:
        """Engage or release the welds of a gripper event; returns what is carried after it."""
        w = self.world
        if kind == "grasp":
            eq = w.welds.get((step.object, step.link))
            if eq is not None:
                engage_weld(w, eq)
            if self.scenario.object(step.object).movable:
                w.set_contacts(step.object, False)
                return str(step.object)
            return carried
        for eq in w.welds.values():
            release_weld(w, eq)
        if carried is not None:
            w.set_contacts(carried, True)
        if step.action == "insert" and step.object in w.socket_welds:
            self.capture = self._socket_capture(step)
            if self.capture.captured:
                engage_weld_at(w, w.socket_welds[step.object], self.capture.relative_pose)
        return None

    def run(self, progress: Progress | None = None) -> SimResult:
        """Simulate the whole plan."""
        cfg, w = self.config, self.world
        m, d = w.model, w.data
        q0, _, _ = self.reference.joints(0.0)
        _set_robot_state(w, self.platform, q0)
        params = self.platform.params
        hover_rotor = params.total_mass_kg * params.gravity_m_s2 / 16.0
        d.act[:] = 0.0
        d.act[self.rotor_ids.ravel()] = hover_rotor
        mujoco.mj_forward(m, d)
        flight = FlightController(self.platform)
        allocator = ALLOCATORS[cfg.allocator](params)
        gimbals = GimbalControllers(params)
        arm = ArmController(self.platform)
        hover_cmd = allocator.previous
        downlink = _Delay(
            cfg.delay_ticks,
            (hover_cmd.thrust.copy(), np.zeros((4, 2)), q0[6:], np.zeros(4), np.zeros(4)),
        )
        n_ticks = int(np.ceil(self.reference.duration * cfg.physics_hz)) + 1
        remote, onboard, arm_every = (
            cfg.ticks(cfg.remote_hz),
            cfg.ticks(cfg.onboard_hz),
            cfg.ticks(cfg.arm_hz),
        )
        dt_remote, dt_onboard, dt_arm = (
            remote / cfg.physics_hz,
            onboard / cfg.physics_hz,
            arm_every / cfg.physics_hz,
        )
        # the reference at every remote-PC tick, sampled at once
        refs = self.reference.sample(np.arange(0, n_ticks, remote) / cfg.physics_hz)
        noise = _Noises(self.rng, cfg)
        events = self._events()
        grip_closed = 0.5 * params.arm.gripper.opening_min_m
        gripper_target = q0[9]
        log = _LogBuffer(len(refs))
        clipped = np.zeros((4, 4), dtype=bool)
        carried: str | None = None
        frames: list[tuple[float, np.ndarray]] = []
        stable = True
        next_report = 0.0
        # physics runs in strides between the loops' updates (and the commands' arrivals), which
        # all fall on multiples of the stride; the gripper events land within one stride
        mocap_every = cfg.ticks(cfg.mocap_hz)
        stride = math.gcd(remote, onboard, arm_every, cfg.delay_ticks, mocap_every)
        frame_every = cfg.physics_hz // FRAME_HZ
        base, fv = self.base, self.free_qvel
        gim_q, gim_v = _span(self.gimbal_qpos.ravel()), _span(self.gimbal_qvel.ravel())
        rotor_ctrl = _span(self.rotor_ids.ravel())
        arm_q = _span(np.append(self.arm_qpos, m.joint("gripper").qposadr[0]))
        arm_v = _span(np.append(self.arm_qvel, m.joint("gripper").dofadr[0]))
        arm_ctrl, grip_act = _span(self.arm_act), self.grip_act
        n_arm = len(self.arm_qpos)
        clip_sum, clip_count = 0.0, 0
        t_wall = time.perf_counter()
        for tick in range(0, n_ticks, stride):
            t = tick / cfg.physics_hz
            while events and events[0][0] <= t:
                _, kind, step = events.pop(0)
                carried = self._grip_event(kind, step, carried)
                gripper_target = grip_closed if kind == "grasp" else q0[9]
                # the arm's model carries what the gripper holds (the plan knows the object)
                arm.set_payload(
                    None if carried is None else payload_inertia(w, self.scenario, carried)
                )
            if tick % mocap_every == 0:  # motion capture: the body's pose and twist, noisy
                n = noise.mocap()
                mocap = (
                    d.xpos[base] + n[0:3],
                    d.xmat[base].reshape(3, 3) @ pin.exp3(n[3:6]),
                    d.qvel[fv : fv + 3] + n[6:9],
                    d.qvel[fv + 3 : fv + 6] + n[9:12],
                )
            if tick % remote == 0:  # the remote PC, on the latest motion-capture sample
                k = tick // remote
                ref = refs.flight(k)
                p, R, v, om = mocap
                R_true = d.xmat[base].reshape(3, 3)
                q_M = d.qpos[arm_q].copy()
                q_M[n_arm] = gripper_target
                u = flight.update(ref, p, v, R, om, q_M, dt_remote)
                cmd = allocator.allocate(u, dt_remote).command
                n = noise.command()
                downlink.send(
                    tick,
                    (
                        cmd.thrust + n[0:4],
                        np.column_stack([cmd.alpha, cmd.beta]) + n[4:12].reshape(4, 2),
                        refs.q[k, 6:],
                        refs.qd[k, 6:],
                        refs.qdd[k, 6:],
                    ),
                )
                # log the true state
                pos_err = log.record(
                    k, t, refs, d, base, R_true, arm_q, cmd, gim_q, rotor_ctrl, clipped
                )
                if pos_err > 0.5 or not np.all(np.isfinite(d.qpos)):
                    stable = False
                    break
                if tick % frame_every == 0:
                    frames.append((t, d.qpos.copy()))
                if progress is not None and t >= next_report:
                    progress(f"simulating: {t:5.1f} / {self.reference.duration:.1f} s")
                    next_report += 5.0
            thrust_cmd, angle_cmd, q_r, qd_r, qdd_r = downlink.receive(tick)
            if tick % onboard == 0:
                n = noise.onboard()
                rotor_cmd, clipped = gimbals.update(
                    thrust_cmd,
                    angle_cmd,
                    d.qpos[gim_q].reshape(4, 2) + n[:8].reshape(4, 2),
                    d.qvel[gim_v].reshape(4, 2) + n[8:].reshape(4, 2),
                    dt_onboard,
                )
                d.ctrl[rotor_ctrl] = rotor_cmd.ravel()
                clip_sum += np.count_nonzero(clipped) / clipped.size
                clip_count += 1
            if tick % arm_every == 0:
                qa = d.qpos[arm_q].copy()
                qa[:n_arm] += noise.arm()
                tau = arm.update(
                    q_r, qd_r, qdd_r, qa, d.qvel[arm_v], d.xmat[base].reshape(3, 3), dt_arm
                )
                d.ctrl[arm_ctrl] = tau
                d.ctrl[grip_act] = gripper_target
            mujoco.mj_step(m, d, stride)
        wall = time.perf_counter() - t_wall
        sat = clip_sum / clip_count if clip_count else 0.0
        sim_log = log.finish()
        duration = float(sim_log.t[-1]) if len(sim_log.t) else 0.0
        ends = tuple(s.t0 + s.duration + s.hold for s in self.reference.segments)
        steps = tuple(s.step for s in self.reference.segments)
        return SimResult(
            sim_log,
            duration,
            wall,
            tuple(s.name for s in self.reference.segments),
            d.qpos.copy(),
            w,
            stable,
            sat,
            tuple(frames),
            ends,
            steps,
            self.capture,
        )


def _span(idx: np.ndarray) -> slice | np.ndarray:
    """A slice for consecutive indices (a cheap view), else the index array."""
    idx = np.asarray(idx, dtype=int)
    if len(idx) and np.array_equal(idx, np.arange(idx[0], idx[0] + len(idx))):
        return slice(int(idx[0]), int(idx[0]) + len(idx))
    return idx


class _Noises:
    """The run's noise, drawn from its generator in blocks (one call per block instead of
    several per tick). Rows: motion capture (position, attitude, velocity, rate), commands
    (thrusts and angles, on the way to the platform), onboard (gimbal angle and rate
    estimates), arm (encoders)."""

    BLOCK = 512

    def __init__(self, rng: np.random.Generator, cfg: SimConfig):
        self.rng = rng
        rep = np.repeat
        self.sigma = {
            "mocap": np.concatenate(
                [
                    rep(cfg.mocap_position_noise_m, 3),
                    rep(cfg.mocap_attitude_noise_rad, 3),
                    rep(cfg.mocap_velocity_noise_m_s, 3),
                    rep(cfg.mocap_rate_noise_rad_s, 3),
                ]
            ),
            "command": np.concatenate(
                [rep(cfg.command_noise_n, 4), rep(cfg.command_angle_noise_rad, 8)]
            ),
            "onboard": np.concatenate(
                [rep(cfg.imu_angle_noise_rad, 8), rep(cfg.imu_rate_noise_rad_s, 8)]
            ),
            "arm": rep(cfg.joint_noise_rad, 3),
        }
        self.blocks = {k: np.empty((0, len(v))) for k, v in self.sigma.items()}
        self.at = dict.fromkeys(self.sigma, 0)

    def _draw(self, kind: str) -> np.ndarray:
        i = self.at[kind]
        block = self.blocks[kind]
        if i == len(block):
            block = self.rng.standard_normal((self.BLOCK, len(self.sigma[kind])))
            block *= self.sigma[kind]
            self.blocks[kind], i = block, 0
        self.at[kind] = i + 1
        return block[i]

    def mocap(self) -> np.ndarray:
        return self._draw("mocap")

    def command(self) -> np.ndarray:
        return self._draw("command")

    def onboard(self) -> np.ndarray:
        return self._draw("onboard")

    def arm(self) -> np.ndarray:
        return self._draw("arm")


class _LogBuffer:
    """The :class:`SimLog` columns, preallocated for every remote-PC tick."""

    def __init__(self, rows: int):
        z = np.zeros
        self.cols: dict[str, np.ndarray] = {
            "t": z(rows),
            "reference": z((rows, 10)),
            "state": z((rows, 10)),
            "position_error": z(rows),
            "attitude_error": z(rows),
            "thrust_cmd": z((rows, 4)),
            "alpha_cmd": z((rows, 4)),
            "beta_cmd": z((rows, 4)),
            "alpha": z((rows, 4)),
            "beta": z((rows, 4)),
            "rotor_thrust": z((rows, 16)),
            "rotor_saturated": z((rows, 16), dtype=bool),
            "segment": z(rows, dtype=int),
        }
        self.rows = 0

    def record(
        self,
        k: int,
        t: float,
        refs: FlightSamples,
        d: mujoco.MjData,
        base: int,
        R_true: np.ndarray,
        arm_q: slice | np.ndarray,
        cmd: GeneratorCommand,
        gimbal_q: slice | np.ndarray,
        rotor_ctrl: slice | np.ndarray,
        clipped: np.ndarray,
    ) -> float:
        """Row ``k``: the reference and the true state; returns the position error (m)."""
        c = self.cols
        p = d.xpos[base]
        c["t"][k] = t
        c["reference"][k] = refs.q[k]
        row = c["state"][k]
        row[:3] = p
        row[3:6] = matrix_to_xyz_intrinsic(R_true)
        row[6:] = d.qpos[arm_q]
        err = float(np.linalg.norm(refs.p[k] - p))
        c["position_error"][k] = err
        E = refs.R[k].T @ R_true
        c["attitude_error"][k] = math.acos(
            min(max((E[0, 0] + E[1, 1] + E[2, 2] - 1) / 2, -1.0), 1.0)
        )
        c["thrust_cmd"][k] = cmd.thrust
        c["alpha_cmd"][k] = cmd.alpha
        c["beta_cmd"][k] = cmd.beta
        gim = d.qpos[gimbal_q]
        c["alpha"][k] = gim[0::2]
        c["beta"][k] = gim[1::2]
        c["rotor_thrust"][k] = d.actuator_force[rotor_ctrl]
        c["rotor_saturated"][k] = clipped.ravel()
        c["segment"][k] = refs.segment[k]
        self.rows = k + 1
        return err

    def finish(self) -> SimLog:
        """The log of the rows recorded."""
        return SimLog(**{name: col[: self.rows].copy() for name, col in self.cols.items()})


# the socket's funnel: a bulb released with its tip this close to the receptacle axis, and no
# more than CAPTURE_DEPTH_M short of the opening, is drawn to its seat by the thread
CAPTURE_RADIUS_M = 0.015
CAPTURE_DEPTH_M = 0.02


@dataclass(frozen=True)
class SocketCapture:
    """The bulb's tip against the receptacle when it was let go."""

    captured: bool
    lateral_m: float  # distance from the receptacle axis
    axial_m: float  # along the axis, past the opening (negative: short of it)
    relative_pose: pin.SE3  # the seated bulb root in the socket root's frame


def payload_inertia(world: World, scenario: Scenario, name: str) -> pin.Inertia:
    """The spatial inertia of object ``name`` (all its bodies) in the frame of the body the
    gripper welds it to, at the current state: the payload of the arm's computed torque."""
    m, d = world.model, world.data
    grip = world.body(GRIP_BODY)
    X_WG = pin.SE3(d.xmat[grip].reshape(3, 3).copy(), d.xpos[grip].copy())
    obj = scenario.object(name)
    root = world.body(object_link(obj.name, obj.tree.root))
    total = pin.Inertia.Zero()
    for b in range(m.nbody):
        if not _descends(m, b, root):
            continue
        # body b's inertia about its CoM along its principal axes, placed in the world
        X_WI = pin.SE3(d.ximat[b].reshape(3, 3).copy(), d.xipos[b].copy())
        I_b = pin.Inertia(float(m.body_mass[b]), np.zeros(3), np.diag(m.body_inertia[b]))
        total += (X_WG.inverse() * X_WI).act(I_b)
    return total


def _descends(m: mujoco.MjModel, b: int, ancestor: int) -> bool:
    while b != ancestor and b != 0:
        b = int(m.body_parentid[b])
    return b == ancestor


def object_pose(world: World, scenario: Scenario, name: str) -> tuple[np.ndarray, np.ndarray]:
    """World position and rotation of an object's root body in the simulation."""
    obj = scenario.object(name)
    b = world.body(object_link(obj.name, obj.tree.root))
    return world.data.xpos[b].copy(), world.data.xmat[b].reshape(3, 3).copy()
