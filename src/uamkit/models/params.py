"""Typed, validated parameters of the UAM platform: the one source of truth.

Both the Pinocchio model (URDF, for planning and control) and the MuJoCo model (for physics)
are generated from a :class:`PlatformParams`; nothing is kept twice by hand. The defaults live
in ``assets/uam/platform.toml`` with the provenance of every number (paper Table I, the
authors' CAD/URDF, or our documented estimate); see ``assets/uam/README.md``.

Units are SI and stated in every field name (``_kg``, ``_m``, ``_rad``, ``_n``, ``_s``).
"""

from __future__ import annotations

import functools
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from uamkit.assets import asset_path
from uamkit.errors import ParameterError
from uamkit.typed_config import from_table

Vec3 = tuple[float, float, float]


def _positive(name: str, value: float) -> None:
    if not (value > 0.0 and math.isfinite(value)):
        raise ParameterError(name, value, "a positive finite number")


def _non_negative(name: str, value: float) -> None:
    if not (value >= 0.0 and math.isfinite(value)):
        raise ParameterError(name, value, "a non-negative finite number")


def _finite_vec(name: str, value: Vec3) -> None:
    if not all(math.isfinite(v) for v in value):
        raise ParameterError(name, list(value), "three finite numbers")


def _unit_axis(name: str, axis: Vec3) -> None:
    n = float(np.linalg.norm(axis))
    if not math.isclose(n, 1.0, abs_tol=1e-9):
        raise ParameterError(name, list(axis), "a unit vector (norm 1)")


@dataclass(frozen=True)
class RigidBody:
    """Mass properties of one body, expressed in that body's frame."""

    mass_kg: float
    inertia_diag_kgm2: Vec3  # principal moments about the CoM, axes aligned with the body frame
    com_m: Vec3 = (0.0, 0.0, 0.0)  # CoM position in the body frame

    def __post_init__(self) -> None:
        _positive("mass_kg", self.mass_kg)
        _finite_vec("com_m", self.com_m)
        a, b, c = self.inertia_diag_kgm2
        if not (min(a, b, c) > 0.0 and all(math.isfinite(v) for v in (a, b, c))):
            raise ParameterError(
                "inertia_diag_kgm2",
                list(self.inertia_diag_kgm2),
                "a positive-definite inertia (all three principal moments > 0)",
            )
        tol = 1e-12
        if a + b < c - tol or a + c < b - tol or b + c < a - tol:
            raise ParameterError(
                "inertia_diag_kgm2",
                list(self.inertia_diag_kgm2),
                "physically consistent moments (each at most the sum of the other two)",
            )

    @property
    def inertia_kgm2(self) -> np.ndarray:
        """3x3 inertia about the CoM (kg m^2)."""
        return np.diag(self.inertia_diag_kgm2)


@dataclass(frozen=True)
class FrameParams:
    """The central frame (resin block and carbon tubes) of the flying vehicle."""

    body: RigidBody
    collision_box_m: Vec3  # full extents of the collision box centred on the body frame

    def __post_init__(self) -> None:
        for v in self.collision_box_m:
            _positive("collision_box_m", v)


