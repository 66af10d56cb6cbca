"""The simulated world's departures from the controller's model: downwash interaction, model
mismatch, wind and faults, one frozen table each (a scenario's ``[sim.interaction]``,
``[sim.mismatch]``, ``[sim.wind]``, ``[sim.faults]``), and the disturbance presets that set
them together with the noise and the delay.

Every draw comes from the run's seed: the mismatch from its own stream (so that changing the
noise does not change the plant), the gusts and dropouts from theirs.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from uamkit.errors import ParameterError
from uamkit.models.aero import AeroParams
from uamkit.models.params import PlatformParams, RigidBody
from uamkit.sim.wind import W20_KNOTS
from uamkit.typed_config import REQUIRED, Key, Keys, check_settings, setting

TURBULENCE = ("none", *W20_KNOTS)
INTERACTION, MISMATCH = "[sim.interaction]", "[sim.mismatch] (half-widths of uniform draws)"
WIND, FAULTS = "[sim.wind]", "[sim.faults]"
GUST, ROTOR_FAULT = "[[sim.wind.gusts]]", "[[sim.faults.rotors]]"


def _share(doc: str) -> Any:
    """A mismatch's half-width as a share of the nominal value (1 +- x)."""
    return setting(0.0, doc, low=0.0, high=0.5, group=MISMATCH)


@dataclass(frozen=True)
class Interaction:
    """``[sim.interaction]``: the generators' jets (uamkit.models.aero) taking thrust from the
    generators they reach and pushing on the frame and the arm."""

    enabled: bool = setting(
        True,
        "the generators' jets act on one another and on the frame (downwash)",
        group=INTERACTION,
        flag="--no-downwash",
    )
    loss_per_speed_s_m: float = setting(
        AeroParams.loss_per_speed_s_m,
        "b_v: the share of a rotor's thrust lost per m/s of the others' jets through it",
        unit="s/m",
        low=0.0,
        high=0.99,
        group=INTERACTION,
    )
    rotor_radius_m: float = setting(
        AeroParams.rotor_radius_m,
        "the rotors' radius",
        unit="m",
        low=1e-3,
        high=1.0,
        group=INTERACTION,
    )
    jet_forces: bool = setting(
        True, "the jets push on the frame and the arm's links", group=INTERACTION
    )

    def __post_init__(self) -> None:
        check_settings(self)

    def aero(self) -> AeroParams:
        """The aerodynamic constants these settings choose."""
        return AeroParams(
            rotor_radius_m=self.rotor_radius_m, loss_per_speed_s_m=self.loss_per_speed_s_m
        )


@dataclass(frozen=True)
class Mismatch:
    """``[sim.mismatch]``: half-widths of uniform draws around the nominal values, which the
    plant takes and the controller does not (factors 1 +- x; the CoM moves up to a distance in
    a uniformly drawn direction)."""

    mass: float = _share("the frame's and each generator's mass")
    inertia: float = _share("their principal moments (one factor per body)")
    com_offset_m: float = setting(
        0.0, "the frame's centre of mass, moved", unit="m", low=0.0, high=0.05, group=MISMATCH
    )
    thrust_coefficient: float = _share("each rotor's thrust coefficient")
    torque_coefficient: float = _share("each rotor's yaw drag torque per newton")
    motor_time_constant: float = _share("the motors' time constant")
    arm_link_mass: float = _share("each arm link's mass")

    def __post_init__(self) -> None:
        check_settings(self)

    @property
    def active(self) -> bool:
        return any(getattr(self, f.name) for f in dataclasses.fields(self))


@dataclass(frozen=True)
class Gust:
    """A discrete gust: 1 - cos in time over ``duration_s`` from ``start_s``, peaking at
    ``peak_m_s`` (world frame) halfway."""

    start_s: float = setting(REQUIRED, "when it starts", unit="s", low=0.0, group=GUST)
    duration_s: float = setting(REQUIRED, "how long it lasts", unit="s", low=1e-3, group=GUST)
    peak_m_s: tuple[float, float, float] = setting(
        REQUIRED, "its peak, world frame", unit="m/s", low=-30.0, high=30.0, group=GUST
    )

    def __post_init__(self) -> None:
        check_settings(self)

    def at(self, t: float) -> np.ndarray:
        """The gust's velocity at ``t`` (m/s)."""
        x = (t - self.start_s) / self.duration_s
        if not 0.0 <= x <= 1.0:
            return np.zeros(3)
        return 0.5 * (1.0 - math.cos(2 * math.pi * x)) * np.asarray(self.peak_m_s)


