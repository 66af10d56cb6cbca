"""Simulation settings (Table I defaults). Rates are integers in Hz; each control rate must
divide the physics rate and the delay must be a whole number of physics ticks. The world's
disturbances are nested tables (``uamkit.sim.disturbances``); :meth:`SimConfig.preset` gives the
disturbance presets."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from uamkit.control.allocation import ALLOCATORS
from uamkit.errors import ParameterError
from uamkit.sim.disturbances import PRESETS, Faults, Interaction, Mismatch, Wind
from uamkit.sim.reference import HOLD_S
from uamkit.typed_config import check_settings, setting

ALLOCATOR_NAMES = tuple(ALLOCATORS)  # the allocators by name, as registered
RATES, NOISE, LOOP = "rates and delay", "noise (standard deviations)", "the loop"
REPLAN = "replanning in flight (uamkit.sim.replanning)"


@dataclass(frozen=True, kw_only=True)
class ReplanSettings:
    """Replanning in flight (:mod:`uamkit.sim.replanning`): the simulator's ``[sim]`` and a rig
    file's top level have these settings, declared once here."""

    replan_hz: float = setting(
        0.0,
        "replan the rest of the segment being flown this often (0: never; needs the plan's "
        "planning problems: `uamkit run` has them, `uamkit fly` plans the scenario again for them)",
        unit="Hz",
        low=0,
        high=50,
        group=REPLAN,
    )
    replan_latency_s: float = setting(
        0.1,
        "a replan begun at t is flown from t plus this (its latency)",
        unit="s",
        low=0.01,
        high=1.0,
        group=REPLAN,
    )
    replan_blend_s: float = setting(
        0.3,
        "the reference flown hands over to a replanned one over this",
        unit="s",
        low=0.02,
        high=0.5,
        high_open=True,
        group=REPLAN,
    )
    replan_error_m: float = setting(
        0.0,
        "a tracking error beyond this replans at once (0: on the period only)",
        unit="m",
        low=0,
        group=REPLAN,
    )
    replan_clearance_m: float = setting(
        0.0,
        "a platform measured more than this inside the clearance its plan keeps (its estimated "
        "configuration against the scene as planned) replans at once, as the period would "
        "(0: off; not in a rig: its replans are solved beside the loop)",
        unit="m",
        low=0,
        group=REPLAN,
    )
    replan_articulations: bool = setting(
        False,
        "replan a segment that moves an articulated object too, on its chain (off: measured, it "
        "cost the drawer's fingers clearance on its front; see the benchmarks)",
        group=REPLAN,
    )
    replan_margin_gain: float = setting(
        0.0,
        "a replan's clearance margin: the plan's and this times the largest tracking error of "
        "the last second (no more than where the reference is then; 0: the plan's: measured, "
        "1 made carries deep in a cabinet unstable, see the campaigns)",
        low=0,
        high=10,
        group=REPLAN,
    )


