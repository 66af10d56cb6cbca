"""The platform dynamics of Sec. III: flying vehicle (eq. 1), thrust wrench (eq. 2), arm (eq. 3)."""

from uamkit.dynamics.manipulator import ManipulatorDynamics
from uamkit.dynamics.vehicle import MassProperties, VehicleDynamics
from uamkit.dynamics.wrench import (
    generator_angles,
    generator_force,
    generator_rotation,
    wrench,
    wrench_jacobians,
    wrench_matrix,
)

__all__ = [
    "ManipulatorDynamics",
    "MassProperties",
    "VehicleDynamics",
    "generator_angles",
    "generator_force",
    "generator_rotation",
    "wrench",
    "wrench_jacobians",
    "wrench_matrix",
]
