"""The closed loop (Fig. 3) at the paper's rates, with delay, noise and saturation.

Per physics tick (``physics_hz``): MuJoCo steps. Every ``mocap_hz`` tick the motion capture
samples the body's pose and twist (noisy); every ``remote_hz`` tick the remote PC takes the
latest sample, runs feedback linearization and the allocation, and sends the
generator commands and the arm reference, which arrive ``delay_s`` later. Every ``onboard_hz``
tick each quadcopter turns its gimbal (PID on noisy angle estimates) and mixes its rotor
thrusts (clipped at 0..t_max; the motors then lag). Every ``arm_hz`` tick the arm controller
applies computed torque. The plan's gripper events engage or release the welds.

The simulator takes a :class:`~uamkit.plan.Plan` and a world description
(:class:`~uamkit.models.scene.SceneSpec`); it returns a result object and never plots.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, cast

import mujoco
import numpy as np
import pinocchio as pin

from uamkit.control.allocation.base import yaw_rotations
from uamkit.control.arm import ArmController
from uamkit.control.onboard import GimbalControllers
from uamkit.models.mjcf import rotor_actuator_name
from uamkit.models.platform import VIRTUAL_BASE_JOINTS, PlatformModel, gimbal_joint_names
from uamkit.models.scene import SceneSpec
from uamkit.plan import GripperEvent, Plan
from uamkit.planning.problem import TrajOptProblem
from uamkit.records import compiled, pack
from uamkit.sim.config import SimConfig
from uamkit.sim.core import Commands, ControlCore, Measurement
from uamkit.sim.disturbances import RealizedMismatch, realize_mismatch
from uamkit.sim.environment import Environment
from uamkit.sim.events import CAPTURE_RADIUS_M, Gripper, SocketCapture
from uamkit.sim.kernels import (
    LOOP_STEP,
    ArmState,
    LoopIndex,
    MjArrays,
    OnboardState,
    arm_apply,
    arm_measure,
    low_level_step,
    mocap_sample,
    noisy_command,
    onboard_step,
)
from uamkit.sim.log import LogBuffer, LogSources, SimLog
from uamkit.sim.noise import Delay, Noise
from uamkit.sim.reference import Reference, base_rotation
from uamkit.sim.replanning import Replanner
from uamkit.sim.world import SimWorld, build_world

Progress = Callable[[str], None]
# the kernels as compiled, called without numba's dispatch (uamkit.records.compiled): the loop
# calls them thousands of times a simulated second with its own bundles, of the right types
_ONBOARD, _ARM, _LOW_LEVEL, _APPLY, _MOCAP, _NOISY = map(
    compiled, (onboard_step, arm_measure, low_level_step, arm_apply, mocap_sample, noisy_command)
)
FRAME_HZ = 10  # world snapshots kept for keyframes and the animation
NB = len(VIRTUAL_BASE_JOINTS)  # the robot's planning joints: the virtual base, then q_M
STREAM_MISMATCH, STREAM_WIND, STREAM_DROPOUT, STREAM_JITTER = 1, 2, 3, 4
ArmReference = tuple[np.ndarray, np.ndarray, np.ndarray]  # q, qd, qdd of q_M


@dataclass(frozen=True, eq=False)
class SimResult:
    """Outcome of one closed-loop run."""

    log: SimLog
    duration_s: float
    wall_time_s: float
    segments: tuple[str, ...]
    final_qpos: np.ndarray
    world: SimWorld
    stable: bool
    saturation_fraction: float = 0.0  # share of rotor commands clipped at 0 or t_max
    frames: tuple[tuple[float, np.ndarray], ...] = ()  # (t, qpos) at FRAME_HZ, for pictures
    segment_ends: tuple[float, ...] = ()  # when each segment's motion and hold ended (s)
    segment_steps: tuple[int, ...] = ()  # the plan step each segment belongs to
    socket_capture: SocketCapture | None = None  # the bulb against its socket when let go
    spec: SceneSpec = field(default_factory=SceneSpec)  # what the world was built from
    # with run(record_inputs=True): every physics stride's actuator inputs and the gripper
    # events by stride, to replay the physics without control (see physics_only)
    inputs: RecordedInputs | None = None
    # the disturbances as realized: the plant's drawn mismatch, motion-capture frames lost
    realized: dict = field(default_factory=dict)
    allocator_us_per_call: float = 0.0  # the run's mean wall time per allocation
    # the world's state (MuJoCo qpos) at every log row, for the flown clearance
    qpos: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    replanning: dict = field(default_factory=dict)  # what replanning in flight did

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall-clock second."""
        return self.duration_s / max(self.wall_time_s, 1e-9)


