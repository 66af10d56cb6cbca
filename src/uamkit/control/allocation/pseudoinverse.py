"""The baseline: least-norm forces F = W^+ u, each turned into (T, alpha, beta), thrust clipped."""

from __future__ import annotations

import numpy as np

from uamkit.control.allocation.base import AllocationResult, AllocatorBase, GeneratorCommand


class PseudoInverseAllocator(AllocatorBase):
    """F = W^+ u; thrust saturated at the limits (which then breaks W F = u)."""

    name = "pseudoinverse"

    def allocate(self, u: np.ndarray, dt: float) -> AllocationResult:
        """Least-norm allocation of ``u``."""
        F = (self.W_pinv @ np.asarray(u, dtype=float)).reshape(self.n, 3)
        cmd = self.command_of(F)
        lim = self.limits
        T = np.clip(cmd.thrust, lim.thrust_min_n, lim.thrust_max_n)
        r = lim.gimbal_range_rad
        rb = min(r, lim.twist_limit_rad)
        a, b = np.clip(cmd.alpha, -r, r), np.clip(cmd.beta, -rb, rb)
        saturated = bool(np.any(cmd.thrust != T) or np.any(a != cmd.alpha) or np.any(b != cmd.beta))
        return self.result(GeneratorCommand(T, a, b), u, saturated)
