"""High-level flight control (Sec. V-A, eqs. 11-14): feedback linearization of eq. (1).

    u_v = dv_r + K_v1 e_v + K_v2 e_p + K_v3 int e_p
    u_w = dw_r + K_w1 e_w + K_w2 e_th + K_w3 int e_th
    u_d = [ m R^T (u_v + g z_W) ;  J(q_M) u_w - (tau_g(q_M, R) - w x J w) ]

with e_p = p_r - p, e_v = v_r - v, e_th = 1/2 [R^T R_r - R_r^T R]_v, e_w = R^T R_r w_r - w.
The error dynamics are the stable third-order systems of eq. (14). (The paper prints
u_v - g z with z pointing down; with z up, as here, the weight is compensated by + g z.)

Beyond the paper: an external-force observer (the momentum observer of aerial manipulation,
e.g. Ruggiero et al., ICRA 2014, on the translational dynamics only). Its estimate f_e of the
force that the model does not explain (wind, a payload, the plant's mass and thrust errors)
follows the true one through a first-order filter,

    f_e = K_o ( m v - m v_0 - int (R f_a - m g z_W + f_e) dt ),   so  df_e/dt = K_o (f - f_e),

with f_a the commanded body force as the platform applies it (the command through a first-order
lag standing for the link delay and the motors), and u_v is reduced by f_e / m. The integral of
eq. (11) only cancels a constant force, slowly (its pole is at -0.54 rad/s); the observer
cancels a gusting one within its bandwidth (default 3 rad/s), which is what wind is to a hovering
platform (the Dryden spectrum of a 2 m/s wind has its corner below 1 rad/s). It acts in full
up to 30 degrees of tilt and is faded out by 60 (in the flips the gimbals' slew makes the
applied force lag the command, which the lag above does not model), and at any tilt where the
reference is still (turning slower than ``observer_still_rad_s``, faded out by
``observer_turning_rad_s``: a hold on the body's side or upside down, as the light bulb's
insertion ends, is no flip). As its share changes, the position integral hands over what it
had taken up of the same force, so that the force compensated does not jump. A state that is
not measured (``fresh`` False: a motion-capture frame lost, the pose predicted from the last
one at its velocity) is not taken as a measurement: the momentum is predicted with the
estimate held, and the next frame corrects it for the whole gap (a predicted velocity held
while the body accelerates under its own command reads that command as a push from outside).
Off with ``observer_bandwidth_rad_s = 0``.

Tilted on its side, the attitude loop has less margin: the quadcopters turn their gimbals
through large angles for a small change of the body's torque, at their slew rate and behind the
link's delay. K_w1 and K_w2 are scaled down to ``tilted_attitude_scale`` (0.7) as the body's
tilt from upright goes from 50 to 70 degrees (linearly in its cosine; the integral's K_w3 is
not): in the cabinet family's ``moderate`` campaign five flights were lost at the shelf, 70
degrees over, in an oscillation of the gimbals' commands that grew over seconds until rotors
saturated; with the scaling all five fly (the documentation: control).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Protocol

import numba
import numpy as np
import pinocchio as pin

from uamkit.dynamics.vehicle import VehicleDynamics
from uamkit.errors import ParameterError
from uamkit.models.platform import PlatformModel
from uamkit.records import bundle, compiled, pack

PAYLOAD_RAMP_S = 0.3  # a held object's share of the model comes in (and goes out) over this


@dataclass(frozen=True)
class FlightGains:
    """Diagonal gains of eq. (12) (per axis; 1/s^2 etc.). Defaults: the error dynamics of
    eq. (14) have a pole pair near -3.9 +- 1.9j rad/s and a slow integrator pole (-0.54) for
    position, poles at -7.2, -2.8 and -2.0 for attitude; chosen for 100 Hz with 20 ms delay
    (the attitude loop is limited by how fast the quadcopters turn their gimbals; faster
    position poles or attitude gains upset the flips, see the documentation: control)."""

    k_v1: float = 8.25  # velocity error, 1/s
    k_v2: float = 22.7  # position error, 1/s^2
    k_v3: float = 10.0  # integral of the position error, 1/s^3
    k_w1: float = 12.0
    k_w2: float = 40.0
    k_w3: float = 40.0
    integral_limit: float = 0.5  # clamp of each integral (m s or rad s)
    # K_w1 and K_w2 scaled down to tilted_attitude_scale as the body's tilt from upright goes
    # from tilted_from_rad to tilted_full_rad (the module docstring: tilted on its side)
    tilted_attitude_scale: float = 0.7
    tilted_from_rad: float = 0.873  # 50 deg
    tilted_full_rad: float = 1.222  # 70 deg
    # the external-force observer (module docstring): bandwidth (0: off), the lag it assumes
    # from command to force (the 20 ms link delay and the motors), its clamp (share of weight)
    observer_bandwidth_rad_s: float = 3.0
    observer_lag_s: float = 0.03
    observer_limit_weight: float = 0.4
    # at any tilt, the observer is used in full while the reference turns slower than
    # observer_still_rad_s, and faded out as it turns at up to observer_turning_rad_s (the
    # module docstring: the observer)
    observer_still_rad_s: float = 0.05
    observer_turning_rad_s: float = 0.2

    def __post_init__(self) -> None:
        # the two fades divide by the width of their band
        for low, high in (
            ("tilted_from_rad", "tilted_full_rad"),
            ("observer_still_rad_s", "observer_turning_rad_s"),
        ):
            a, b = getattr(self, low), getattr(self, high)
            if not a < b:
                raise ParameterError(low, a, f"below {high} ({b})")


# eq. (12)'s gains and the observer's settings as the compiled step takes them: FlightGains'
# fields, and whether the integrals advance (1; 0: held, while the gripper holds the platform
# to the world, see FlightController.set_anchored)
FLIGHT_GAINS, FLIGHT_GAINS_T = bundle(
    *(f.name for f in dataclasses.fields(FlightGains)), "integrating"
)
_F1, _F2 = numba.float64[::1], numba.float64[:, ::1]
_REF_T = numba.types.Tuple((_F1, _F1, _F1, _F2, _F1, _F1))  # p, v, a, R, w, dw
_STATE_T = numba.types.Tuple((_F1, _F1, _F2, _F1))  # p, v, R, w
_KEPT_T = numba.types.UniTuple(_F1, 3)  # the position and attitude integrals, the observer


class SampledFlightReference(Protocol):
    """A flight reference sampled at uniformly spaced times ``t`` (K,): per row the body's
    position, velocity and acceleration (K, 3), rotation (K, 3, 3), body rates and their
    derivative (K, 3), and the planning joints (K, n), the virtual base first
    (:class:`uamkit.sim.reference.FlightSamples`)."""

    @property
    def t(self) -> np.ndarray: ...
    @property
    def q(self) -> np.ndarray: ...
    @property
    def p(self) -> np.ndarray: ...
    @property
    def v(self) -> np.ndarray: ...
    @property
    def a(self) -> np.ndarray: ...
    @property
    def R(self) -> np.ndarray: ...
    @property
    def w(self) -> np.ndarray: ...
    @property
    def dw(self) -> np.ndarray: ...


@dataclass(frozen=True)
class FlightReference:
    """Reference of the body frame at one instant (world position, body angular rates)."""

    p: np.ndarray
    v: np.ndarray
    a: np.ndarray
    R: np.ndarray
    w: np.ndarray  # body frame
    dw: np.ndarray  # body frame


class FlightController:
    """Eqs. (11)-(13); ``update`` once per high-level period."""

    def __init__(self, platform: PlatformModel, gains: FlightGains | None = None):
        self.gains = gains or FlightGains()
        self.dynamics = VehicleDynamics(platform)
        self.g = platform.params.gravity_m_s2
        self.int_p = np.zeros(3)
        self.int_th = np.zeros(3)
        self.kernel_gains = pack(FLIGHT_GAINS, **dataclasses.asdict(self.gains), integrating=1.0)
        # the observer's state: [f_e (3), momentum integral (3), applied force (3, F_B),
        # commanded force (3, F_B), the share of f_e compensated (the fade, one)] and whether it
        # has started
        self.observer = np.zeros(13)
        self._observing = False
        # what the gripper holds, as the model has it now, and its ramp (set_payload); the
        # platform's model with it (its mass and CoM are used while something is held)
        self._held: VehicleDynamics | None = None
        self._payload_now: pin.Inertia | None = None
        self._payload_from: pin.Inertia | None = None
        self._payload_to: pin.Inertia | None = None
        self._payload_s: float | None = None

    @property
    def external_force(self) -> np.ndarray:
        """The observer's estimate of the external force (N, world frame)."""
        return self.observer[:3].copy()

    def reset(self) -> None:
        """Clear the integrators and the observer."""
        self.int_p[:] = 0.0
        self.int_th[:] = 0.0
        self.observer[:] = 0.0
        self._observing = False

    def set_anchored(self, anchored: bool) -> None:
        """The gripper holds (True) or lets go of (False) an object anchored to the world (a
        door's or a drawer's handle): the chain closes through the world. While it is closed,
        the position and attitude integrals of eq. (12) are held where they were (what they
        had taken up of the wind and the model's error stays); the observer goes on taking
        what changes. Integrating the error of a platform that drags a door winds them up
        behind the door's resistance, and at the motion's end they carry it on: measured in
        a cabinet-family scene in still air, the opening ended 0.022 rad past the plan and the
        closing 0.015 rad short of it; held, the opening ends 0.011 rad short and the closing
        at the door's stop, 0.0045 rad on (the documentation: control)."""
        self.kernel_gains[0]["integrating"] = 0.0 if anchored else 1.0

    def set_payload(self, inertia: pin.Inertia | None) -> None:
        """A carried object's inertia in the palm link's frame (None: nothing held). Its mass
        and its share of the CoM enter eq. (12), so its weight and the torque of its offset
        are fed forward instead of being left to the integrators and the observer (a 50 g toy
        then sank the platform by 18 mm and tilted it 6 deg). J keeps the platform's own
        inertia: with the object's in it too (about 5 % more at arm's length; J scales the
        attitude loop's feedback), 8 of 189 cabinet flights oscillated at 6-7 Hz with the body
        on its side at the shelf (90-100 deg of tilt, where the gimbals' slew and the link
        delay leave the loop little margin) and diverged at the release; the 3 examined fly
        without it. The share comes in and goes out over PAYLOAD_RAMP_S (a smoothstep in the
        controller's own time)."""
        if inertia is not None and self._held is None:
            self._held = VehicleDynamics(self.dynamics.platform)
        self._payload_from = self._payload_now
        self._payload_to = None if inertia is None else pin.Inertia(inertia)
        self._payload_s = 0.0

    def _ramp_payload(self, dt: float) -> None:
        """Advance the payload's ramp by ``dt`` and put its share in the held model."""
        if self._payload_s is None or self._held is None:
            return
        self._payload_s += dt
        a = min(self._payload_s / PAYLOAD_RAMP_S, 1.0)
        a = a * a * (3.0 - 2.0 * a)
        total = pin.Inertia.Zero()
        for I, w in ((self._payload_from, 1.0 - a), (self._payload_to, a)):
            if I is not None and w > 0.0:
                total += pin.Inertia(w * I.mass, I.lever, w * I.inertia)
        self._payload_now = total if total.mass > 0.0 else None
        self._held.set_payload(self._payload_now)
        if a >= 1.0:
            self._payload_s = None

    def commanded(self, force_B: np.ndarray) -> None:
        """The body force the allocation commanded after the last :meth:`update` (its
        ``wrench[:3]``, saturation included): what the observer expects the platform to apply."""
        self.observer[9:12] = force_B

    def update(
        self,
        ref: FlightReference,
        p: np.ndarray,
        v: np.ndarray,
        R: np.ndarray,
        w: np.ndarray,
        q_M: np.ndarray,
        dt: float,
        fresh: bool = True,
    ) -> np.ndarray:
        """Desired body wrench u_d = [force (N); torque (N m)] in F_B. ``fresh``: the state is
        measured (False: predicted, no motion-capture frame since the last update; the
        observer then predicts only, its estimate held, as a predicted velocity would read the
        force commanded as one from outside)."""
        f = np.ascontiguousarray
        row = tuple(f(x, float) for x in (ref.p, ref.v, ref.a, ref.R, ref.w, ref.dw))
        return self._update(
            row, f(p, float), f(v, float), f(R, float), f(w, float), f(q_M, float), dt, fresh
        )

    def update_row(
        self,
        refs: SampledFlightReference,
        k: int,
        state: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
        q_M: np.ndarray,
        dt: float,
        fresh: bool = True,
    ) -> np.ndarray:
        """:meth:`update` on row ``k`` of a sampled reference from the ``state`` (p, v, R, w),
        whose arrays are C-contiguous float64 already, as the reference's are (the closed
        loop's form: no conversions)."""
        row = (refs.p[k], refs.v[k], refs.a[k], refs.R[k], refs.w[k], refs.dw[k])
        return self._update(row, *state, q_M, dt, fresh)

    def _update(
        self,
        ref: tuple[np.ndarray, ...],
        p: np.ndarray,
        v: np.ndarray,
        R: np.ndarray,
        w: np.ndarray,
        q_M: np.ndarray,
        dt: float,
        fresh: bool,
    ) -> np.ndarray:
        self._ramp_payload(dt)
        mass, com, J = self.dynamics.mass_properties_tuple(q_M)
        if self._payload_now is not None and self._held is not None:
            mass, com, _ = self._held.mass_properties_tuple(q_M)
        if self.gains.observer_bandwidth_rad_s > 0 and not self._observing:
            # the momentum's origin; the force applied taken as hovering until commanded
            self.observer[3:6] = mass * v
            hover = mass * self.g * R[2]  # R^T m g z_W
            self.observer[6:9] = hover
            if not self.observer[9:12].any():
                self.observer[9:12] = hover
            self._observing = True
        kept = (self.int_p, self.int_th, self.observer)
        state = (p, v, R, w)
        body = (float(mass), com, J, self.g)
        return _FEEDBACK(ref, state, kept, self.kernel_gains, float(dt), body, bool(fresh))


