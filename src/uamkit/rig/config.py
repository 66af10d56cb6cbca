"""The rig file (``RIG.toml``): what connects the remote PC to a real platform (or its twin).

::

    name = "lab"
    [mocap]
    kind = "natnet"                 # natnet (OptiTrack NatNet), or through libmotioncapture:
                                    # vicon, optitrack, qualisys, vrpn, mock
    host = "127.0.0.1"              # the motion-capture server
    command_port = 1510             # natnet: the server's command port
    rigid_body_id = 1               # natnet: the platform's rigid body (streaming id)
    body = "uam"                    # libmotioncapture: the platform's rigid body name
    [radios]
    uris = ["radio://0/80/2M/E7E7E7E701", "...", "...", "..."]   # one per generator, in order
    thrust_max_n = 10.4             # a quadcopter's thrust at command 65535
    thrust_curve = [0.0, 1.0]       # thrust / thrust_max = sum c_k (command / 65535)^k
    [servos]
    port = "/dev/ttyUSB0"
    baudrate = 1000000
    ids = [1, 2, 3]                 # the arm joints, in order
    gripper_id = 4
    ticks_per_rad = 651.8986        # 4096 / 2 pi
    zero_ticks = [2048, 2048, 2048]
    gripper_ticks_per_m = 40000.0   # gripper servo ticks per metre of half-opening
    gripper_zero_ticks = 2048
    [safety]
    mocap_timeout_s = 0.2           # pose lost this long: hold and land
    max_position_error_m = 0.3      # tracking error beyond this: hold and land
    ...

Every field is checked before anything connects; a bad one is refused with its dotted path
and what would be valid.
"""

from __future__ import annotations

import itertools
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from uamkit.errors import ParameterError, UamkitError
from uamkit.sim.config import ReplanSettings
from uamkit.typed_config import REQUIRED, Key, Keys, check_settings, from_table, setting

MOCAP_KINDS = ("natnet", "vicon", "optitrack", "qualisys", "vrpn", "mock")
STOP_ACTIONS = ("land", "cut")


class RigError(UamkitError, ValueError):
    """A rig file cannot be used as written, or a link to the hardware cannot be opened."""


class ArmingRefused(RigError):
    """A pre-flight check failed: the platform was not armed (a failure, exit code 1)."""

    is_failure = True


RIG, MOCAP, SAFETY = "the rig file", "[mocap]", "[safety]"
RADIOS, SERVOS = "[radios]", "[servos]"
URI_SCHEMES = ("radio://", "udp://", "usb://", "debug://", "tcp://")  # cflib's links


def _positive_s(default: float, doc: str) -> Any:
    """A positive time (s) of ``[safety]``."""
    return setting(default, doc, unit="s", low=0.0, low_open=True, group=SAFETY)


@dataclass(frozen=True)
class MocapConfig:
    """``[mocap]``: the motion-capture system and the platform's rigid body in it."""

    kind: str = setting(
        "natnet", "the system's protocol (motioncapture's kinds)", choices=MOCAP_KINDS, group=MOCAP
    )
    host: str = setting("127.0.0.1", "its server's address", group=MOCAP)
    command_port: int = setting(1510, "NatNet's command port", low=1, high=65535, group=MOCAP)
    rigid_body_id: int = setting(1, "the platform's rigid body (NatNet)", low=0, group=MOCAP)
    body: str = setting("uam", "the platform's rigid body (by name, other kinds)", group=MOCAP)
    rate_hz: float = setting(
        100.0, "its frame rate", unit="Hz", low=0.0, low_open=True, group=MOCAP
    )

    def __post_init__(self) -> None:
        check_settings(self)


@dataclass(frozen=True)
class RadioConfig:
    """``[radios]``: one Crazyflie link per generator, and its thrust map."""

    uris: tuple[str, ...] = setting(
        REQUIRED,
        "each generator's link, in order (`radio://...`, or `udp://...` for the twin)",
        prefixes=URI_SCHEMES,
        min_items=1,
        group=RADIOS,
    )
    thrust_max_n: float = setting(
        10.4,
        "a generator's thrust at the full command",
        unit="N",
        low=0,
        low_open=True,
        group=RADIOS,
    )
    thrust_curve: tuple[float, ...] = setting(
        (0.0, 1.0),
        "c_k of thrust / thrust_max_n = sum c_k (command / 65535)^k, rising from 0 to 1",
        min_items=2,
        group=RADIOS,
    )
    connect_timeout_s: float = setting(
        10.0,
        "how long a link may take to connect",
        unit="s",
        low=0,
        low_open=True,
        group=RADIOS,
    )
    min_battery_v: float = setting(
        3.5,
        "each quadcopter's battery, where its radio reports it, to arm",
        unit="V",
        low=0,
        group=RADIOS,
    )

    def __post_init__(self) -> None:
        check_settings(self)
        # the curve must rise from 0 to 1 over the command range (it is inverted by bisection)
        xs = [k / 64 for k in range(65)]
        ys = [sum(c * x**j for j, c in enumerate(self.thrust_curve)) for x in xs]
        if (
            abs(ys[0]) > 1e-6
            or abs(ys[-1] - 1.0) > 1e-6
            or any(b <= a for a, b in itertools.pairwise(ys))
        ):
            raise ParameterError(
                "thrust_curve",
                list(self.thrust_curve),
                "coefficients of a curve rising from 0 at command 0 to 1 at command 65535",
            )


