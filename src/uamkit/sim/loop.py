"""The closed loop (Fig. 3) at the paper's rates, with delay, noise and saturation.

Per physics tick (``physics_hz``): MuJoCo steps. Every ``remote_hz`` tick the remote PC reads
the motion capture (noisy), runs feedback linearization and the allocation, and sends the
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
from uamkit.control.arm import ArmController
from uamkit.control.onboard import GimbalControllers
from uamkit.control.vehicle import FlightController
from uamkit.models.mjcf import rotor_actuator_name
from uamkit.models.platform import PlatformModel, gimbal_joint_names
from uamkit.sim.config import SimConfig
from uamkit.sim.reference import Reference, base_rotation
from uamkit.sim.world import World, build_world, engage_weld, engage_weld_at, release_weld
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

    def run(self, progress: Progress | None = None) -> SimResult:
        """Simulate the whole plan."""
        cfg, w, rng = self.config, self.world, self.rng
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
        events = self._events()
        grip_closed = 0.5 * params.arm.gripper.opening_min_m
        gripper_target = q0[9]
        rows: dict[str, list[Any]] = collections.defaultdict(list)
        rotor_cmd = np.full((4, 4), hover_rotor)
        clipped = np.zeros((4, 4), dtype=bool)
        cmd = hover_cmd
        carried: str | None = None
        frames: list[tuple[float, np.ndarray]] = []
        stable = True
        t_wall = time.perf_counter()
        next_report = 0.0
        # physics runs in strides between the loops' updates (and the commands' arrivals), which
        # all fall on multiples of the stride; the gripper events land within one stride
        stride = math.gcd(remote, onboard, arm_every, cfg.delay_ticks)
        grip = d.joint("gripper")
        grip_qpos, grip_qvel = grip.qpos, grip.qvel
        clip_sum, clip_count = 0.0, 0
        for tick in range(0, n_ticks, stride):
            t = tick / cfg.physics_hz
            while events and events[0][0] <= t:
                _, kind, step = events.pop(0)
                if kind == "grasp":
                    gripper_target = grip_closed
                    eq = w.welds.get((step.object, step.link))
                    if eq is not None:
                        engage_weld(w, eq)
                    if self.scenario.object(step.object).movable:
                        w.set_contacts(step.object, False)
                        carried = step.object
                else:
                    for eq in w.welds.values():
                        release_weld(w, eq)
                    gripper_target = q0[9]
                    if carried is not None:
                        w.set_contacts(carried, True)
                        carried = None
                    if step.action == "insert" and step.object in w.socket_welds:
                        self.capture = self._socket_capture(step)
                        if self.capture.captured:
                            engage_weld_at(
                                w, w.socket_welds[step.object], self.capture.relative_pose
                            )
            if tick % remote == 0:
                ref, q_r, qd_r, qdd_r, ref_q = self.reference.flight(t)
                p = d.xpos[self.base] + rng.normal(0, cfg.mocap_position_noise_m, 3)
                R_true = d.xmat[self.base].reshape(3, 3)
                dR = _small_rotation(rng.normal(0, cfg.mocap_attitude_noise_rad, 3))
                R = R_true @ dR
                v = d.qvel[self.free_qvel : self.free_qvel + 3] + rng.normal(
                    0, cfg.mocap_velocity_noise_m_s, 3
                )
                om = d.qvel[self.free_qvel + 3 : self.free_qvel + 6] + rng.normal(
                    0, cfg.mocap_rate_noise_rad_s, 3
                )
                q_M = np.concatenate([d.qpos[self.arm_qpos], [gripper_target]])
                u = flight.update(ref, p, v, R, om, q_M, dt_remote)
                res = allocator.allocate(u, dt_remote)
                cmd = res.command
                thrust = cmd.thrust + rng.normal(0, cfg.command_noise_n, 4)
                angles = np.column_stack([cmd.alpha, cmd.beta]) + rng.normal(
                    0, cfg.command_angle_noise_rad, (4, 2)
                )
                downlink.send(tick, (thrust, angles, q_r, qd_r, qdd_r))
                # log the true state
                q_true = np.concatenate(
                    [
                        d.xpos[self.base],
                        matrix_to_xyz_intrinsic(R_true),
                        d.qpos[self.arm_qpos],
                        [d.joint("gripper").qpos[0]],
                    ]
                )
                rows["t"].append(t)
                rows["reference"].append(ref_q)
                rows["state"].append(q_true)
                rows["position_error"].append(float(np.linalg.norm(ref.p - d.xpos[self.base])))
                E = ref.R.T @ R_true
                rows["attitude_error"].append(
                    float(np.arccos(np.clip((np.trace(E) - 1) / 2, -1.0, 1.0)))
                )
                rows["thrust_cmd"].append(cmd.thrust.copy())
                rows["alpha_cmd"].append(cmd.alpha.copy())
                rows["beta_cmd"].append(cmd.beta.copy())
                rows["alpha"].append(d.qpos[self.gimbal_qpos[:, 0]].copy())
                rows["beta"].append(d.qpos[self.gimbal_qpos[:, 1]].copy())
                rows["rotor_thrust"].append(d.actuator_force[self.rotor_ids.ravel()].copy())
                rows["rotor_saturated"].append(clipped.ravel().copy())
                rows["segment"].append(self.reference.segments.index(self.reference.segment_at(t)))
                if rows["position_error"][-1] > 0.5 or not np.all(np.isfinite(d.qpos)):
                    stable = False
                    break
                if tick % (cfg.physics_hz // FRAME_HZ) == 0:
                    frames.append((t, d.qpos.copy()))
                if progress is not None and t >= next_report:
                    progress(f"simulating: {t:5.1f} / {self.reference.duration:.1f} s")
                    next_report += 5.0
            thrust_cmd, angle_cmd, q_r, qd_r, qdd_r = downlink.receive(tick)
            if tick % onboard == 0:
                angles = d.qpos[self.gimbal_qpos] + rng.normal(0, cfg.imu_angle_noise_rad, (4, 2))
                rates = d.qvel[self.gimbal_qvel] + rng.normal(0, cfg.imu_rate_noise_rad_s, (4, 2))
                rotor_cmd, clipped = gimbals.update(
                    thrust_cmd, angle_cmd, angles, rates, dt_onboard
                )
                d.ctrl[self.rotor_ids.ravel()] = rotor_cmd.ravel()
                clip_sum += np.count_nonzero(clipped) / clipped.size
                clip_count += 1
            if tick % arm_every == 0:
                qa = d.qpos[self.arm_qpos] + rng.normal(0, cfg.joint_noise_rad, 3)
                qda = d.qvel[self.arm_qvel]
                R_est = d.xmat[self.base].reshape(3, 3)
                tau = arm.update(
                    q_r,
                    qd_r,
                    qdd_r,
                    np.concatenate([qa, grip_qpos]),
                    np.concatenate([qda, grip_qvel]),
                    R_est,
                    dt_arm,
                )
                d.ctrl[self.arm_act] = tau
                d.ctrl[self.grip_act] = gripper_target
            mujoco.mj_step(m, d, stride)
        wall = time.perf_counter() - t_wall
        sat = clip_sum / clip_count if clip_count else 0.0
        log = SimLog(**{k: np.asarray(v) for k, v in rows.items()})
        duration = float(log.t[-1]) if len(log.t) else 0.0
        ends = tuple(s.t0 + s.duration + s.hold for s in self.reference.segments)
        steps = tuple(s.step for s in self.reference.segments)
        return SimResult(
            log,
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


def _small_rotation(v: np.ndarray) -> np.ndarray:
    """exp([v]x) for a small rotation vector."""
    R = np.zeros(9)
    quat = np.zeros(4)
    mujoco.mju_axisAngle2Quat(quat, v / max(np.linalg.norm(v), 1e-12), float(np.linalg.norm(v)))
    mujoco.mju_quat2Mat(R, quat)
    return R.reshape(3, 3)


def object_pose(world: World, scenario: Scenario, name: str) -> tuple[np.ndarray, np.ndarray]:
    """World position and rotation of an object's root body in the simulation."""
    obj = scenario.object(name)
    b = world.body(object_link(obj.name, obj.tree.root))
    return world.data.xpos[b].copy(), world.data.xmat[b].reshape(3, 3).copy()