def _set_robot_state(world: SimWorld, platform: PlatformModel, q: np.ndarray) -> None:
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
    d.joint("gripper_right").qpos = q[-1]


@dataclass(frozen=True, eq=False)
class RecordedInputs:
    """What drove the physics of a run: each stride's actuator inputs, and which gripper
    events came before which stride."""

    stride: int  # physics ticks per stride
    ctrl: np.ndarray  # (K, nu)
    events: tuple[tuple[int, GripperEvent], ...]  # (stride index, event)


@dataclass(frozen=True)
class _Handles:
    """Where the loop reads and writes in MuJoCo's arrays."""

    base: int  # the body frame's body
    free_v: int  # the free joint's first velocity
    rotor_ctrl: slice | np.ndarray  # (16,) rotor actuators
    gimbal_q: slice | np.ndarray  # (8,) alpha, beta per generator
    gimbal_v: slice | np.ndarray
    arm_q: slice | np.ndarray  # arm joints then the gripper
    arm_v: slice | np.ndarray
    arm_ctrl: slice | np.ndarray
    grip_act: int
    n_arm: int
    # the same places as index arrays, for the compiled low-level step
    gimbal_q_idx: np.ndarray
    gimbal_v_idx: np.ndarray
    rotor_idx: np.ndarray
    arm_q_idx: np.ndarray
    arm_v_idx: np.ndarray
    arm_ctrl_idx: np.ndarray

    @classmethod
    def of(cls, m: mujoco.MjModel, platform: PlatformModel) -> _Handles:
        rotors = [m.actuator(rotor_actuator_name(i, k)).id for i in range(4) for k in range(4)]
        gimbals = [m.joint(n) for i in range(4) for n in gimbal_joint_names(i)]
        arm = [m.joint(n) for n in (*platform.arm_joint_names[:3], "gripper")]
        gq = np.array([j.qposadr[0] for j in gimbals], dtype=np.int64)
        gv = np.array([j.dofadr[0] for j in gimbals], dtype=np.int64)
        aq = np.array([j.qposadr[0] for j in arm], dtype=np.int64)
        av = np.array([j.dofadr[0] for j in arm], dtype=np.int64)
        ac = np.array([m.actuator(n).id for n in platform.arm_joint_names[:3]], dtype=np.int64)
        return cls(
            base=mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "base_link"),
            free_v=int(m.joint("base_link_free").dofadr[0]),
            rotor_ctrl=_span(np.array(rotors)),
            gimbal_q=_span(gq),
            gimbal_v=_span(gv),
            arm_q=_span(aq),
            arm_v=_span(av),
            arm_ctrl=_span(ac),
            grip_act=m.actuator("gripper").id,
            n_arm=len(arm) - 1,
            gimbal_q_idx=gq,
            gimbal_v_idx=gv,
            rotor_idx=np.array(rotors, dtype=np.int64),
            arm_q_idx=aq,
            arm_v_idx=av,
            arm_ctrl_idx=ac,
        )


