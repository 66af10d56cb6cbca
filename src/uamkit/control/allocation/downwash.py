"""Downwash-aware allocation: the nullspace method pulled away from the thrust the generators
would lose in each other's jets.

The paper's downwash-aware allocation keeps each generator's jet off the other modules while
the wrench stays exact (Su et al., IROS 2022; its equations are not published in full, so
this is a reconstruction). Here the jets are those of the simulator's model (:mod:`uamkit.models.aero`, the same constants): at the
previous command's forces F0 the thrust predicted lost to interference, plus the frame's share
of the jets' push, L(F), is linearized, and the nullspace allocation's pull toward the
least-norm forces is moved down its gradient,

    F_target = W^+ u - (w / (2 lam)) grad L(F0)     (each generator's shift at most ``max_shift_n``)

so that the quadratic programme trades interference against the distance from the least-norm
forces, inside the same thrust and gimbal rate and range limits, the wrench still exact. The
cost is smooth where the jets' edges are (the jet's radial profile), so the forces move away
gradually as the body tilts and the generators come to stand above one another, instead of
switching at a cone's edge (an earlier version kept the jets out of 30-degree cones as
constraints; passing 90 degrees of tilt they switched two generators off within one tick).
"""

from __future__ import annotations

import numpy as np

from uamkit.control.allocation import kernels
from uamkit.control.allocation.base import AllocationLimits
from uamkit.control.allocation.nullspace import NullspaceAllocator
from uamkit.errors import ParameterError
from uamkit.models import aero
from uamkit.models.params import PlatformParams
from uamkit.records import pack

# w and the cap: measured on the three shipped tasks in the default world (the documentation: the simulator's worlds): 0.1-0.3
# halve nothing, 1 leaves a third of the nullspace allocation's loss, 3 a fifth
LOSS_WEIGHT = 3.0  # w: squared newtons of force distance traded per newton of thrust lost
MAX_SHIFT_N = 3.0  # the most a generator's target force moves for the jets (N)
TWIST_WEIGHT = 0.3  # the twist pull's share of the force at TWIST_SOFT_RAD
TWIST_WEIGHT_MAX = 1.0
TWIST_SOFT_RAD = 0.9  # the planner's twist limit on the shipped tasks


class DownwashAwareAllocator(NullspaceAllocator):
    """Nullspace allocation that steers the jets off the other generators and the frame."""

    name = "downwash"

    def __init__(
        self,
        params: PlatformParams,
        limits: AllocationLimits | None = None,
        air: aero.AeroParams | None = None,
        loss_weight: float = LOSS_WEIGHT,
        max_shift_n: float = MAX_SHIFT_N,
    ):
        super().__init__(params, limits)
        if not (loss_weight >= 0 and np.isfinite(loss_weight)):
            raise ParameterError("loss_weight", loss_weight, "a non-negative number")
        self.air = air or aero.AeroParams()
        self.loss_weight, self.max_shift_n = loss_weight, max_shift_n
        self.centres = np.ascontiguousarray(self.d, dtype=float)
        self.tangents = np.ascontiguousarray(self.Rz[:, :, 0])  # each generator's twist axis
        self.spacing = aero.motor_spacing(params.generator.rotor_arm_m)
        # the frame's share: the push of a jet of speed U on it is about k U^2 (N)
        area_z = aero.face_areas(self.air.frame_box_m)[2]
        self.body_weight = 0.5 * self.air.air_density_kg_m3 * self.air.drag_coefficient * area_z
        a = self.air  # the jet model's constants, in aero's order
        jet = (a.rotor_radius_m, a.air_density_kg_m3, a.loss_per_speed_s_m, self.spacing)
        self._jet_args = (*jet, self.body_weight)
        # the compiled step shifts its target the same way (target_shift)
        self._compiled_shift = type(self).target_shift is DownwashAwareAllocator.target_shift
        self._downwash = self._compiled_shift
        names = kernels.JET.names or ()
        jet_bundle = pack(kernels.JET, **dict(zip(names, self._jet_args, strict=True)))
        self._jets = (self.centres, self.tangents, jet_bundle)
        shift = {
            "shift_step": self.loss_weight / (2.0 * self.force_weight),
            "max_shift": self.max_shift_n,
            "twist_weight": TWIST_WEIGHT,
            "twist_soft": TWIST_SOFT_RAD,
            "twist_cap": TWIST_WEIGHT_MAX,
        }
        for name, value in shift.items():
            self._params[name] = value

    def predicted_loss(self, forces: np.ndarray) -> float:
        """L(F): thrust lost to the other generators' jets plus the frame's push (N)."""
        return aero.predicted_loss(
            self.centres, np.ascontiguousarray(forces, dtype=float).ravel(), *self._jet_args
        )

    def target_shift(self, F0: np.ndarray) -> np.ndarray:
        """-(w / 2 lam) grad L(F0), each generator's at most ``max_shift_n``, plus a pull of each
        generator's force off its twisting direction that grows as the twist nears its limit:
        -mu_i e_i (e_i . f_i), e_i the generator's tangential axis, mu_i = TWIST_WEIGHT
        (|beta_i| / TWIST_SOFT_RAD)^4, at most TWIST_WEIGHT_MAX (so the nullspace is spent on
        keeping the twists away from the gimbal singularity before the hard limit binds). The
        compiled allocation step computes the same with the same settings (``_params``)."""
        p = self._params[0]
        F = np.ascontiguousarray(F0, dtype=float)
        step, cap = float(p["shift_step"]), float(p["max_shift"])
        twist = (float(p["twist_weight"]), float(p["twist_soft"]), float(p["twist_cap"]))
        return aero.downwash_shift(
            self.centres, F, *self._jet_args, step, cap, self.tangents, *twist
        )
