"""What the world does to the platform besides gravity and contacts: the generators' jets on
one another (thrust lost) and on the frame and the arm (pushed), the wind's drag, rotor faults
and the plant's per-rotor mismatch, applied to MuJoCo.

The rotors' effectiveness enters as their actuators' gear (thrust and yaw torque scale
together), the forces as ``xfrc_applied`` at the bodies' centres of mass. Everything per tick is
three compiled calls, at the remote-PC rate (100 Hz: the jets and the drag follow the body's
motion and the rotors' 30 ms lag, both slower than that; the turbulence is sampled at that rate).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from uamkit.models import aero
from uamkit.models.mjcf import rotor_actuator_name
from uamkit.models.params import PlatformParams
from uamkit.records import compiled
from uamkit.sim.config import SimConfig
from uamkit.sim.disturbances import RealizedMismatch
from uamkit.sim.wind import DrydenTurbulence
from uamkit.sim.world import SimWorld

WIND_HZ = 100  # turbulence samples per second (zero-order hold between them)
MIN_AIRSPEED_M_S = 1.0  # Dryden's filters need an airspeed; hovering in still air uses this


class Rotors(NamedTuple):
    """The plant's rotors in MuJoCo: each one's site and actuator, and its gear with the
    mismatch drawn (16, 6)."""

    sites: np.ndarray
    actuators: np.ndarray
    gear0: np.ndarray


class AirModel(NamedTuple):
    """The air: the rotors' radius (m) and the density (kg/m^3), whether the generators' jets
    interact (and how much thrust a rotor loses per m/s of inflow), the rotors' spacing, drag in
    the wind, the jets' forces on the frame and the arm, and the drag's factor (rho c_d / 2)."""

    radius: float
    rho: float
    interaction: bool
    loss_per_speed: float
    spacing: float
    drag: bool
    jet_forces: bool
    drag_k: float


class DragBodies(NamedTuple):
    """The bodies that feel the air: their ids, face areas (k, 3), whether the jets reach
    them, the free joint's first velocity and the body frame's id."""

    bodies: np.ndarray
    areas: np.ndarray
    in_jets: np.ndarray
    free_v: int
    base: int


class Jets(NamedTuple):
    """Each rotor group's centre, unit thrust axis and induced speed, now."""

    centres: np.ndarray
    axes: np.ndarray
    u_h: np.ndarray


@numba.njit(cache=True)
def _jets(mj, rot, air):
    """:class:`Jets` from MuJoCo's ``mj`` = (site_xpos, site_xmat, actuator_force, gear): each
    rotor group's centre, unit thrust axis and induced speed (from its thrust now)."""
    site_xpos, site_xmat, act_force, gear = mj
    sites, rotors = rot.sites, rot.actuators
    n_grp = sites.shape[0] // 4
    centres = np.zeros((n_grp, 3))
    axes = np.zeros((n_grp, 3))
    u_h = np.zeros(n_grp)
    area = 4.0 * math.pi * air.radius * air.radius
    for g in range(n_grp):
        T = 0.0
        for k in range(4):
            s = sites[4 * g + k]
            for c in range(3):
                centres[g, c] += 0.25 * site_xpos[s, c]
            T += act_force[rotors[4 * g + k]] * gear[rotors[4 * g + k], 2]
        s = sites[4 * g]
        axes[g, 0], axes[g, 1], axes[g, 2] = site_xmat[s, 2], site_xmat[s, 5], site_xmat[s, 8]
        u_h[g] = math.sqrt(max(T, 0.0) / (2.0 * air.rho * area))
    return centres, axes, u_h