class Plant:
    """The simulated platform in its world, as its drivers see it: the MuJoCo world at the
    plan's start (hovering), where the platform's parts sit in MuJoCo's arrays (``h``), the
    world's effects (``env``: downwash, wind, faults), the gripper's welds (``gripper``) and the
    stand-ins of the platform's own loops, the quadcopters' gimbal PID and mixing
    (``gimbals``) and the arm's computed torque (``arm``), with each generator's yaw on the
    frame (``Rz``). The simulator's loop (:class:`Simulator`) steps those loops through the
    compiled kernels (:meth:`onboard`, :meth:`arm_step`, :meth:`low_level`); the real-time
    twin (``uamkit.rig.twin``) through their Python methods. The remote PC's side is
    :class:`~uamkit.sim.core.ControlCore`."""

    def __init__(self, sim: Simulator):
        w, params, cfg = sim.world, sim.platform.params, sim.config
        self.world, self.m, self.d = w, w.model, w.data
        self.h = h = _Handles.of(w.model, sim.platform)
        self.q0 = sim.reference.joints(0.0)[0]
        _set_robot_state(w, sim.platform, self.q0)
        self.d.act[:] = 0.0
        self.d.act[h.rotor_ctrl] = params.total_mass_kg * params.gravity_m_s2 / 16.0  # hover
        mujoco.mj_forward(self.m, self.d)
        self.gimbals = GimbalControllers(params)
        self.arm = ArmController(sim.platform)
        self.Rz = yaw_rotations(params)
        self.env = Environment(
            w, params, sim.plant, cfg, sim.reference.duration, sim.stream(STREAM_WIND)
        )
        self.gripper = Gripper(w, sim.spec, sim.plan)
        # the compiled low-level steps' bundles (uamkit.sim.kernels), made once
        d, g, arm = self.d, self.gimbals, self.arm
        self.mj = MjArrays(d.qpos, d.qvel, d.ctrl, d.xmat)
        self.idx = LoopIndex(h.gimbal_q_idx, h.gimbal_v_idx, h.rotor_idx, h.arm_q_idx, h.arm_v_idx)
        self.onboard_state = OnboardState(
            g.integral,
            g.mixer.M_inv,
            np.zeros((4, 4)),
            np.zeros((4, 4), dtype=bool),
            np.zeros((4, 2)),
            np.zeros((4, 2)),
        )
        self.clipped = self.onboard_state.clipped  # which rotor commands were clipped
        n_arm = h.n_arm + 1  # the joints and the gripper
        self.arm_state = ArmState(
            arm.integral, np.zeros(n_arm), np.zeros(n_arm), np.zeros(n_arm), np.zeros(3)
        )
        self.loop_step = pack(
            LOOP_STEP,
            dt_onboard=cfg.ticks(cfg.onboard_hz) / cfg.physics_hz,
            dt_arm=cfg.ticks(cfg.arm_hz) / cfg.physics_hz,
            gravity=params.gravity_m_s2,
            base=h.base,
        )
        self._apply = (arm.effort, d.ctrl, h.arm_ctrl_idx, h.grip_act)
        self.clip_sum, self.clip_count = 0, 0

    def take(self, event: GripperEvent) -> pin.Inertia | None:
        """The gripper takes ``event`` at the welds; the arm's model carries what it then
        holds, which is returned (None: nothing), and its integral is held while what it holds
        is anchored to the world (:meth:`~uamkit.control.arm.ArmController.set_anchored`)."""
        self.gripper.apply(event)
        payload = self.gripper.payload()
        self.arm.set_payload(payload)
        self.arm.set_anchored(self.gripper.anchored)
        return payload

    def onboard(self, thrust: np.ndarray, angles: np.ndarray, noise: np.ndarray) -> None:
        """Each quadcopter toward its commanded ``thrust`` and gimbal ``angles``: gimbal PID on
        estimates with ``noise``, mixing, rotor thrusts clipped."""
        self.clip_sum += _ONBOARD(
            self.mj,
            self.idx,
            noise,
            thrust,
            angles,
            self.onboard_state,
            self.gimbals.step,
            self.loop_step,
        )
        self.clip_count += 1

    def arm_step(self, ref: ArmReference, noise: np.ndarray, gripper_m: float) -> None:
        """The arm's computed torque toward ``ref`` (q, qd, qdd) on encoders with ``noise``;
        the gripper servo sent to ``gripper_m``."""
        a = self.arm_state
        _ARM(self.mj, self.idx, noise, ref, a, self.arm.kernel_gains, self.loop_step)
        tau = self.arm.dynamics.inverse_dynamics_into(a.q, a.qd, a.qdd, a.gravity)  # eq. (15)
        _APPLY(tau, *self._apply, gripper_m)

    def low_level(
        self,
        thrust: np.ndarray,
        angles: np.ndarray,
        ref: ArmReference,
        noise: tuple[np.ndarray, np.ndarray],
        gripper_m: float,
    ) -> None:
        """:meth:`onboard` and :meth:`arm_step` together (the same maths in fewer calls), for
        the strides where both loops run; ``noise`` is the onboard's and the arm's."""
        a = self.arm_state
        self.clip_sum += _LOW_LEVEL(
            self.mj,
            self.idx,
            noise[0],
            noise[1],
            thrust,
            angles,
            ref,
            self.onboard_state,
            self.gimbals.step,
            a,
            self.arm.kernel_gains,
            self.loop_step,
        )
        self.clip_count += 1
        tau = self.arm.dynamics.inverse_dynamics_into(a.q, a.qd, a.qdd, a.gravity)  # eq. (15)
        _APPLY(tau, *self._apply, gripper_m)

    @property
    def saturation_fraction(self) -> float:
        """The share of rotor commands clipped at 0 or t_max so far."""
        if not self.clip_count:
            return 0.0
        return self.clip_sum / (self.clip_count * self.clipped.size)


