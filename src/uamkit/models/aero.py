"""Aerodynamics of the platform: each rotor group's jet, the thrust a rotor loses inside another
group's jet (downwash interference), the push of a jet on what it hits, and air drag.

Jet speed after Bauersfeld et al. (2024, arXiv 2403.13321), published as valid from about 2.5
vehicle diameters downstream (nearer, as between neighbouring generators here, it is an
extrapolation): with the induced speed u_h = sqrt(T / (2 rho pi R^2 N)) of a group of N rotors of
radius R giving thrust T, and the distance s along the jet in motor spacings d (s~ = s / d), the
centreline speed is U_c = u_h B_D / (s~ - s_0) and the half-width b = S (s~ - s_0) (in motor
spacings), and at a radial distance r (r~ = r / d) U(r) = U_c / (1 + (sqrt 2 - 1)(r~ / b)^2)^2,
with B_D = 10.11, S = 0.07668, s_0 = -5.817. A rotor inside the jet feels it as inflow along its
own axis, U cos(angle between the source's and its own thrust axes) (the "full form" of the
reference; no gain from a jet that blows against its axis), and keeps T (1 - b_v U_in) of its
thrust (the thrust-loss form of crazyflow's downwash plugin, citing Su et al.; b_v about
0.05-0.07 s/m there, "to be fitted"), the loss clipped to [0, 1]. Jets from several groups add.
A jet pushes on a body it hits with the dynamic pressure's force 1/2 rho C_d A U^2 along the jet.

Drag: each part is a box whose projected area along the air-relative velocity v is
sum_k |e_k . v/|v|| A_k (A_k the faces' areas), with force 1/2 rho C_d A(v) |v| v.

The kernels are compiled (numba): they run at the onboard rate inside the closed loop and in
the downwash-aware allocation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from uamkit.errors import ParameterError

B_D = 10.11
SPREAD = 0.07668
S0 = -5.817
RHO = 1.225  # kg/m^3, air at sea level (ISA)
F1, F2 = "f8[::1]", "f8[:, ::1]"


@dataclass(frozen=True)
class AeroParams:
    """The platform's aerodynamic constants, each with its source (the documentation, the
    simulator's worlds: "Where the constants come from")."""

    rotor_radius_m: float = 0.0381  # estimate: 3-inch propellers fit the 0.055 m rotor arm
    loss_per_speed_s_m: float = 0.06  # b_v: crazyflow's plugin gives 0.05-0.07 s/m
    air_density_kg_m3: float = RHO  # ISA sea level
    # drag boxes (full extents, m) and coefficient: the frame's collision box (platform.toml),
    # a quadcopter's rotor span and height (estimate: 2 x (rotor arm + radius), 0.03 m), the
    # arm's link boxes (platform.toml); C_d of a flat plate / cube, Hoerner (1965): 1.17 / 1.05
    frame_box_m: tuple[float, float, float] = (0.10, 0.10, 0.03)
    generator_box_m: tuple[float, float, float] = (0.19, 0.19, 0.03)
    drag_coefficient: float = 1.1

    def __post_init__(self) -> None:
        for name in ("rotor_radius_m", "air_density_kg_m3", "drag_coefficient"):
            v = getattr(self, name)
            if not (v > 0 and math.isfinite(v)):
                raise ParameterError(name, v, "a positive finite number")
        if not (0 <= self.loss_per_speed_s_m < 1 and math.isfinite(self.loss_per_speed_s_m)):
            raise ParameterError(
                "loss_per_speed_s_m", self.loss_per_speed_s_m, "a number in [0, 1) s/m"
            )
        for name in ("frame_box_m", "generator_box_m"):
            if not all(v > 0 and math.isfinite(v) for v in getattr(self, name)):
                raise ParameterError(name, list(getattr(self, name)), "three positive extents")

    def induced_speed(self, thrust_n: float, rotors: int = 4) -> float:
        """u_h of a group of ``rotors`` giving ``thrust_n`` in total."""
        area = rotors * math.pi * self.rotor_radius_m**2
        return math.sqrt(max(thrust_n, 0.0) / (2 * self.air_density_kg_m3 * area))