@dataclass(frozen=True)
class SimConfig(ReplanSettings):
    """Rates (Hz), delay (s), noise (standard deviations, SI units), seed and allocator."""

    physics_hz: int = setting(1000, "MuJoCo's rate", unit="Hz", low=1, group=RATES)
    remote_hz: int = setting(
        100, "the remote PC's control rate (Table I)", unit="Hz", low=1, group=RATES
    )
    onboard_hz: int = setting(
        500, "the quadcopters' control rate (Table I)", unit="Hz", low=1, group=RATES
    )
    arm_hz: int = setting(
        500, "the manipulator's control rate (Table I)", unit="Hz", low=1, group=RATES
    )
    mocap_hz: int = setting(100, "motion capture (Sec. VII)", unit="Hz", low=1, group=RATES)
    delay_s: float = setting(
        0.02,
        "the communication delay, a whole number of physics ticks (Table I)",
        unit="s",
        low=0,
        group=RATES,
        flag="--delay",
    )
    mocap_position_noise_m: float = setting(
        0.0005, "motion capture: position", unit="m", low=0, group=NOISE
    )
    mocap_attitude_noise_rad: float = setting(
        0.002, "motion capture: attitude", unit="rad", low=0, group=NOISE
    )
    mocap_velocity_noise_m_s: float = setting(
        0.01, "motion capture: velocity", unit="m/s", low=0, group=NOISE
    )
    mocap_rate_noise_rad_s: float = setting(
        0.02, "motion capture: body rates", unit="rad/s", low=0, group=NOISE
    )
    imu_angle_noise_rad: float = setting(
        0.003, "the onboard estimate of the gimbal angles", unit="rad", low=0, group=NOISE
    )
    imu_rate_noise_rad_s: float = setting(
        0.02, "the onboard estimate of the gimbal rates", unit="rad/s", low=0, group=NOISE
    )
    command_noise_n: float = setting(
        0.01, "communication: the thrust commands", unit="N", low=0, group=NOISE
    )
    command_angle_noise_rad: float = setting(
        0.001, "communication: the gimbal angle commands", unit="rad", low=0, group=NOISE
    )
    joint_noise_rad: float = setting(0.0005, "the arm's encoders", unit="rad", low=0, group=NOISE)
    allocator: str = setting(
        "downwash",
        "the control allocation (the downwash-aware one flies best: docs, benchmarks)",
        choices=ALLOCATOR_NAMES,
        group=LOOP,
    )
    hold_s: float = setting(
        HOLD_S,
        "the pause at the end of each segment (the gripper closing or opening)",
        unit="s",
        low=0,
        group=LOOP,
    )
    stop_error_m: float = setting(
        0.5,
        "the run stops as unstable once the position error exceeds this",
        unit="m",
        low=0,
        low_open=True,
        group=LOOP,
    )
    grasp_compensation: bool = setting(
        True,
        "carry the offset measured as the gripper closes with the grasp (uamkit.control.grasp)",
        group=LOOP,
    )
    seed: int = setting(0, "the noise's and the disturbances' random streams", group=LOOP)
    interaction: Interaction = field(default_factory=Interaction)
    mismatch: Mismatch = field(default_factory=Mismatch)
    wind: Wind = field(default_factory=Wind)
    faults: Faults = field(default_factory=Faults)

    @classmethod
    def preset(cls, name: str, **overrides: Any) -> SimConfig:
        """The disturbance preset ``name`` (``uamkit.sim.disturbances.PRESETS``) with ``overrides``."""
        if name not in PRESETS:
            raise ParameterError("preset", name, f"one of {', '.join(PRESETS)}")
        return cls(**{**PRESETS[name], **overrides})

    def as_dict(self) -> dict[str, Any]:
        """Every setting, the nested tables as dictionaries (the summary's ``config``)."""
        return dataclasses.asdict(self)

    def __post_init__(self) -> None:
        check_settings(self)
        for name in ("remote_hz", "onboard_hz", "arm_hz", "mocap_hz"):
            v = getattr(self, name)
            if self.physics_hz % v:
                raise ParameterError(
                    name,
                    v,
                    f"a rate that divides physics_hz = {self.physics_hz} "
                    f"({self.physics_hz} / {v} is not a whole number of ticks)",
                )
        ticks = self.delay_s * self.physics_hz
        if abs(ticks - round(ticks)) > 1e-9:
            raise ParameterError(
                "delay_s",
                self.delay_s,
                f"a whole number of physics ticks (1 / {self.physics_hz} s); "
                f"{self.delay_s} s is {ticks:g} ticks",
            )

    def ticks(self, hz: int) -> int:
        """Physics ticks per period of a loop running at ``hz``."""
        return self.physics_hz // hz

    @property
    def delay_ticks(self) -> int:
        """The communication delay in physics ticks."""
        return round(self.delay_s * self.physics_hz)

    @property
    def dt(self) -> float:
        """Physics time step (s)."""
        return 1.0 / self.physics_hz