@numba.njit(cache=True)
def _rotor_gains(mj, rot, fault, jets, air, out_loss):
    """Each rotor's gear (in ``mj``'s gear): mismatch x fault x the share kept in the other
    groups' jets; ``out_loss`` (n_groups + 2): each group's share of thrust lost, then the
    lost and the total thrust (N)."""
    site_xpos, _, act_force, gear = mj
    sites, rotors, gear0 = rot
    centres, axes, u_h = jets
    n_grp = centres.shape[0]
    lost_total, thrust_total = 0.0, 0.0
    v = np.zeros(3)
    for g in range(n_grp):
        lost_g, thrust_g = 0.0, 0.0
        for k in range(4):
            r = 4 * g + k
            kept = 1.0
            if air.interaction:
                v[:] = 0.0
                for i in range(n_grp):
                    if i != g:
                        aero.add_jet_velocity(
                            centres[i], axes[i], u_h[i], air.spacing, site_xpos[sites[r]], v
                        )
                inflow = -(v[0] * axes[g, 0] + v[1] * axes[g, 1] + v[2] * axes[g, 2])
                kept = 1.0 - min(max(air.loss_per_speed * inflow, 0.0), 1.0)
            for c in range(6):
                gear[rotors[r], c] = gear0[r, c] * kept * fault[r]
            T_r = act_force[rotors[r]] * gear0[r, 2] * fault[r]
            lost_g += (1.0 - kept) * T_r
            thrust_g += T_r
        out_loss[g] = lost_g / thrust_g if thrust_g > 1e-9 else 0.0
        lost_total += lost_g
        thrust_total += thrust_g
    out_loss[n_grp] = lost_total
    out_loss[n_grp + 1] = thrust_total


@numba.njit(cache=True)
def _body_forces(mj, bodies, wind, jets, air):
    """Drag in the air at each body of ``mj`` = (qvel, xpos, xmat, xfrc_applied): the wind
    relative to the body's motion (``air.drag``) plus, on the frame and the arm
    (``air.jet_forces``), the generators' jets; written to ``xfrc_applied``."""
    qvel, xpos, xmat, xfrc = mj
    free_v, base = bodies.free_v, bodies.base
    centres, axes, u_h = jets
    omega = np.zeros(3)
    for r in range(3):
        for c in range(3):
            omega[r] += xmat[base, 3 * r + c] * qvel[free_v + 3 + c]
    rel = np.zeros(3)
    flow = np.zeros(3)
    for b in range(bodies.bodies.shape[0]):
        body = bodies.bodies[b]
        flow[:] = 0.0
        if air.drag:
            for c in range(3):
                rel[c] = xpos[body, c] - xpos[base, c]
            flow[0] = wind[0] - qvel[free_v] - (omega[1] * rel[2] - omega[2] * rel[1])
            flow[1] = wind[1] - qvel[free_v + 1] - (omega[2] * rel[0] - omega[0] * rel[2])
            flow[2] = wind[2] - qvel[free_v + 2] - (omega[0] * rel[1] - omega[1] * rel[0])
        if air.jet_forces and bodies.in_jets[b]:
            for i in range(centres.shape[0]):
                aero.add_jet_velocity(centres[i], axes[i], u_h[i], air.spacing, xpos[body], flow)
        f = aero.box_drag(flow, xmat[body].reshape(3, 3).copy(), bodies.areas[b], air.drag_k)
        for c in range(3):
            xfrc[body, c] = f[c]