@dataclass(frozen=True)
class GeneratorParams:
    """One omnidirectional thrust generator: a quadcopter on a 2-DoF passive gimbal.

    All four generators share these values; generator i sits at ``arm_length_m`` along the
    body axis rotated by ``yaw_offsets_rad[i]`` about z ("+" layout), ``mount_height_m`` above
    the body frame origin (negative: below). Its first gimbal joint (tilting, alpha) turns about
    that radial axis, the second (twisting, beta) about the tangential axis.
    """

    body: RigidBody  # the quadcopter with its share of the gimbal
    arm_length_m: float  # l: body-frame centre to gimbal centre
    mount_height_m: float
    yaw_offsets_rad: tuple[float, float, float, float]
    rotor_count: int
    rotor_arm_m: float  # quadcopter centre to each rotor, rotors in an "x" layout
    rotor_thrust_max_n: float  # t_max per rotor
    rotor_thrust_min_n: float
    rotor_time_constant_s: float  # first-order motor (thrust) lag
    rotor_torque_coefficient_m: float  # yaw drag torque per newton of thrust
    # each gimbal angle stays within [-range, range]; pi (a full turn) makes the tilting joint
    # continuous (it may wind on past +-pi), as in the authors' CAD
    gimbal_range_rad: float
    gimbal_rate_max_rad_s: float
    gimbal_damping_nms: float  # viscous damping of each passive gimbal joint
    collision_radius_m: float  # planning sphere around each quadcopter

    def __post_init__(self) -> None:
        _positive("arm_length_m", self.arm_length_m)
        if not math.isfinite(self.mount_height_m):
            raise ParameterError("mount_height_m", self.mount_height_m, "a finite number")
        if self.rotor_count != 4:
            raise ParameterError("rotor_count", self.rotor_count, "4 (each module is a quadcopter)")
        _positive("rotor_arm_m", self.rotor_arm_m)
        _positive("rotor_thrust_max_n", self.rotor_thrust_max_n)
        _non_negative("rotor_thrust_min_n", self.rotor_thrust_min_n)
        if self.rotor_thrust_min_n >= self.rotor_thrust_max_n:
            raise ParameterError(
                "rotor_thrust_min_n",
                self.rotor_thrust_min_n,
                f"less than rotor_thrust_max_n = {self.rotor_thrust_max_n}",
            )
        _positive("rotor_time_constant_s", self.rotor_time_constant_s)
        _non_negative("rotor_torque_coefficient_m", self.rotor_torque_coefficient_m)
        if not (0.0 < self.gimbal_range_rad <= math.pi):
            raise ParameterError("gimbal_range_rad", self.gimbal_range_rad, "a value in (0, pi]")
        _positive("gimbal_rate_max_rad_s", self.gimbal_rate_max_rad_s)
        _non_negative("gimbal_damping_nms", self.gimbal_damping_nms)
        _positive("collision_radius_m", self.collision_radius_m)

    @property
    def max_thrust_n(self) -> float:
        """Largest thrust one generator can give (all rotors saturated), N."""
        return self.rotor_count * self.rotor_thrust_max_n


@dataclass(frozen=True)
class ArmJointParams:
    """One revolute joint of the manipulator, placed relative to the previous joint."""

    name: str
    offset_m: Vec3  # from the previous joint (the mount for the first) in the parent link frame
    axis: Vec3
    lower_rad: float
    upper_rad: float
    velocity_max_rad_s: float
    effort_max_nm: float
    link: RigidBody  # the link this joint moves
    collision_box_m: Vec3  # full extents of the link's collision box
    collision_offset_m: Vec3  # centre of that box in the link frame

    def __post_init__(self) -> None:
        if not self.name.isidentifier():
            raise ParameterError("name", self.name, "a name of letters, digits and underscores")
        _finite_vec("offset_m", self.offset_m)
        _unit_axis("axis", self.axis)
        if not (self.lower_rad < self.upper_rad):
            raise ParameterError(
                "upper_rad", self.upper_rad, f"greater than lower_rad = {self.lower_rad}"
            )
        if self.lower_rad < -math.pi - 1e-9 or self.upper_rad > math.pi + 1e-9:
            raise ParameterError(
                "lower_rad/upper_rad", (self.lower_rad, self.upper_rad), "within [-pi, pi]"
            )
        _positive("velocity_max_rad_s", self.velocity_max_rad_s)
        _positive("effort_max_nm", self.effort_max_nm)
        for v in self.collision_box_m:
            _positive("collision_box_m", v)