@numba.njit(
    numba.void(
        _F1, _F1, _F2, numba.float64, numba.float64, FLIGHT_GAINS_T, numba.float64, numba.boolean
    ),
    cache=True,
)
def _observe(
    obs: np.ndarray,
    v: np.ndarray,
    R: np.ndarray,
    mass: float,
    g: float,
    gains: np.ndarray,
    dt: float,
    fresh: bool,
) -> None:
    """One step of the external-force observer (module docstring) on ``obs`` = [f_e, the
    momentum integral, the applied and the commanded body force]; with ``fresh`` False (the
    velocity ``v`` a prediction, no motion-capture frame since the last step) the momentum is
    predicted with the estimate held, and the next frame corrects it for the whole gap."""
    k = gains[0]
    K, lag = k.observer_bandwidth_rad_s, k.observer_lag_s
    lim = k.observer_limit_weight * mass * g
    a = dt / (lag + dt) if lag > 0 else 1.0
    for k in range(3):  # the command reaching the platform
        obs[6 + k] += a * (obs[9 + k] - obs[6 + k])
    f_a = R @ obs[6:9]
    norm = 0.0
    for k in range(3):
        f_model = f_a[k] - (mass * g if k == 2 else 0.0)
        obs[3 + k] += (f_model + obs[k]) * dt
        if fresh:
            obs[k] = K * (mass * v[k] - obs[3 + k])
        norm += obs[k] * obs[k]
    norm = np.sqrt(norm)
    if norm > lim:  # clamped; the integral follows so that the estimate does not wind up
        for k in range(3):
            obs[k] *= lim / norm
            obs[3 + k] = mass * v[k] - obs[k] / K