class _Links:
    """The links between the remote PC and the plant: the motion capture (noisy; a frame lost
    in a dropout leaves the remote PC predicting the position from the last sample at its
    velocity) and the downlink of the commands (noisy, delayed, jittered)."""

    def __init__(self, sim: Simulator, initial: tuple[Any, ...], stride: int):
        cfg = sim.config
        self.noise = Noise(sim.rng, cfg)
        self.faults, self.dt_mocap = cfg.faults, cfg.ticks(cfg.mocap_hz) / cfg.physics_hz
        self.dropout_rng = sim.stream(STREAM_DROPOUT)
        self.dropout_left, self.frames_lost = 0, 0
        self.sample: tuple[np.ndarray, ...] = ()  # the latest: p, R, v, w
        self.predicted = False  # the latest is a prediction (its frame lost)
        self.downlink = Delay(
            cfg.delay_ticks,
            initial,
            jitter=round(cfg.faults.delay_jitter_s * cfg.physics_hz),
            step=stride,
            rng=sim.stream(STREAM_JITTER),
        )

    def capture(self, d: mujoco.MjData, h: _Handles) -> None:
        """A motion-capture frame of the body's pose and twist (or its prediction, lost)."""
        n = self.noise.mocap()
        rate = self.faults.mocap_dropout_rate
        if self.sample and rate > 0:
            if self.dropout_left == 0 and self.dropout_rng.random() < rate:
                self.dropout_left = int(
                    self.dropout_rng.geometric(1.0 / self.faults.mocap_dropout_frames)
                )
            if self.dropout_left > 0:
                self.dropout_left -= 1
                self.frames_lost += 1
                p, R, v, om = self.sample
                self.sample = (p + v * self.dt_mocap, R, v, om)
                self.predicted = True
                return
        self.sample = _MOCAP(d.xpos, d.xmat, d.qvel, h.base, h.free_v, n)
        self.predicted = False

    def measurement(self, q_arm: np.ndarray, gripper_m: float | None = None) -> Measurement:
        """The latest sample with the arm's joints ``q_arm``, as the remote PC takes it."""
        p, R, v, om = self.sample
        return Measurement(p, R, v, om, q_arm, gripper_m, fresh=not self.predicted)

    def send(self, tick: int, c: Commands) -> None:
        """The commands onto the downlink at ``tick``, with the link's noise."""
        cmd = c.allocation.command
        thrust, angles = _NOISY(cmd.thrust, cmd.alpha, cmd.beta, self.noise.command())
        self.downlink.send(tick, (thrust, angles, (c.arm_q, c.arm_qd, c.arm_qdd)))