@dataclass(frozen=True)
class Wind:
    """``[sim.wind]``: a constant mean wind (world frame), Dryden turbulence about it
    (MIL-F-8785C low altitude; ``uamkit.sim.wind``), discrete gusts, and the drag through which
    the air acts on the frame, the generators and the arm (``uamkit.models.aero``)."""

    mean_m_s: tuple[float, float, float] = setting(
        (0.0, 0.0, 0.0),
        "the mean wind, world frame",
        unit="m/s",
        low=-30.0,
        high=30.0,
        group=WIND,
        flag="--wind",
        metavar="VX,VY,VZ",
    )
    # none, light, moderate or severe: the specification's intensities, whose wind at 20 ft
    # W20 is 15, 30 or 45 knots (7.7, 15.4, 23.2 m/s: outdoor winds); or a W20 of one's own
    turbulence: str = setting(
        "none",
        "Dryden turbulence of MIL-F-8785C's named intensity (W20 15, 30, 45 knots)",
        choices=TURBULENCE,
        group=WIND,
    )
    turbulence_w20_m_s: float = setting(
        0.0,
        "Dryden turbulence for this wind at 20 ft instead (turbulence then 'none'; 0: off)",
        unit="m/s",
        low=0.0,
        high=60.0,
        group=WIND,
    )
    turbulence_altitude_m: float = setting(
        2.0, "the low-altitude model's height", unit="m", low=1.0, high=300.0, group=WIND
    )
    gusts: tuple[Gust, ...] = ()
    drag: bool = setting(
        True, "air drag on the platform (also in still air, from its own motion)", group=WIND
    )
    drag_coefficient: float = setting(
        AeroParams.drag_coefficient, "the bodies' drag coefficient", low=0.0, high=5.0, group=WIND
    )

    def __post_init__(self) -> None:
        check_settings(self)
        if self.turbulence_w20_m_s > 0 and self.turbulence != "none":
            raise ParameterError(
                "turbulence_w20_m_s",
                self.turbulence_w20_m_s,
                f"0 when turbulence is named ('{self.turbulence}'): give one or the other",
            )

    @property
    def turbulent(self) -> bool:
        return self.turbulence != "none" or self.turbulence_w20_m_s > 0

    def dryden(self):
        """The Dryden parameters of this wind's turbulence (None: no turbulence)."""
        from uamkit.sim.wind import DrydenParams

        if not self.turbulent:
            return None
        w20 = self.turbulence_w20_m_s if self.turbulence_w20_m_s > 0 else None
        return DrydenParams.low_altitude(self.turbulence_altitude_m, self.turbulence, w20)


@dataclass(frozen=True)
class RotorFault:
    """One rotor losing ``loss`` of its effectiveness from ``start_s`` on (1: stopped)."""

    generator: int = setting(REQUIRED, "the generator", low=0, high=3, group=ROTOR_FAULT)
    rotor: int = setting(REQUIRED, "its rotor", low=0, high=3, group=ROTOR_FAULT)
    loss: float = setting(
        REQUIRED, "the share lost (1: stopped)", low=0.0, high=1.0, group=ROTOR_FAULT
    )
    start_s: float = setting(0.0, "from when", unit="s", low=0.0, group=ROTOR_FAULT)

    def __post_init__(self) -> None:
        check_settings(self)


@dataclass(frozen=True)
class Faults:
    """``[sim.faults]``: rotors losing effectiveness, motion-capture dropouts (a dropout starts
    at a frame with probability ``mocap_dropout_rate`` and lasts a geometric number of frames
    of mean ``mocap_dropout_frames``; meanwhile the remote PC predicts the pose from the last
    sample at its velocity), and delay jitter (each command arrives up to ``delay_jitter_s``
    later than the delay, uniformly, in whole physics strides; never before a newer one)."""

    rotors: tuple[RotorFault, ...] = ()
    mocap_dropout_rate: float = setting(
        0.0,
        "the probability per motion-capture frame that a dropout starts",
        low=0.0,
        high=0.5,
        group=FAULTS,
        flag="--mocap-dropout",
        metavar="RATE",
    )
    mocap_dropout_frames: float = setting(
        1.0, "a dropout's mean length", unit="frames", low=1.0, high=1000.0, group=FAULTS
    )
    delay_jitter_s: float = setting(
        0.0,
        "each command up to this later than the delay",
        unit="s",
        low=0.0,
        high=0.5,
        group=FAULTS,
    )

    def __post_init__(self) -> None:
        check_settings(self)