@dataclass(frozen=True)
class ServoConfig:
    """``[servos]``: the arm's Dynamixel servos (Protocol 2.0, position mode)."""

    port: str = setting(
        REQUIRED, "the bus's port (`/dev/ttyUSB0`; a pty path for the twin)", group=SERVOS
    )
    ids: tuple[int, ...] = setting(
        REQUIRED,
        "the arm joints' servo IDs, from the base out (Dynamixel IDs)",
        low=0,
        high=252,
        min_items=1,
        group=SERVOS,
    )
    gripper_id: int = setting(
        REQUIRED, "the gripper's servo ID (a Dynamixel ID)", low=0, high=252, group=SERVOS
    )
    baudrate: int = setting(1_000_000, "the servos' bus rate", unit="baud", low=1, group=SERVOS)
    ticks_per_rad: float = setting(
        4096 / (2 * math.pi),
        "an arm servo's ticks per radian",
        low=0,
        low_open=True,
        group=SERVOS,
    )
    zero_ticks: tuple[int, ...] = setting(
        (2048, 2048, 2048), "each arm joint's ticks at 0 rad, one per arm servo", group=SERVOS
    )
    directions: tuple[int, ...] = setting(
        (1, 1, 1), "each arm joint's sense against the model's", choices=(1, -1), group=SERVOS
    )
    gripper_ticks_per_m: float = setting(
        40_000.0,
        "the gripper servo's ticks per metre of half-opening",
        low=0,
        low_open=True,
        group=SERVOS,
    )
    gripper_zero_ticks: int = setting(
        2048, "the gripper servo's ticks at zero half-opening", group=SERVOS
    )

    def __post_init__(self) -> None:
        check_settings(self)
        ids = [*self.ids, self.gripper_id]
        if len(set(ids)) != len(ids):
            raise ParameterError("ids", ids, "distinct Dynamixel IDs (the gripper's too)")
        for name in ("zero_ticks", "directions"):
            if len(getattr(self, name)) != len(self.ids):
                raise ParameterError(
                    name, list(getattr(self, name)), f"{len(self.ids)} values, one per arm servo"
                )


@dataclass(frozen=True)
class SafetyConfig:
    """``[safety]``: pre-flight limits, the watchdog, the geofence and the attitude envelope."""

    mocap_timeout_s: float = _positive_s(0.2, "no motion-capture frame for this long: land blind")
    radio_timeout_s: float = _positive_s(0.5, "a radio link silent for this long: land")
    max_position_error_m: float = setting(
        0.3, "tracking error beyond this: land", unit="m", low=0, low_open=True, group=SAFETY
    )
    max_start_distance_m: float = setting(
        0.15,
        "the platform must be this near the plan's start to arm",
        unit="m",
        low=0,
        low_open=True,
        group=SAFETY,
    )
    max_missed_deadlines: float = setting(
        0.05,
        "share of the last second's ticks late or skipped beyond which it lands",
        low=0,
        high=1,
        low_open=True,
        high_open=True,
        group=SAFETY,
    )
    geofence_min_m: tuple[float, float, float] = setting(
        (-5.0, -5.0, 0.0), "the lower corner of the box it must stay in", unit="m", group=SAFETY
    )
    geofence_max_m: tuple[float, float, float] = setting(
        (5.0, 5.0, 3.0), "the upper corner of that box", unit="m", group=SAFETY
    )
    max_tilt_rad: float = setting(
        2.0,
        "the body's tilt from level beyond which it holds and lands",
        unit="rad",
        low=0,
        low_open=True,
        group=SAFETY,
    )
    land_speed_m_s: float = setting(
        0.3, "the controlled descent (pose tracked)", unit="m/s", low=0, low_open=True, group=SAFETY
    )
    land_height_m: float = setting(
        0.05, "the height (world z) at which the thrust is cut", unit="m", group=SAFETY
    )
    blind_land_thrust: float = setting(
        0.9,
        "the share of the weight while landing without a pose",
        low=0,
        high=1,
        low_open=True,
        high_open=True,
        group=SAFETY,
    )
    blind_land_s: float = _positive_s(2.0, "landing without a pose lasts this long, then cut")
    on_stop: str = setting(
        "land", "what Ctrl-C or SIGTERM does", choices=STOP_ACTIONS, group=SAFETY
    )

    def __post_init__(self) -> None:
        check_settings(self)
        if any(lo >= hi for lo, hi in zip(self.geofence_min_m, self.geofence_max_m, strict=True)):
            raise ParameterError(
                "geofence_min_m", list(self.geofence_min_m), "below geofence_max_m on every axis"
            )