class _Recorder:
    """What a run keeps: the log at every remote-PC tick (with the world's state), snapshots at
    :data:`FRAME_HZ` for pictures and, on request, every stride's actuator inputs."""

    def __init__(self, sim: Simulator, plant: Plant, rows: int, n_q: int, inputs: bool):
        h, m = plant.h, plant.m
        sources = LogSources(h.base, h.arm_q_idx, h.gimbal_q_idx, h.rotor_idx, m.actuator_gear)
        self.log = LogBuffer(rows, n_q, sources)
        self.qpos = np.empty((rows, m.nq))  # the world at every log row
        self.frames: list[tuple[float, np.ndarray]] = []
        self.frame_every = sim.config.physics_hz // FRAME_HZ
        self.inputs: list[np.ndarray] | None = [] if inputs else None
        self.events: list[tuple[int, GripperEvent]] = []

    def recorded(self, stride: int) -> RecordedInputs | None:
        if self.inputs is None:
            return None
        ctrl = np.array(self.inputs).reshape(len(self.inputs), -1)
        return RecordedInputs(stride, ctrl, tuple(self.events))


class _Run:
    """One run: the plant, the remote PC's controllers (:class:`~uamkit.sim.core.ControlCore`),
    the links between them and what is recorded, on the loops' clocks."""

    def __init__(self, sim: Simulator, record_inputs: bool = False):
        cfg = sim.config
        self.sim, self.cfg = sim, cfg
        self.plant = plant = Plant(sim)
        self.every = {
            hz: cfg.ticks(getattr(cfg, hz))
            for hz in ("remote_hz", "onboard_hz", "arm_hz", "mocap_hz")
        }
        self.n_ticks = int(np.ceil(sim.reference.duration * cfg.physics_hz)) + 1
        # the reference at every remote-PC tick, sampled at once
        remote = self.every["remote_hz"]
        refs = sim.reference.sample(np.arange(0, self.n_ticks, remote) / cfg.physics_hz)
        # the remote PC's controllers, as the real-time remote PC has them
        replanner = None
        if cfg.replan_hz > 0 and sim.problems is not None:
            names = sim.plan.robot_joints
            replanner = Replanner(sim.reference, sim.problems, cfg, names)
        self.core = ControlCore(
            sim.platform,
            sim.reference,
            refs,
            remote / cfg.physics_hz,
            cfg.allocator,
            cfg.grasp_compensation,
            replanner,
        )
        # physics runs in strides between the loops' updates (and the commands' arrivals),
        # which all fall on multiples of the stride; the gripper events land within one stride
        self.stride = math.gcd(*self.every.values(), cfg.delay_ticks)
        hover = self.core.allocator.previous
        q0 = plant.q0[NB:]
        initial = (hover.thrust.copy(), np.zeros((4, 2)), (q0, np.zeros(4), np.zeros(4)))
        self.links = _Links(sim, initial, self.stride)
        self.rec = _Recorder(sim, plant, len(refs), refs.q.shape[1], record_inputs)
        self.stable = True

    def gripper_events(self, t: float) -> None:
        """The gripper events due by ``t``, taken at the welds, the controllers told; what the
        platform measures as the gripper closes is its pose and its encoders."""
        measured = None
        if self.links.sample:
            a = self.plant.arm_state.q
            measured = self.links.measurement(a[:-1], float(a[-1]))
        self.core.gripper_events(t, measured, self._take)

    def _take(self, event: GripperEvent) -> pin.Inertia | None:
        if self.rec.inputs is not None:
            self.rec.events.append((len(self.rec.inputs), event))
        return self.plant.take(event)

    def remote(self, tick: int, t: float) -> bool:
        """The remote PC on the latest motion-capture sample: control, allocation, the command
        sent; the true state logged. False when the flight has become unstable."""
        plant, rec = self.plant, self.rec
        d, h = plant.d, plant.h
        c = self.core.step(self.links.measurement(d.qpos[h.arm_q][: h.n_arm]), t)
        self.links.send(tick, c)
        k = cast(int, c.row)  # the plan's reference: a row
        env = plant.env
        cmd = c.allocation.command
        pos_err = rec.log.record(
            k, t, self.core.refs, d, cmd, plant.clipped, env.loss, env.wind_now
        )
        rec.qpos[k] = d.qpos
        if pos_err > self.cfg.stop_error_m or not math.isfinite(d.qpos.sum()):
            return False
        if tick % rec.frame_every == 0:
            rec.frames.append((t, d.qpos.copy()))
        return True

    def result(self, wall: float) -> SimResult:
        sim, segs, rec, plant = self.sim, self.sim.reference.segments, self.rec, self.plant
        log = rec.log.finish()
        return SimResult(
            log=log,
            duration_s=float(log.t[-1]) if len(log.t) else 0.0,
            wall_time_s=wall,
            segments=tuple(s.name for s in segs),
            final_qpos=plant.d.qpos.copy(),
            world=sim.world,
            stable=self.stable,
            saturation_fraction=plant.saturation_fraction,
            frames=tuple(rec.frames),
            segment_ends=tuple(s.t0 + s.duration + s.hold for s in segs),
            segment_steps=tuple(s.step for s in segs),
            socket_capture=plant.gripper.capture,
            spec=sim.spec,
            inputs=rec.recorded(self.stride),
            realized={"mismatch": sim.plant.drawn, "mocap_frames_lost": self.links.frames_lost},
            allocator_us_per_call=self.core.allocation_us_per_call,
            qpos=rec.qpos[: len(log.t)].copy(),
            replanning=self._replanning(),
        )

    def _replanning(self) -> dict[str, Any]:
        """What the replanner did, or why it was off."""
        replanner = self.core.replanner
        if replanner is not None:
            return {"on": True, **replanner.stats.as_dict()}
        if self.cfg.replan_hz > 0:
            return {"on": False, "why": "no planning problems (a saved plan is flown as made)"}
        return {"on": False}