@dataclass(frozen=True)
class RealizedMismatch:
    """The draws of one run: the plant's parameters and per-rotor gains."""

    params: PlatformParams  # the plant's (dataclasses.replace of the nominal)
    thrust_gain: np.ndarray  # (16,) per rotor, generator-major
    torque_gain: np.ndarray  # (16,)
    drawn: dict[str, Any]  # the factors, for the summary

    @classmethod
    def nominal(cls, params: PlatformParams) -> RealizedMismatch:
        return cls(params, np.ones(16), np.ones(16), {})


def _vec3(v: np.ndarray) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


def _scaled(body: RigidBody, mass: float, inertia: np.ndarray, com: np.ndarray) -> RigidBody:
    return dataclasses.replace(
        body,
        mass_kg=body.mass_kg * mass,
        inertia_diag_kgm2=_vec3(np.asarray(body.inertia_diag_kgm2) * inertia),
        com_m=_vec3(np.asarray(body.com_m) + com),
    )


def realize_mismatch(
    params: PlatformParams, mm: Mismatch, rng: np.random.Generator
) -> RealizedMismatch:
    """Draw the plant: ``params`` with the mismatch applied (the nominal object is untouched)."""
    if not mm.active:
        return RealizedMismatch.nominal(params)

    def factor(x: float, n: int = 1) -> np.ndarray:
        return 1.0 + rng.uniform(-x, x, n)

    direction = rng.standard_normal(3)
    com = direction / np.linalg.norm(direction) * rng.uniform(0.0, mm.com_offset_m)
    m_frame, m_gen = factor(mm.mass)[0], factor(mm.mass)[0]
    # one factor per body: scaling the moments alike keeps them physically consistent
    i_frame, i_gen = np.repeat(factor(mm.inertia), 3), np.repeat(factor(mm.inertia), 3)
    frame = dataclasses.replace(
        params.frame, body=_scaled(params.frame.body, m_frame, i_frame, com)
    )
    tau = factor(mm.motor_time_constant)[0]
    g = params.generator
    generator = dataclasses.replace(
        g,
        body=_scaled(g.body, m_gen, i_gen, np.zeros(3)),
        rotor_time_constant_s=g.rotor_time_constant_s * tau,
    )
    links = factor(mm.arm_link_mass, len(params.arm.joints))
    joints = tuple(
        dataclasses.replace(j, link=dataclasses.replace(j.link, mass_kg=j.link.mass_kg * f))
        for j, f in zip(params.arm.joints, links, strict=True)
    )
    arm = dataclasses.replace(params.arm, joints=joints)
    plant = dataclasses.replace(params, frame=frame, generator=generator, arm=arm)
    thrust, torque = factor(mm.thrust_coefficient, 16), factor(mm.torque_coefficient, 16)
    drawn = {
        "frame_mass_factor": float(m_frame),
        "generator_mass_factor": float(m_gen),
        "frame_inertia_factor": float(i_frame[0]),
        "generator_inertia_factor": float(i_gen[0]),
        "frame_com_offset_m": com.tolist(),
        "motor_time_constant_factor": float(tau),
        "arm_link_mass_factors": links.tolist(),
        "rotor_thrust_gains": thrust.tolist(),
        "rotor_torque_gains": torque.tolist(),
        "plant_mass_kg": plant.total_mass_kg,
        "nominal_mass_kg": params.total_mass_kg,
    }
    return RealizedMismatch(plant, thrust, torque, drawn)


