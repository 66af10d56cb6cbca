"""The jet of a rotor group and the thrust another loses in it (aerodynamic interference).

Jet speed after Bauersfeld et al. (2024, arXiv 2403.13321), valid from about 2.5 vehicle
diameters downstream: with the hover induced speed u_h = sqrt(m g / (2 rho pi R^2 N)) of a
vehicle of mass m with N rotors of radius R, and the distance s along the jet in motor spacings
d (s~ = s / d), the centreline speed is U_c = u_h B_D / (s~ - s_0) and the half-width
b = S (s~ - s_0) (in motor spacings), and at a radial distance r (r~ = r / d)
U(r) = U_c / (1 + (sqrt 2 - 1)(r~ / b)^2)^2, with B_D = 10.11, S = 0.07668, s_0 = -5.817.
A rotor group inside another's jet keeps T (1 - b_v U) of its thrust (the thrust-loss form of
crazyflow's downwash plugin, citing Su et al.; b_v about 0.05-0.07 s/m, to be fitted), the
loss clipped to [0, 1].

Not yet wired into the closed loop (the disturbance world of the simulator is open work).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

B_D = 10.11
SPREAD = 0.07668
S0 = -5.817
RHO = 1.225  # kg/m^3, air at sea level


@dataclass(frozen=True)
class JetModel:
    """One rotor group's jet: its hover induced speed and motor spacing; the loss coefficient."""

    hover_speed: float  # u_h, m/s
    spacing: float  # d, m
    loss_per_speed: float = 0.06  # b_v, s/m

    @classmethod
    def of(cls, mass_kg: float, g: float, rotor_radius_m: float, rotors: int, spacing_m: float):
        """The jet of a group of ``rotors`` carrying ``mass_kg`` in hover."""
        u_h = math.sqrt(mass_kg * g / (2 * RHO * math.pi * rotor_radius_m**2 * rotors))
        return cls(u_h, spacing_m)

    def centreline(self, s: np.ndarray) -> np.ndarray:
        """U_c at distances ``s`` (m) along the jet (0 upstream of its source)."""
        st = np.asarray(s, dtype=float) / self.spacing
        return np.where(st > 0, self.hover_speed * B_D / (st - S0), 0.0)

    def half_width(self, s: np.ndarray) -> np.ndarray:
        """b at distances ``s`` (m), in metres."""
        return SPREAD * (np.asarray(s, dtype=float) / self.spacing - S0) * self.spacing

    def speed_at(self, source: np.ndarray, axis: np.ndarray, points: np.ndarray) -> np.ndarray:
        """Jet speed at ``points`` (n, 3) of a jet leaving ``source`` along unit ``axis``."""
        rel = np.atleast_2d(points) - source
        s = rel @ axis
        r = np.linalg.norm(rel - np.outer(s, axis), axis=1)
        b = self.half_width(np.maximum(s, 0.0)) / self.spacing
        shape = (1 + (math.sqrt(2) - 1) * (r / self.spacing / b) ** 2) ** 2
        return np.where(s > 0, self.centreline(s) / shape, 0.0)

    def kept_thrust(self, speed: np.ndarray) -> np.ndarray:
        """The share of its thrust a rotor group keeps in a jet of ``speed`` (m/s)."""
        return 1.0 - np.clip(self.loss_per_speed * np.asarray(speed, dtype=float), 0.0, 1.0)