class Simulator:
    """One closed-loop run of a plan in the world it was planned for."""

    def __init__(
        self,
        platform: PlatformModel,
        world: SceneSpec,
        plan: Plan,
        config: SimConfig | None = None,
        floor: bool = False,
        problems: Sequence[TrajOptProblem | None] | None = None,
    ):
        self.platform = platform
        # each segment's planning problem, for replanning in flight (None: none known)
        self.problems = problems
        self.spec = world
        self.plan = plan
        self.config = config or SimConfig()
        self.rng = np.random.default_rng(self.config.seed)
        # the plant: the nominal parameters with the mismatch drawn (the controller keeps these)
        self.plant: RealizedMismatch = realize_mismatch(
            platform.params, self.config.mismatch, self.stream(STREAM_MISMATCH)
        )
        self.world: SimWorld = build_world(
            self.plant.params, world, plan, self.config.physics_hz, floor=floor
        )
        self.reference = Reference(plan, self.config.hold_s)

    def start(self) -> Plant:
        """The plant at the plan's start, for a driver of its own, such as the real-time twin
        (``uamkit.rig.twin``); :meth:`run` drives one itself, with the remote PC's controllers."""
        return Plant(self)

    def stream(self, k: int) -> np.random.Generator:
        """The run's random stream ``k`` (the noise uses ``rng``; each disturbance its own,
        so that turning one on leaves the others' draws as they were)."""
        return np.random.default_rng([self.config.seed, k])

    def run(self, progress: Progress | None = None, record_inputs: bool = False) -> SimResult:
        """Simulate the whole plan (``record_inputs``: keep every stride's actuator inputs in
        the result, for :func:`physics_only`)."""
        run, cfg = _Run(self, record_inputs), self.config
        mocap_every, remote_every = run.every["mocap_hz"], run.every["remote_hz"]
        onboard_every, arm_every = run.every["onboard_hz"], run.every["arm_hz"]
        plant, noise = run.plant, run.links.noise
        m, d, h = plant.m, plant.d, plant.h
        # the loop's names bound once (it runs thousands of strides a simulated second)
        stride, hz, gripper, recorded = run.stride, cfg.physics_hz, run.core.gripper, run.rec.inputs
        receive, step, low_level = run.links.downlink.receive, mujoco.mj_step, plant.low_level
        next_report, t_wall = 0.0, time.perf_counter()
        for tick in range(0, run.n_ticks, stride):
            t = tick / hz
            if t >= gripper.next_t:
                run.gripper_events(t)
            if tick % mocap_every == 0:
                run.links.capture(d, h)
            if tick % remote_every == 0:
                plant.env.update(d, t)
                if not run.remote(tick, t):
                    run.stable = False
                    break
                if progress is not None and t >= next_report:
                    progress(f"simulating: {t:5.1f} / {self.reference.duration:.1f} s")
                    next_report += 5.0
            thrust, angles, ref = receive(tick)
            onboard, arm = tick % onboard_every == 0, tick % arm_every == 0
            if onboard and arm:
                low_level(thrust, angles, ref, (noise.onboard(), noise.arm()), gripper.target)
            elif onboard:
                plant.onboard(thrust, angles, noise.onboard())
            elif arm:
                plant.arm_step(ref, noise.arm(), gripper.target)
            if recorded is not None:
                recorded.append(d.ctrl.copy())
            step(m, d, stride)
        return run.result(time.perf_counter() - t_wall)