# the disturbance presets: SimConfig fields over its defaults (which are the paper's noise and delay,
# with downwash interaction on)
_NO_NOISE = {
    "mocap_position_noise_m": 0.0,
    "mocap_attitude_noise_rad": 0.0,
    "mocap_velocity_noise_m_s": 0.0,
    "mocap_rate_noise_rad_s": 0.0,
    "imu_angle_noise_rad": 0.0,
    "imu_rate_noise_rad_s": 0.0,
    "command_noise_n": 0.0,
    "command_angle_noise_rad": 0.0,
    "joint_noise_rad": 0.0,
}
_MODERATE_MISMATCH = Mismatch(
    mass=0.10,
    inertia=0.10,
    com_offset_m=0.01,
    thrust_coefficient=0.05,
    torque_coefficient=0.10,
    motor_time_constant=0.05,
    arm_link_mass=0.05,
)
_MODERATE_FAULTS = Faults(mocap_dropout_rate=0.01, mocap_dropout_frames=2.0, delay_jitter_s=0.004)
PRESETS: dict[str, dict[str, Any]] = {
    "ideal": {
        **_NO_NOISE,
        "delay_s": 0.0,
        "interaction": Interaction(enabled=False),
        "wind": Wind(drag=False),
    },
    "paper": {},
    "moderate": {
        "mismatch": _MODERATE_MISMATCH,
        # W20 = 5 m/s: sigma_u 1.0 m/s, sigma_w 0.5 m/s at 2 m (rotorpy's Dryden level); the
        # specification's "moderate" is a 15 m/s outdoor wind (sigma_u 3 m/s at 2 m: turbulent)
        "wind": Wind(mean_m_s=(2.0, 0.0, 0.0), turbulence_w20_m_s=5.0),
        "faults": _MODERATE_FAULTS,
    },
    # moderate with the specification's own "moderate" turbulence around its 2 m/s wind
    "turbulent": {
        "mismatch": _MODERATE_MISMATCH,
        "wind": Wind(mean_m_s=(2.0, 0.0, 0.0), turbulence="moderate"),
        "faults": _MODERATE_FAULTS,
    },
    "severe": {
        "mismatch": Mismatch(
            mass=0.20,
            inertia=0.20,
            com_offset_m=0.02,
            thrust_coefficient=0.10,
            torque_coefficient=0.20,
            motor_time_constant=0.10,
            arm_link_mass=0.10,
        ),
        "wind": Wind(
            mean_m_s=(4.0, 0.0, 0.0),
            turbulence="light",
            gusts=(Gust(8.0, 2.0, (0.0, 3.0, 0.0)),),
        ),
        "faults": Faults(
            rotors=(RotorFault(0, 0, 0.3, 5.0),),
            mocap_dropout_rate=0.03,
            mocap_dropout_frames=5.0,
            delay_jitter_s=0.01,
        ),
    },
}
PRESET_DESCRIPTIONS = {
    "ideal": "no noise, no delay, no downwash interaction, no drag: the controller's own model",
    "paper": "Table I's noise and 20 ms delay, downwash interaction and drag on (the default)",
    "moderate": "paper + mass/inertia +-10 %, CoM up to 1 cm, thrust +-5 %, 2 m/s wind with "
    "Dryden turbulence of W20 = 5 m/s (sigma_u 1 m/s), 1 % mocap dropouts, 4 ms delay jitter",
    "turbulent": "moderate with the specification's moderate turbulence around its 2 m/s wind "
    "(W20 = 30 kn: sigma_u 3 m/s, sigma_w 1.5 m/s at 2 m), an outdoor storm's gusts",
    "severe": "paper + mass/inertia +-20 %, CoM up to 2 cm, thrust +-10 %, 4 m/s wind with the "
    "specification's light turbulence (W20 = 15 kn, sigma_u 2 m/s) and a 3 m/s side gust at 8 s, "
    "one rotor at 70 % from 5 s, 3 % mocap dropouts of 5 frames, 10 ms delay jitter",
}


# --- the file reference's rows for the keys that are not settings (their checks are the
# dataclasses' own; a test keeps each table's keys equal to its dataclass's fields) ---------

INTERACTION_KEYS = Keys(
    "[sim.interaction]",
    "The generators' jets on one another and on the frame.",
    (),
    settings=Interaction,
)
MISMATCH_KEYS = Keys(
    "[sim.mismatch]", "The plant's departures from the model.", (), settings=Mismatch
)
WIND_KEYS = Keys(
    "[sim.wind]",
    "The wind: a mean, Dryden turbulence, discrete gusts, and the drag it acts through.",
    (Key("gusts", "an array of tables", "discrete gusts (`[[sim.wind.gusts]]`)", "none"),),
    settings=Wind,
)
GUST_KEYS = Keys(
    "[[sim.wind.gusts]]", "A discrete gust: 1 - cos in time, peaking halfway.", (), settings=Gust
)
FAULTS_KEYS = Keys(
    "[sim.faults]",
    "Rotors losing effectiveness, motion-capture dropouts, delay jitter.",
    (Key("rotors", "an array of tables", "rotor faults (`[[sim.faults.rotors]]`)", "none"),),
    settings=Faults,
)
ROTOR_FAULT_KEYS = Keys(
    "[[sim.faults.rotors]]",
    "One rotor losing some of its effectiveness from a time on.",
    (),
    settings=RotorFault,
)
# each table's keys and the dataclass its file table is read into
SIM_TABLES = (
    (INTERACTION_KEYS, Interaction),
    (MISMATCH_KEYS, Mismatch),
    (WIND_KEYS, Wind),
    (GUST_KEYS, Gust),
    (FAULTS_KEYS, Faults),
    (ROTOR_FAULT_KEYS, RotorFault),
)
