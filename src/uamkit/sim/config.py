"""Simulation settings (Table I defaults). Rates are integers in Hz; each control rate must
divide the physics rate and the delay must be a whole number of physics ticks. The world's
disturbances are nested tables (``uamkit.sim.disturbances``); :meth:`SimConfig.preset` gives the
named worlds."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from uamkit.control.allocation import ALLOCATORS
from uamkit.errors import ParameterError
from uamkit.sim.disturbances import PRESETS, Faults, Interaction, Mismatch, Wind
from uamkit.sim.reference import HOLD_S

ALLOCATOR_NAMES = tuple(ALLOCATORS)  # the allocators by name, as registered


@dataclass(frozen=True)
class SimConfig:
    """Rates (Hz), delay (s), noise (standard deviations, SI units), seed and allocator."""

    physics_hz: int = 1000
    remote_hz: int = 100  # Table I: remote PC control rate
    onboard_hz: int = 500  # Table I: quadcopter control rate
    arm_hz: int = 500  # Table I: manipulator control rate
    mocap_hz: int = 100  # Sec. VII: motion capture at 100 Hz
    delay_s: float = 0.02  # Table I: communication delay
    mocap_position_noise_m: float = 0.0005
    mocap_attitude_noise_rad: float = 0.002
    mocap_velocity_noise_m_s: float = 0.01
    mocap_rate_noise_rad_s: float = 0.02
    imu_angle_noise_rad: float = 0.003  # onboard estimate of the gimbal angles
    imu_rate_noise_rad_s: float = 0.02
    command_noise_n: float = 0.01  # communication noise on the thrust commands
    command_angle_noise_rad: float = 0.001
    joint_noise_rad: float = 0.0005  # arm encoders
    allocator: str = "downwash"  # the downwash-aware allocation (README: it wins)
    hold_s: float = HOLD_S  # pause at the end of each segment (gripper closing or opening)
    stop_error_m: float = 0.5  # the run stops as unstable once the position error exceeds this
    # carry the offset measured when the gripper closes with the grasp (uamkit.control.grasp)
    grasp_compensation: bool = True
    seed: int = 0
    interaction: Interaction = field(default_factory=Interaction)
    mismatch: Mismatch = field(default_factory=Mismatch)
    wind: Wind = field(default_factory=Wind)
    faults: Faults = field(default_factory=Faults)

    @classmethod
    def preset(cls, name: str, **overrides: Any) -> SimConfig:
        """The named world ``name`` (``uamkit.sim.disturbances.PRESETS``) with ``overrides``."""
        if name not in PRESETS:
            raise ParameterError("preset", name, f"one of {', '.join(PRESETS)}")
        return cls(**{**PRESETS[name], **overrides})

    def as_dict(self) -> dict[str, Any]:
        """Every setting, the nested tables as dictionaries (the summary's ``config``)."""
        return dataclasses.asdict(self)

    def __post_init__(self) -> None:
        for name in ("physics_hz", "remote_hz", "onboard_hz", "arm_hz", "mocap_hz"):
            v = getattr(self, name)
            if not isinstance(v, int) or v <= 0:
                raise ParameterError(name, v, "a positive integer rate in Hz")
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
        if self.delay_s < 0 or abs(ticks - round(ticks)) > 1e-9:
            raise ParameterError(
                "delay_s",
                self.delay_s,
                f"a whole number of physics ticks (1 / {self.physics_hz} s); "
                f"{self.delay_s} s is {ticks:g} ticks",
            )
        if self.allocator not in ALLOCATOR_NAMES:
            raise ParameterError(
                "allocator", self.allocator, f"one of {', '.join(ALLOCATOR_NAMES)}"
            )
        for name in [f for f in self.__dataclass_fields__ if "noise" in f] + ["hold_s"]:
            if getattr(self, name) < 0:
                raise ParameterError(name, getattr(self, name), "a non-negative value")
        if not self.stop_error_m > 0:
            raise ParameterError("stop_error_m", self.stop_error_m, "a positive distance (m)")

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
