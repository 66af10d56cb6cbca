"""What every allocator shares: limits, the command type, and the force <-> actuator maps."""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from uamkit.control.allocation import kernels
from uamkit.dynamics.wrench import wrench_matrix
from uamkit.models.params import PlatformParams


@dataclass(frozen=True)
class AllocationLimits:
    """Actuator limits the allocation respects (SI units)."""

    thrust_min_n: float
    thrust_max_n: float  # per generator, less a margin for the quadcopter's own attitude control
    gimbal_range_rad: float  # |alpha|, |beta| within this (inf: a continuous tilting joint)
    gimbal_rate_rad_s: float
    twist_limit_rad: float = (
        1.25  # |beta| below this keeps clear of the gimbal's singularity at pi/2
    )

    @staticmethod
    def from_params(p: PlatformParams, attitude_margin: float = 0.15) -> AllocationLimits:
        """Limits of the platform; ``attitude_margin`` of each generator's thrust is kept for
        its own tilting torques (REFERENCE: part of the margin is needed for attitude)."""
        g = p.generator
        # a full turn of range is a continuous tilting joint (see models.platform): the
        # tilting angle may wind on past +-pi; the twist keeps its own limit
        continuous = g.gimbal_range_rad >= math.pi - 1e-9
        return AllocationLimits(
            g.rotor_count * g.rotor_thrust_min_n,
            (1.0 - attitude_margin) * g.max_thrust_n,
            math.inf if continuous else g.gimbal_range_rad,
            g.gimbal_rate_max_rad_s,
        )


@dataclass(frozen=True)
class GeneratorCommand:
    """Desired thrust (N), tilting alpha and twisting beta (rad) of every generator."""

    thrust: np.ndarray  # (n,)
    alpha: np.ndarray
    beta: np.ndarray

    def as_vector(self) -> np.ndarray:
        """[T_1, a_1, b_1, ..., T_n, a_n, b_n]."""
        out = np.empty(3 * len(self.thrust))
        out[0::3], out[1::3], out[2::3] = self.thrust, self.alpha, self.beta
        return out


@dataclass(frozen=True)
class AllocationResult:
    """A command, the wrench it produces, and how far that is from the request."""

    command: GeneratorCommand
    forces: np.ndarray  # (n, 3) generator forces in F_B
    wrench: np.ndarray  # (6,) W F
    residual: float  # |W F - u|
    saturated: bool


class Allocator(Protocol):
    """Maps a desired body wrench to generator commands."""

    name: str

    def allocate(self, u: np.ndarray, dt: float) -> AllocationResult:
        """Command for wrench ``u`` (force N, torque N m, F_B); ``dt`` since the last call (s)."""
        ...

    def reset(self, command: GeneratorCommand | None = None) -> None:
        """Forget the previous command (or start from ``command``)."""
        ...


def yaw_rotations(params: PlatformParams) -> np.ndarray:
    """R_z(psi_i) of each generator's yaw offset on the frame (n, 3, 3)."""
    return np.array(
        [
            [[np.cos(p), -np.sin(p), 0.0], [np.sin(p), np.cos(p), 0.0], [0.0, 0.0, 1.0]]
            for p in params.generator.yaw_offsets_rad
        ]
    )


class AllocatorBase(abc.ABC):
    """Geometry shared by the allocators: positions d_i, yaw offsets, W and its pseudo-inverse."""

    name = "base"

    def __init__(self, params: PlatformParams, limits: AllocationLimits | None = None):
        self.params = params
        self.limits = limits or AllocationLimits.from_params(params)
        self.d = params.generator_positions_m()
        self.psi = np.array(params.generator.yaw_offsets_rad)
        self.n = len(self.psi)
        self.Rz = yaw_rotations(params)
        self.W = np.ascontiguousarray(wrench_matrix(self.d))
        self.W_pinv = np.ascontiguousarray(np.linalg.pinv(self.W))
        hover = params.total_mass_kg * params.gravity_m_s2 / self.n
        self.previous = GeneratorCommand(np.full(self.n, hover), np.zeros(self.n), np.zeros(self.n))

    @abc.abstractmethod
    def allocate(self, u: np.ndarray, dt: float) -> AllocationResult:
        """Command for wrench ``u``; each method implements it."""

    @property
    def previous(self) -> GeneratorCommand:
        """The last command (the next call's starting point)."""
        return self._previous

    @previous.setter
    def previous(self, cmd: GeneratorCommand) -> None:
        self._previous = cmd
        self._x = cmd.as_vector()  # [T_1, a_1, b_1, ...], what the compiled steps start from

    def reset(self, command: GeneratorCommand | None = None) -> None:
        """Start from ``command`` (default: hover, gimbals at zero)."""
        hover = self.params.total_mass_kg * self.params.gravity_m_s2 / self.n
        self.previous = command or GeneratorCommand(
            np.full(self.n, hover), np.zeros(self.n), np.zeros(self.n)
        )

    def forces_of(self, cmd: GeneratorCommand) -> np.ndarray:
        """(n, 3) body-frame forces of a command (eq. 2, all generators at once)."""
        return kernels.generator_forces(cmd.thrust, cmd.alpha, cmd.beta, self.Rz)

    def command_of(self, forces: np.ndarray) -> GeneratorCommand:
        """The exact (T, alpha, beta) of each force (inverse of eq. 2), alpha unwrapped next to
        the previous command; of the two gimbal solutions that point the thrust the same way,
        the one nearer the previous command (a zero force keeps the previous angles)."""
        T, a, b = kernels.generator_commands(
            np.ascontiguousarray(forces, dtype=float),
            self.Rz,
            self.previous.alpha,
            self.previous.beta,
        )
        return GeneratorCommand(T, a, b)

    def result(self, cmd: GeneratorCommand, u: np.ndarray, saturated: bool) -> AllocationResult:
        """Package a command with the wrench it makes, and remember it."""
        F = self.forces_of(cmd)
        w = self.W @ F.ravel()
        self.previous = cmd
        return AllocationResult(cmd, F, w, float(np.linalg.norm(w - u)), saturated)