@dataclass(frozen=True)
class JetModel:
    """One rotor group's jet: its induced speed and motor spacing; the loss coefficient."""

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


@numba.njit("void(f8[::1], f8[::1], f8, f8, f8[::1], f8[::1])", cache=True)
def add_jet_velocity(
    src: np.ndarray, thrust_axis: np.ndarray, u_h: float, d: float, x: np.ndarray, out: np.ndarray
) -> None:
    """Add to ``out`` the air velocity at ``x`` in the jet of a group at ``src`` whose unit
    thrust axis is ``thrust_axis`` (the jet leaves along minus it), induced speed ``u_h``,
    motor spacing ``d``. (The formula above, written without temporaries: it
    runs hundreds of times per control tick; tests check it against :class:`JetModel`.)"""
    if u_h <= 0.0:
        return
    ax, ay, az = -thrust_axis[0], -thrust_axis[1], -thrust_axis[2]
    rx, ry, rz = x[0] - src[0], x[1] - src[1], x[2] - src[2]
    s = rx * ax + ry * ay + rz * az
    if s <= 0.0:
        return
    px, py, pz = rx - s * ax, ry - s * ay, rz - s * az
    st = s / d - S0
    q = math.sqrt(px * px + py * py + pz * pz) / d / (SPREAD * st)
    shape = 1.0 + (math.sqrt(2.0) - 1.0) * q * q
    speed = u_h * B_D / st / (shape * shape)
    out[0] += speed * ax
    out[1] += speed * ay
    out[2] += speed * az


@numba.njit(f"{F2}({F2}, {F2}, {F1}, {F2}, i8[::1], f8)", cache=True)
def jet_velocity(
    src: np.ndarray,
    thrust_axis: np.ndarray,
    u_h: np.ndarray,
    points: np.ndarray,
    owner: np.ndarray,
    spacing: float,
) -> np.ndarray:
    """Air velocity (m, 3) at ``points`` in the jets of the groups at ``src`` (n, 3) with unit
    thrust axes ``thrust_axis`` (n, 3) and induced speeds ``u_h`` (n,); the jets add; a point
    is outside its own group's jet (``owner[k]``, -1: no group)."""
    out = np.zeros((points.shape[0], 3))
    for k in range(points.shape[0]):
        for i in range(src.shape[0]):
            if owner[k] != i:
                add_jet_velocity(src[i], thrust_axis[i], u_h[i], spacing, points[k], out[k])
    return out


@numba.njit(cache=True)
def _group(forces, i, rho_area, T, axes, u_h):
    """Group ``i``'s thrust, thrust axis and induced speed from its force."""
    f0, f1, f2 = forces[3 * i], forces[3 * i + 1], forces[3 * i + 2]
    T[i] = math.sqrt(f0 * f0 + f1 * f1 + f2 * f2)
    u_h[i] = 0.0
    if T[i] > 1e-9:
        axes[i, 0], axes[i, 1], axes[i, 2] = f0 / T[i], f1 / T[i], f2 / T[i]
        u_h[i] = math.sqrt(T[i] / rho_area)


@numba.njit(cache=True)
def _jets_from(points, i, spacing, axes, u_h, V):
    """V[i, j]: group ``i``'s jet at every other point j (the groups', then the frame's)."""
    for j in range(points.shape[0]):
        V[i, j, 0] = V[i, j, 1] = V[i, j, 2] = 0.0
        if j != i and u_h[i] > 0.0:
            add_jet_velocity(points[i], axes[i], u_h[i], spacing, points[j], V[i, j])