@dataclass(frozen=True)
class GripperParams:
    """The parallel gripper at the end of the arm (the arm's 4th DoF: its opening)."""

    palm_offset_m: Vec3  # palm (finger base) in the last arm link frame
    finger: RigidBody  # one finger
    finger_size_m: Vec3  # full extents of one finger box (x, y, z), z along the finger
    opening_min_m: float  # distance between the fingers, fully closed
    opening_max_m: float
    tcp_offset_m: Vec3  # tool centre point (between the fingertips) in the last link frame
    velocity_max_m_s: float
    effort_max_n: float

    def __post_init__(self) -> None:
        _finite_vec("palm_offset_m", self.palm_offset_m)
        for v in self.finger_size_m:
            _positive("finger_size_m", v)
        _positive("opening_min_m", self.opening_min_m)
        if not (self.opening_max_m > self.opening_min_m):
            raise ParameterError(
                "opening_max_m",
                self.opening_max_m,
                f"greater than opening_min_m = {self.opening_min_m}",
            )
        _finite_vec("tcp_offset_m", self.tcp_offset_m)
        _positive("velocity_max_m_s", self.velocity_max_m_s)
        _positive("effort_max_n", self.effort_max_n)


@dataclass(frozen=True)
class ArmParams:
    """The manipulator below the frame: revolute joints, then the gripper."""

    mount_m: Vec3  # first joint in the body frame
    joints: tuple[ArmJointParams, ...]
    gripper: GripperParams

    def __post_init__(self) -> None:
        _finite_vec("mount_m", self.mount_m)
        if not self.joints:
            raise ParameterError("joints", [], "at least one arm joint")
        names = [j.name for j in self.joints]
        if len(set(names)) != len(names):
            raise ParameterError("joints", names, "unique joint names")

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Names of q_M: the revolute joints, then the gripper joint."""
        return (*(j.name for j in self.joints), GRIPPER_JOINT)


GRIPPER_JOINT = "gripper"


@dataclass(frozen=True)
class PlatformParams:
    """The whole UAM: central frame, four thrust generators, arm with gripper, the rest."""

    name: str
    gravity_m_s2: float
    frame: FrameParams
    generator: GeneratorParams
    arm: ArmParams
    remainder: RigidBody  # what Table I does not itemise (arm electronics, ...), on the frame
    provenance: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        _positive("gravity_m_s2", self.gravity_m_s2)
        if not self.name.isidentifier():
            raise ParameterError("name", self.name, "a name of letters, digits and underscores")

    @property
    def n_generators(self) -> int:
        """Number of thrust generators (4)."""
        return len(self.generator.yaw_offsets_rad)

    @property
    def total_mass_kg(self) -> float:
        """m in eq. (1): everything that flies."""
        g = self.arm.gripper
        return (
            self.frame.body.mass_kg
            + self.n_generators * self.generator.body.mass_kg
            + sum(j.link.mass_kg for j in self.arm.joints)
            + 2 * g.finger.mass_kg
            + self.remainder.mass_kg
        )

    @property
    def max_total_thrust_n(self) -> float:
        """Sum of every rotor's maximum thrust, N."""
        return self.n_generators * self.generator.max_thrust_n

    def generator_positions_m(self) -> np.ndarray:
        """d_i of eq. (2): gimbal centres in the body frame, shape (4, 3)."""
        g = self.generator
        return np.array(
            [
                [g.arm_length_m * math.cos(psi), g.arm_length_m * math.sin(psi), g.mount_height_m]
                for psi in g.yaw_offsets_rad
            ]
        )


def load_params(path: str | Path | None = None) -> PlatformParams:
    """Load a platform parameter file (TOML); the built-in UAM when ``path`` is None."""
    p = Path(path) if path is not None else asset_path("uam", "platform.toml")
    if not p.is_file():
        raise ParameterError("path", str(p), "an existing platform parameter file (TOML)")
    try:
        table = tomllib.loads(p.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError("(file)", str(p), f"valid TOML ({exc})") from None
    return from_table(PlatformParams, table, source=str(p))


@functools.cache
def default_params() -> PlatformParams:
    """The paper's UAM (Table I plus REFERENCE facts), from the shipped parameter file.

    Make variants with :func:`dataclasses.replace` (e.g. a deliberate model mismatch).
    """
    return load_params()
