"""Downwash-aware allocation: the nullspace method with each jet kept out of cones around the
directions toward the other generators and the central frame.

A reconstruction (REFERENCE.md: the published equations were not available). Generator i's jet
leaves along -f_i/|f_i|; for every direction e from it toward another generator or the frame
the allocation keeps  -f_i . e <= cos(theta) |f_i|  (the jet at least theta away from e),
linearized at the previous command as a soft constraint of the QP, so that downwash does not hit
the other modules while thrust efficiency stays high.
"""

from __future__ import annotations

import math

import numpy as np

from uamkit.control.allocation.base import AllocationLimits, GeneratorCommand
from uamkit.control.allocation.nullspace import NullspaceAllocator
from uamkit.errors import ParameterError
from uamkit.models.params import PlatformParams

DEFAULT_CONE_HALF_ANGLE_RAD = math.radians(30.0)


class DownwashAwareAllocator(NullspaceAllocator):
    """Nullspace allocation with jet exclusion cones (half-angle ``cone_half_angle_rad``)."""

    name = "downwash"
    # lighter gimbal-step costs than the plain method's: with its cone rows, heavy step costs
    # lose the light-bulb flip on every noise seed tried (measured, README)
    step_weight = np.array([0.01, 1.0, 1.0])
    force_weight = 1.0

    def __init__(
        self,
        params: PlatformParams,
        limits: AllocationLimits | None = None,
        cone_half_angle_rad: float = DEFAULT_CONE_HALF_ANGLE_RAD,
    ):
        super().__init__(params, limits)
        if not 0.0 < cone_half_angle_rad < math.pi / 2:
            raise ParameterError(
                "cone_half_angle_rad", cone_half_angle_rad, "an angle in (0, pi/2) rad"
            )
        self.cos_cone = math.cos(cone_half_angle_rad)
        self.cones: list[tuple[int, np.ndarray]] = []  # (generator, unit direction to protect)
        for i in range(self.n):
            for j in range(self.n):
                if j != i:
                    e = self.d[j] - self.d[i]
                    self.cones.append((i, e / np.linalg.norm(e)))
            e = -self.d[i]
            self.cones.append((i, e / np.linalg.norm(e)))

    def cone_rows(
        self, F0: np.ndarray, J: np.ndarray, cmd: GeneratorCommand
    ) -> tuple[np.ndarray, np.ndarray]:
        """-e . (f0 + J d) - cos(theta) (T0 + dT) <= 0 for every (generator, direction)."""
        G = np.zeros((len(self.cones), 3 * self.n))
        h = np.zeros(len(self.cones))
        for r, (i, e) in enumerate(self.cones):
            sl = slice(3 * i, 3 * i + 3)
            G[r, sl] = -e @ J[sl, sl]
            G[r, 3 * i] -= self.cos_cone
            h[r] = e @ F0[sl] + self.cos_cone * cmd.thrust[i]
        return G, h

    def jet_margins(self, forces: np.ndarray) -> np.ndarray:
        """cos(theta) - cos(angle between jet and protected direction), per cone (>= 0: outside)."""
        out = []
        for i, e in self.cones:
            f = forces[i]
            T = np.linalg.norm(f)
            out.append(self.cos_cone - (-f @ e) / T if T > 1e-9 else self.cos_cone)
        return np.array(out)