@numba.njit(cache=True)
def _loss_of_pairs(V, T, axes, loss_per_speed, body_weight):
    """The predicted loss from the pairwise jet velocities ``V`` (n, n + 1, 3)."""
    n = T.shape[0]
    total = 0.0
    for j in range(n + 1):
        v0 = v1 = v2 = 0.0
        for i in range(n):
            v0 += V[i, j, 0]
            v1 += V[i, j, 1]
            v2 += V[i, j, 2]
        if j < n:
            inflow = -(v0 * axes[j, 0] + v1 * axes[j, 1] + v2 * axes[j, 2])
            total += T[j] * min(max(loss_per_speed * inflow, 0.0), 1.0)
        else:
            total += body_weight * (v0 * v0 + v1 * v1 + v2 * v2)
    return total


@numba.njit(cache=True)
def _pairs(centres, forces, radius, rho, spacing):
    """The groups' thrusts, axes and induced speeds and every jet at every other point:
    (points (n + 1, 3): the groups', then the frame's at the origin; T; axes; u_h; V)."""
    n = forces.shape[0] // 3
    points = np.zeros((n + 1, 3))
    points[:n] = centres
    rho_area = 2.0 * rho * 4.0 * math.pi * radius * radius
    T, u_h, axes = np.zeros(n), np.zeros(n), np.zeros((n, 3))
    V = np.zeros((n, n + 1, 3))
    for i in range(n):
        _group(forces, i, rho_area, T, axes, u_h)
    for i in range(n):
        _jets_from(points, i, spacing, axes, u_h, V)
    return points, T, axes, u_h, V


@numba.njit("f8(f8[:, ::1], f8[::1], f8, f8, f8, f8, f8)", cache=True)
def predicted_loss(
    centres: np.ndarray,
    forces: np.ndarray,
    radius: float,
    rho: float,
    loss_per_speed: float,
    spacing: float,
    body_weight: float,
) -> float:
    """The thrust (N) the groups at ``centres`` (n, 3) giving ``forces`` (3n,) lose in each
    other's jets, plus ``body_weight`` times the jets' speed squared at the origin (the frame):
    what a downwash-aware allocation keeps small. Any frame (the allocation's body frame)."""
    _, T, axes, _, V = _pairs(centres, forces, radius, rho, spacing)
    return _loss_of_pairs(V, T, axes, loss_per_speed, body_weight)


@numba.njit("f8[::1](f8[:, ::1], f8[::1], f8, f8, f8, f8, f8)", cache=True)
def predicted_loss_gradient(
    centres: np.ndarray,
    forces: np.ndarray,
    radius: float,
    rho: float,
    loss_per_speed: float,
    spacing: float,
    body_weight: float,
) -> np.ndarray:
    """d predicted_loss / d forces (3n,) by forward differences (10 uN: the truncation error,
    about half the step times the curvature, is far below what the allocation resolves). A
    change of group i's force changes only its own jet and its own inflow, so each difference
    recomputes group i's jets at the n other points and reuses the rest (n jet evaluations,
    not n^2)."""
    n = forces.shape[0] // 3
    rho_area = 2.0 * rho * 4.0 * math.pi * radius * radius
    points, T, axes, u_h, V = _pairs(centres, forces, radius, rho, spacing)
    eps = 1e-5
    base = _loss_of_pairs(V, T, axes, loss_per_speed, body_weight)
    g = np.zeros(3 * n)
    f = forces.copy()
    keep_V = np.zeros((n + 1, 3))
    keep_axis = np.zeros(3)
    for i in range(n):
        keep_V[:] = V[i]
        keep_T, keep_u = T[i], u_h[i]
        keep_axis[:] = axes[i]
        for r in range(3):
            k = 3 * i + r
            f[k] = forces[k] + eps
            _group(f, i, rho_area, T, axes, u_h)
            _jets_from(points, i, spacing, axes, u_h, V)
            hi = _loss_of_pairs(V, T, axes, loss_per_speed, body_weight)
            f[k] = forces[k]
            g[k] = (hi - base) / eps
        V[i] = keep_V
        T[i], u_h[i] = keep_T, keep_u
        axes[i] = keep_axis
    return g