class Environment:
    """The world's effects on the platform, for one run."""

    def __init__(
        self,
        world: SimWorld,
        nominal: PlatformParams,
        plant: RealizedMismatch,
        cfg: SimConfig,
        duration_s: float,
        rng: np.random.Generator,
    ):
        m = world.model
        g = nominal.generator
        self.cfg, self.m = cfg, m
        names = [rotor_actuator_name(i, k) for i in range(nominal.n_generators) for k in range(4)]
        self.rotors = np.array([m.actuator(n).id for n in names], dtype=np.int64)
        self.sites = np.array([m.site(n).id for n in names], dtype=np.int64)
        gear0 = m.actuator_gear[self.rotors].copy()
        gear0[:, 2] *= plant.thrust_gain
        gear0[:, 5] *= plant.thrust_gain * plant.torque_gain
        self.gear0 = np.ascontiguousarray(gear0)
        self.faults = cfg.faults.rotors
        self.fault = np.ones(len(names))
        base = int(m.body("base_link").id)
        gen_bodies = [int(m.site_bodyid[self.sites[4 * i]]) for i in range(nominal.n_generators)]
        arm_bodies = [int(m.body(f"arm_link_{k + 1}").id) for k in range(len(nominal.arm.joints))]
        self.base, self.free_v = base, int(m.joint("base_link_free").dofadr[0])
        self.drag_bodies = np.array([base, *gen_bodies, *arm_bodies], dtype=np.int64)
        boxes = [
            aero.AeroParams().frame_box_m,
            *[aero.AeroParams().generator_box_m] * len(gen_bodies),
            *[j.collision_box_m for j in nominal.arm.joints],
        ]
        self.drag_areas = np.array([aero.face_areas(b) for b in boxes])
        self.jet_bodies = np.array([b not in gen_bodies for b in self.drag_bodies])
        air = cfg.interaction.aero()
        self.k_drag = 0.5 * air.air_density_kg_m3 * cfg.wind.drag_coefficient
        self.air = air
        self.spacing = aero.motor_spacing(g.rotor_arm_m)
        # the compiled steps' bundles
        self.rotor_bundle = Rotors(self.sites, self.rotors, self.gear0)
        inter = cfg.interaction
        self.air_model = AirModel(
            float(air.rotor_radius_m),
            float(air.air_density_kg_m3),
            bool(inter.enabled),
            float(air.loss_per_speed_s_m),
            float(self.spacing),
            bool(cfg.wind.drag),
            bool(inter.enabled and inter.jet_forces),
            float(self.k_drag),
        )
        self.drag = DragBodies(
            self.drag_bodies, self.drag_areas, self.jet_bodies, self.free_v, self.base
        )
        self.loss = np.zeros(nominal.n_generators + 2)
        self.wind_now = np.zeros(3)
        # the kernels compiled for these bundles, called without numba's dispatch
        d = world.data
        rotor_mj = (d.site_xpos, d.site_xmat, d.actuator_force, m.actuator_gear)
        body_mj = (d.qvel, d.xpos, d.xmat, d.xfrc_applied)
        jets = (np.zeros((nominal.n_generators, 3)),) * 2 + (np.zeros(nominal.n_generators),)
        self._jets = compiled(_jets, rotor_mj, self.rotor_bundle, self.air_model)
        self._rotor_gains = compiled(
            _rotor_gains, rotor_mj, self.rotor_bundle, self.fault, jets, self.air_model, self.loss
        )
        self._body_forces = compiled(
            _body_forces, body_mj, self.drag, self.wind_now, jets, self.air_model
        )
        m.actuator_gear[self.rotors] = self.gear0  # the plant's own rotors
        self.active = bool(cfg.interaction.enabled or cfg.wind.drag or self.faults)
        self.wind = self._wind_series(duration_s, rng)

    def _wind_series(self, duration_s: float, rng: np.random.Generator) -> np.ndarray:
        """The wind at WIND_HZ over the run (n, 3): mean, turbulence and gusts, world frame."""
        w = self.cfg.wind
        n = math.ceil(duration_s * WIND_HZ) + 2
        series = np.tile(np.asarray(w.mean_m_s, dtype=float), (n, 1))
        params = w.dryden()
        if params is not None:
            mean = np.asarray(w.mean_m_s, dtype=float)
            horizontal = np.array([mean[0], mean[1], 0.0])
            speed = float(np.linalg.norm(horizontal))
            x = horizontal / speed if speed > 1e-6 else np.array([1.0, 0.0, 0.0])
            frame = np.column_stack([x, np.cross([0.0, 0.0, 1.0], x), [0.0, 0.0, 1.0]])
            airspeed = max(float(np.linalg.norm(mean)), MIN_AIRSPEED_M_S)
            gusts = DrydenTurbulence(params, airspeed, 1.0 / WIND_HZ, rng).sample(n)
            series += gusts @ frame.T
        for gust in w.gusts:
            series += np.array([gust.at(k / WIND_HZ) for k in range(n)])
        return series

    def update(self, d, t: float) -> None:
        """Apply the world's effects at time ``t`` to MuJoCo's data ``d``."""
        self.wind_now = self.wind[min(int(t * WIND_HZ), len(self.wind) - 1)]
        if not self.active:
            return
        for f in self.faults:
            if t >= f.start_s:
                self.fault[4 * f.generator + f.rotor] = 1.0 - f.loss
        air, rotors = self.air_model, self.rotor_bundle
        rotor_mj = (d.site_xpos, d.site_xmat, d.actuator_force, self.m.actuator_gear)
        jets = self._jets(rotor_mj, rotors, air)
        self._rotor_gains(rotor_mj, rotors, self.fault, jets, air, self.loss)
        body_mj = (d.qvel, d.xpos, d.xmat, d.xfrc_applied)
        self._body_forces(body_mj, self.drag, self.wind_now, jets, air)