@dataclass(frozen=True)
class RigConfig(ReplanSettings):
    """A validated rig file (with replanning in flight's settings, as ``[sim]`` has them: the
    replans run in a process beside the loop, :mod:`uamkit.rig.replan`)."""

    name: str
    mocap: MocapConfig
    radios: RadioConfig
    servos: ServoConfig
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    rate_hz: int = setting(
        100, "the remote PC's control loop", unit="Hz", low=10, high=1000, group=RIG
    )
    grasp_compensation: bool = setting(
        True,
        "carry the grasp offset measured as the gripper closes, as [sim]'s does",
        group=RIG,
    )
    time_scale: float = setting(
        1.0,
        "the rig's seconds per wall-clock second: 1 on a real rig; below 1 (the twin's links "
        "only) the twin and the loop both run slower than real time",
        low=0.0,
        high=1.0,
        low_open=True,
        group=RIG,
    )
    source: str = ""

    def __post_init__(self) -> None:
        check_settings(self)
        real = [u for u in self.radios.uris if not u.startswith("udp://")]
        if self.time_scale != 1.0 and real:
            raise ParameterError(
                "time_scale",
                self.time_scale,
                f"1 on a rig with real radios ({real[0]}): a real platform flies in real time",
                self.source or None,
            )
        if self.replan_clearance_m > 0:
            raise ParameterError(
                "replan_clearance_m",
                self.replan_clearance_m,
                "0 in a rig file: a rig's replans are solved in a process beside its loop, "
                "and the loop has no collision model to measure the clearance with",
                self.source or None,
            )


def parse_rig(raw: dict[str, Any], source: str, n_generators: int = 4) -> RigConfig:
    """A rig from a parsed TOML document (``source`` names it in errors)."""
    try:
        rig = from_table(RigConfig, {"source": source, **raw}, source=source)
    except ParameterError as exc:
        raise RigError(str(exc)) from None
    if len(rig.radios.uris) != n_generators:
        raise RigError(
            f"invalid parameter 'radios.uris' in {source}: got {len(rig.radios.uris)} URIs, "
            f"expected {n_generators} (one per generator, in order)"
        )
    return rig


def load_rig(path: str | Path, n_generators: int = 4) -> RigConfig:
    """Read and check a rig file; nothing connects here."""
    p = Path(path)
    if not p.is_file():
        from uamkit.assets import asset_path

        shipped = asset_path("rigs") / f"{p.name}.toml"
        if not p.suffix and shipped.is_file():
            p = shipped
        else:
            raise RigError(f"{path}: no such rig file (the shipped one is 'twin')")
    try:
        raw = tomllib.loads(p.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise RigError(f"{p}: not valid TOML: {exc}") from None
    return parse_rig(raw, str(p), n_generators)


# --- the file reference's rows for the keys that are not settings (their checks are the
# dataclasses' own; a test keeps each table's keys equal to its dataclass's fields) ---------

RIG_KEYS = Keys(
    "(a rig file's top level)",
    "A rig file (`uamkit fly`, `uamkit twin`): its name, its links' tables and the loop's settings.",
    (
        Key("name", "a string", "the rig's name (the flight's summary names it)", required=True),
        Key("mocap", "a table", "the motion capture (`[mocap]`)", required=True),
        Key("radios", "a table", "the quadcopters' radios (`[radios]`)", required=True),
        Key("servos", "a table", "the arm's servo bus (`[servos]`)", required=True),
        Key("safety", "a table", "the watchdog's limits (`[safety]`)", "the defaults"),
    ),
    file="rig",
    settings=RigConfig,
)
MOCAP_KEYS = Keys("[mocap]", "The motion-capture source.", (), file="rig", settings=MocapConfig)
RADIO_KEYS = Keys(
    "[radios]",
    "One Crazyflie link per generator, and the thrust map.",
    (),
    file="rig",
    settings=RadioConfig,
)
SERVO_KEYS = Keys(
    "[servos]",
    "The arm's Dynamixel servos (Protocol 2.0, position mode).",
    (),
    file="rig",
    settings=ServoConfig,
)
SAFETY_KEYS = Keys(
    "[safety]",
    "The watchdog's limits: beyond any, the platform lands (or cuts its motors).",
    (),
    file="rig",
    settings=SafetyConfig,
)
# each table's keys and the dataclass its file table is read into
RIG_TABLES = (
    (RIG_KEYS, RigConfig),
    (MOCAP_KEYS, MocapConfig),
    (RADIO_KEYS, RadioConfig),
    (SERVO_KEYS, ServoConfig),
    (SAFETY_KEYS, SafetyConfig),
)
