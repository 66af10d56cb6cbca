"""Control allocation: from a desired body wrench u to each generator's (T_i, alpha_i, beta_i).

One small base (:mod:`.base`) and one file per method: the plain pseudo-inverse baseline, the
nullspace-based method (exact wrench under thrust and gimbal range and rate limits), and a
downwash-aware variant that keeps every jet away from the other generators and the frame.
"""

from collections.abc import Callable

from uamkit.control.allocation.base import (
    AllocationLimits,
    AllocationResult,
    Allocator,
    AllocatorBase,
    GeneratorCommand,
)
from uamkit.control.allocation.downwash import DownwashAwareAllocator
from uamkit.control.allocation.nullspace import NullspaceAllocator
from uamkit.control.allocation.pseudoinverse import PseudoInverseAllocator
from uamkit.models.params import PlatformParams

ALLOCATORS: dict[str, Callable[[PlatformParams], AllocatorBase]] = {
    "pseudoinverse": PseudoInverseAllocator,
    "nullspace": NullspaceAllocator,
    "downwash": DownwashAwareAllocator,
}

__all__ = [
    "ALLOCATORS",
    "AllocationLimits",
    "AllocationResult",
    "Allocator",
    "DownwashAwareAllocator",
    "GeneratorCommand",
    "NullspaceAllocator",
    "PseudoInverseAllocator",
]