def physics_only(sim: Simulator, inputs: RecordedInputs) -> tuple[float, np.ndarray]:
    """The same world stepped over the same strides with a run's recorded actuator inputs and
    gripper events, no control (the world's effects, downwash and wind, are physics and stay):
    (wall time in s, the final qpos). MuJoCo is deterministic, so this replays the run's physics
    exactly (a test checks the final state)."""
    plant = Plant(sim)  # the same initial state and the same world
    m, d, env, gripper = plant.m, plant.d, plant.env, plant.gripper
    remote_every, hz = sim.config.ticks(sim.config.remote_hz), sim.config.physics_hz
    events = list(inputs.events)
    ctrl, stride = inputs.ctrl, inputs.stride
    t0 = time.perf_counter()
    for k in range(len(ctrl)):
        while events and events[0][0] == k:
            gripper.apply(events.pop(0)[1])
        tick = k * stride
        if tick % remote_every == 0:
            env.update(d, tick / hz)
        d.ctrl[:] = ctrl[k]
        mujoco.mj_step(m, d, stride)
    return time.perf_counter() - t0, d.qpos.copy()


def _span(idx: np.ndarray) -> slice | np.ndarray:
    """A slice for consecutive indices (a cheap view), else the index array."""
    idx = np.asarray(idx, dtype=int)
    if len(idx) and np.array_equal(idx, np.arange(idx[0], idx[0] + len(idx))):
        return slice(int(idx[0]), int(idx[0]) + len(idx))
    return idx


__all__ = ["CAPTURE_RADIUS_M", "SimLog", "SimResult", "Simulator", "SocketCapture", "physics_only"]