@numba.njit("f8[::1](f8[::1], f8[:, ::1], f8, f8, f8)", cache=True)
def twist_pull(forces: np.ndarray, tangents: np.ndarray, weight: float, soft: float, cap: float):
    """-mu_i e_i (e_i . f_i) per group (3n,): ``tangents`` (n, 3) the unit twisting directions
    e_i, mu_i = min(weight (|beta_i| / soft)^4, cap) with sin beta_i = e_i . f_i / |f_i|."""
    n = tangents.shape[0]
    out = np.zeros(3 * n)
    for i in range(n):
        f0, f1, f2 = forces[3 * i], forces[3 * i + 1], forces[3 * i + 2]
        T = math.sqrt(f0 * f0 + f1 * f1 + f2 * f2)
        if T < 1e-9:
            continue
        lx = tangents[i, 0] * f0 + tangents[i, 1] * f1 + tangents[i, 2] * f2
        beta = math.asin(min(max(lx / T, -1.0), 1.0))
        mu = min(weight * (abs(beta) / soft) ** 4, cap)
        for r in range(3):
            out[3 * i + r] = -mu * lx * tangents[i, r]
    return out


@numba.njit(
    "f8[::1](f8[:, ::1], f8[::1], f8, f8, f8, f8, f8, f8, f8, f8[:, ::1], f8, f8, f8)",
    cache=True,
)
def downwash_shift(
    centres: np.ndarray,
    forces: np.ndarray,
    radius: float,
    rho: float,
    loss_per_speed: float,
    spacing: float,
    body_weight: float,
    step: float,
    max_shift: float,
    tangents: np.ndarray,
    twist_weight: float,
    twist_soft: float,
    twist_cap: float,
) -> np.ndarray:
    """The downwash-aware allocation's move of its force target (3n,): ``-step`` times the
    predicted loss's gradient, each group's move at most ``max_shift`` (N), plus the twist pull
    (:func:`twist_pull`); one call per control tick."""
    g = predicted_loss_gradient(centres, forces, radius, rho, loss_per_speed, spacing, body_weight)
    n = forces.shape[0] // 3
    out = twist_pull(forces, tangents, twist_weight, twist_soft, twist_cap)
    for i in range(n):
        norm = math.sqrt(g[3 * i] ** 2 + g[3 * i + 1] ** 2 + g[3 * i + 2] ** 2) * step
        scale = step * min(1.0, max_shift / max(norm, 1e-12))
        for r in range(3):
            out[3 * i + r] -= scale * g[3 * i + r]
    return out


@numba.njit(f"{F1}({F1}, {F2}, {F1}, f8)", cache=True)
def box_drag(v: np.ndarray, R: np.ndarray, face_areas: np.ndarray, k: float) -> np.ndarray:
    """Drag force (world frame) on a box of rotation ``R`` with face areas (A_x, A_y, A_z) in
    air moving at ``v`` relative to it: k A(v) |v| v with k = rho C_d / 2 (along v)."""
    speed = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    out = np.zeros(3)
    if speed < 1e-9:
        return out
    area = 0.0
    for a in range(3):
        area += abs(R[0, a] * v[0] + R[1, a] * v[1] + R[2, a] * v[2]) / speed * face_areas[a]
    f = k * area * speed
    for r in range(3):
        out[r] = f * v[r]
    return out


def face_areas(box: tuple[float, float, float] | np.ndarray) -> np.ndarray:
    """(A_x, A_y, A_z): the areas of a box's faces normal to its x, y and z axes."""
    a, b, c = (float(x) for x in box)
    return np.array([b * c, a * c, a * b])


def motor_spacing(rotor_arm_m: float) -> float:
    """d: the distance between neighbouring motors of an "x" quadcopter with this rotor arm."""
    return math.sqrt(2.0) * rotor_arm_m