@numba.njit(
    _F1(
        _REF_T,
        _STATE_T,
        _KEPT_T,
        FLIGHT_GAINS_T,
        numba.float64,
        numba.types.Tuple((numba.float64, _F1, _F2, numba.float64)),
        numba.boolean,
    ),
    cache=True,
)
def _feedback_linearization(
    ref: tuple,
    state: tuple,
    kept: tuple,
    gains: np.ndarray,
    dt: float,
    body: tuple,
    fresh: bool,
) -> np.ndarray:
    """Eqs. (11)-(13) (see the module docstring) for the reference ``ref`` (p, v, a, R, w,
    dw) and the measured ``state`` (p, v, R, w) of a ``body`` (mass, CoM, inertia, gravity),
    less the observed external force ``observer[:3]`` (the observer stepped first, when on);
    advances the integrals ``kept`` (position, attitude, the observer) in place; ``gains``: a
    FLIGHT_GAINS; ``fresh``: whether the state is measured (False: predicted from the last
    motion-capture frame, one lost)."""
    p_r, v_r, a_r, R_r, w_r, dw_r = ref
    p, v, R, w = state
    int_p, int_th, observer = kept
    mass, com, J, g = body
    k = gains[0]
    if k.observer_bandwidth_rad_s > 0:
        _observe(observer, v, R, mass, g, gains, dt, fresh)
    lim = k.integral_limit
    E = R.T @ R_r  # R^T R_r
    e_th = 0.5 * np.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])
    e_w = E @ w_r - w
    u_v = np.empty(3)
    u_w = np.empty(3)
    # the observer's estimate is used in full up to 30 deg of tilt (cos 0.866) and fades out by
    # 60 deg (cos 0.5): its model of the applied force ignores the gimbals' slew, which in the
    # flips lags the command (the documentation: control and the closed loop); at any tilt it
    # is used in full where the reference is (all but) still
    fade = min(max((R[2, 2] - 0.5) / (0.866 - 0.5), 0.0), 1.0)
    turning = math.sqrt(w_r[0] * w_r[0] + w_r[1] * w_r[1] + w_r[2] * w_r[2])
    still = (k.observer_turning_rad_s - turning) / (
        k.observer_turning_rad_s - k.observer_still_rad_s
    )
    fade = max(fade, min(max(still, 0.0), 1.0))
    if k.observer_bandwidth_rad_s > 0 and k.k_v3 > 0:
        # a change of the estimate's share handed to (or from) the position integral, so that
        # the force compensated does not jump: what the integral took up of the wind while the
        # estimate was faded out would otherwise be compensated twice as it fades in
        for i in range(3):
            int_p[i] += (fade - observer[12]) * observer[i] / (mass * k.k_v3)
        observer[12] = fade
    # the attitude loop's proportional and rate gains, lowered on the body's side
    c0, c1 = math.cos(k.tilted_from_rad), math.cos(k.tilted_full_rad)
    side = min(max((c0 - R[2, 2]) / (c0 - c1), 0.0), 1.0)
    s_w = 1.0 - (1.0 - k.tilted_attitude_scale) * side
    for i in range(3):
        e_p = p_r[i] - p[i]
        int_p[i] = min(max(int_p[i] + k.integrating * e_p * dt, -lim), lim)
        int_th[i] = min(max(int_th[i] + k.integrating * e_th[i] * dt, -lim), lim)
        u_v[i] = a_r[i] + k.k_v1 * (v_r[i] - v[i]) + k.k_v2 * e_p + k.k_v3 * int_p[i]
        u_v[i] -= fade * observer[i] / mass
        u_w[i] = dw_r[i] + s_w * (k.k_w1 * e_w[i] + k.k_w2 * e_th[i]) + k.k_w3 * int_th[i]
    u_v[2] += g
    out = np.empty(6)
    out[:3] = mass * (R.T @ u_v)
    # tau_g = c x (R^T (-m g z_W)) and the gyroscopic term w x J w
    f_g = -mass * g * R[2]
    Jw = J @ w
    Ju = J @ u_w
    out[3] = Ju[0] - (com[1] * f_g[2] - com[2] * f_g[1]) + (w[1] * Jw[2] - w[2] * Jw[1])
    out[4] = Ju[1] - (com[2] * f_g[0] - com[0] * f_g[2]) + (w[2] * Jw[0] - w[0] * Jw[2])
    out[5] = Ju[2] - (com[0] * f_g[1] - com[1] * f_g[0]) + (w[0] * Jw[1] - w[1] * Jw[0])
    return out


_FEEDBACK = compiled(_feedback_linearization)  # without numba's dispatch (records.compiled)
