"""Control and closed-loop simulation: rates and delays validated, hover equilibrium, loop step
responses, the gimbal mixer, and determinism under a seed."""

from __future__ import annotations

import numpy as np
import pytest

import uamkit
from uamkit.control.onboard import Mixer
from uamkit.control.vehicle import FlightController, FlightGains, FlightReference
from uamkit.errors import ParameterError
from uamkit.models.params import default_params
from uamkit.models.platform import default_platform
from uamkit.models.scene import SceneSpec
from uamkit.plan import Plan, PlanStep, Segment
from uamkit.sim.config import SimConfig
from uamkit.sim.loop import Simulator

JOINTS = default_platform().robot_joint_names
QUIET = {k: 0.0 for k in SimConfig.__dataclass_fields__ if "noise" in k}


def test_rates_that_do_not_divide_the_physics_rate_are_refused():
    """A control rate that is not a whole number of physics ticks names both numbers."""
    with pytest.raises(ParameterError, match=r"onboard_hz.*300.*physics_hz = 1000"):
        SimConfig(onboard_hz=300)
    with pytest.raises(ParameterError, match=r"remote_hz.*physics_hz = 1000"):
        SimConfig(remote_hz=333)


def test_delay_must_be_whole_ticks():
    """A delay that is not a whole number of ticks names the delay and the tick."""
    with pytest.raises(ParameterError, match=r"delay_s.*0.0205.*1 / 1000 s.*20.5 ticks"):
        SimConfig(delay_s=0.0205)
    assert SimConfig(delay_s=0.02).delay_ticks == 20
    assert SimConfig(physics_hz=2000, delay_s=0.0205).delay_ticks == 41


def test_unknown_allocator_is_refused():
    """The allocator must be one of the implemented ones."""
    with pytest.raises(ParameterError, match="pseudoinverse, nullspace, downwash"):
        SimConfig(allocator="magic")


def test_mixer_reproduces_thrust_and_torques():
    """Rotor thrusts sum to the thrust and give the commanded tilting torques."""
    p = default_params()
    mixer = Mixer(p)
    w = np.array([[3.0, 0.01, -0.02, 0.0], [2.0, 0.0, 0.0, 0.0]])
    t, clipped = mixer.mix(w)
    assert not clipped.any()
    np.testing.assert_allclose(t @ mixer.M.T, w, atol=1e-12)
    t, clipped = mixer.mix(np.array([[12.0, 0.0, 0.0, 0.0]]))  # more than 4 x 2.6 N
    assert clipped.all() and np.allclose(t, 2.6)


def test_feedback_linearization_holds_hover():
    """At the reference, level and still, u_d is the weight straight up and no torque."""
    from uamkit.models.platform import default_platform

    platform = default_platform()
    fc = FlightController(platform)
    ref = FlightReference(
        np.zeros(3), np.zeros(3), np.zeros(3), np.eye(3), np.zeros(3), np.zeros(3)
    )
    q_M = platform.neutral_arm()
    u = fc.update(ref, np.zeros(3), np.zeros(3), np.eye(3), np.zeros(3), q_M, 0.01)
    np.testing.assert_allclose(u, [0, 0, 1.21 * 9.81, 0, 0, 0], atol=1e-9)


def test_a_held_payload_is_fed_forward_over_its_ramp():
    """Holding a point mass, the hover wrench comes to carry its weight and the torque of its
    offset (smoothly, over PAYLOAD_RAMP_S) and goes back when it is let go; J is the
    platform's own (see FlightController.set_payload)."""
    import pinocchio as pin

    from uamkit.control.vehicle import PAYLOAD_RAMP_S
    from uamkit.dynamics.vehicle import VehicleDynamics
    from uamkit.models.platform import default_platform

    platform = default_platform()
    zero = np.zeros(3)
    ref = FlightReference(zero, zero, zero, np.eye(3), zero, zero)
    q_M = platform.neutral_arm()
    m_p, p = 0.05, np.array([0.0, 0.0, -0.05])
    held = VehicleDynamics(platform)
    held.set_payload(pin.Inertia(m_p, p, np.zeros((3, 3))))
    mass, com, _ = held.mass_properties_tuple(q_M)
    fc = FlightController(platform, FlightGains(observer_bandwidth_rad_s=0.0))  # no plant here
    fc.set_payload(pin.Inertia(m_p, p, np.zeros((3, 3))))
    dt, forces = 0.01, []
    for _ in range(int(1.5 * PAYLOAD_RAMP_S / dt)):
        u = fc.update(ref, zero, zero, np.eye(3), zero, q_M, dt)
        forces.append(u[2])
    np.testing.assert_allclose(u[:3], [0, 0, mass * 9.81], atol=1e-9)
    np.testing.assert_allclose(u[3:], -np.cross(com, [0, 0, -mass * 9.81]), atol=1e-9)
    assert np.all(np.diff(forces) >= -1e-12) and forces[0] < mass * 9.81 - 0.1  # it ramps up
    fc.set_payload(None)
    for _ in range(int(1.5 * PAYLOAD_RAMP_S / dt)):
        u = fc.update(ref, zero, zero, np.eye(3), zero, q_M, dt)
    np.testing.assert_allclose(u[2], 1.21 * 9.81, atol=1e-9)


def test_the_attitude_loop_is_softer_on_the_body_s_side():
    """Eq. (12)'s K_w1 and K_w2 are scaled by 1 up to 50 degrees of tilt, down to 0.7 by 70 and
    beyond, linearly in the cosine between: the torque a small attitude error asks for, at
    rest, against the same body upright."""
    import math

    import pinocchio as pin

    from uamkit.control.vehicle import FlightGains

    platform = default_platform()
    gains = FlightGains(observer_bandwidth_rad_s=0.0, k_w3=0.0)
    q_M = platform.neutral_arm()
    zero = np.zeros(3)
    err = pin.exp3(np.array([0.0, 0.004, 0.0]))  # the reference 4 mrad off about y

    def asked(tilt_deg: float) -> np.ndarray:
        R = pin.exp3(np.array([math.radians(tilt_deg), 0.0, 0.0]))
        torques = []
        for R_r in (R, R @ err):
            fc = FlightController(platform, gains)
            ref = FlightReference(zero, zero, zero, R_r, zero, zero)
            torques.append(fc.update(ref, zero, zero, R, zero, q_M, 0.01)[3:])
        return torques[1] - torques[0]

    upright = asked(0.0)
    assert np.linalg.norm(upright) > 0
    c50, c70 = math.cos(math.radians(50)), math.cos(math.radians(70))
    for tilt, scale in (
        (40.0, 1.0),
        (50.0, 1.0),
        (60.0, 1.0 - 0.3 * (c50 - math.cos(math.radians(60))) / (c50 - c70)),
        (70.0, 0.7),
        (95.0, 0.7),
    ):
        np.testing.assert_allclose(asked(tilt), scale * upright, rtol=1e-3, atol=1e-9)


def _plan(column: int | None = None, value: float = 0.0, n: int = 20):
    q = np.zeros(10)
    q[2], q[9] = 1.0, 0.00975
    X = np.tile(q, (n, 1))
    if column is not None:
        X[:, column] = np.linspace(0.0, value, n)
    seg = Segment("move", JOINTS, X, np.arange(n) * 0.1)
    return _plan_of(seg)


def _plan_of(*segments: Segment) -> Plan:
    step = PlanStep(0, "move", "goto", True, segments)
    return Plan("empty", JOINTS, (step,), {}, {}, True)


def _fly(plan, **kw):
    return Simulator(default_platform(), SceneSpec(), plan, SimConfig(**kw)).run()


def test_hover_equilibrium_in_closed_loop():
    """With every loop running, delay and noise included, the platform holds its hover point."""
    r = _fly(_plan(), hold_s=2.0)
    assert r.stable
    assert np.max(r.log.position_error) < 0.01
    assert np.degrees(np.max(r.log.attitude_error)) < 1.0


@pytest.mark.parametrize(
    ("column", "value", "pos_tol", "att_tol"),
    [
        (0, 0.5, 0.03, 2.0),  # a 0.5 m move along x
        (2, 0.3, 0.03, 2.0),  # climb
        (3, 0.6, 0.03, 3.0),  # roll: the gimbals turn the thrust back
        (5, 1.0, 0.03, 3.0),  # yaw
        (6, 0.8, 0.03, 3.0),  # arm joint I swings: the CoM shifts
    ],
)
def test_each_loop_settles_after_a_step(column, value, pos_tol, att_tol):
    """A move of one degree of freedom is tracked and settles at the end (noise and delay on)."""
    r = _fly(_plan(column, value), hold_s=2.0)
    assert r.stable
    L = r.log
    assert np.max(L.position_error) < pos_tol
    assert np.degrees(np.max(L.attitude_error)) < att_tol
    end = L.t > L.t[-1] - 0.5
    np.testing.assert_allclose(L.state[end][:, column], value, atol=0.02 if column < 3 else 0.03)


def test_same_seed_same_flight():
    """Two runs with the same seed give identical logs; another seed differs."""
    a = _fly(_plan(0, 0.3), seed=3, hold_s=0.5)
    b = _fly(_plan(0, 0.3), seed=3, hold_s=0.5)
    c = _fly(_plan(0, 0.3), seed=4, hold_s=0.5)
    np.testing.assert_array_equal(a.log.state, b.log.state)
    assert not np.array_equal(a.log.state, c.log.state)


def test_noise_free_flight_is_tighter():
    """Turning the noise off reduces the tracking error (the noise is really applied)."""
    noisy = _fly(_plan(0, 0.3), hold_s=0.5)
    quiet = _fly(_plan(0, 0.3), hold_s=0.5, **QUIET)
    assert np.mean(quiet.log.attitude_error) < np.mean(noisy.log.attitude_error)


def test_simulate_without_a_plan_says_how_to_make_one(tmp_path, capsys):
    """`uamkit simulate` on a folder with no plan exits 2 and names the command that makes one."""
    from uamkit.cli.main import main

    assert main(["simulate", str(tmp_path), "--out", str(tmp_path / "out")]) == 2
    assert "uamkit plan SCENARIO --out DIR" in capsys.readouterr().err


def test_bad_allocator_on_the_command_line_is_refused(tmp_path, capsys):
    """An unknown allocator is refused by the argument parser before any work."""
    from uamkit.cli.main import main

    with pytest.raises(SystemExit) as info:
        main(["simulate", str(tmp_path), "--out", str(tmp_path), "--allocator", "magic"])
    assert info.value.code == 2


def test_reference_timing_respects_limits_and_passes_the_waypoints(rng):
    """The minimum-jerk reference starts and ends at rest, stays within the nominal limits, and
    goes through every waypoint at the times plan.json reports."""
    from uamkit.trajectory import ACCELERATION, SPEED, joint_kind, time_path

    X = np.cumsum(rng.normal(0, 0.05, (30, 10)), axis=0)
    path = time_path(X, JOINTS)
    t = np.linspace(0, path.duration, 400)
    _, qd, qdd = path(t)
    vmax = np.array([SPEED[joint_kind(j)] for j in JOINTS])
    amax = np.array([ACCELERATION[joint_kind(j)] for j in JOINTS])
    assert np.all(np.abs(qd) <= vmax * 1.02) and np.all(np.abs(qdd) <= amax * 1.05)
    np.testing.assert_allclose(qd[[0, -1]], 0.0, atol=1e-9)
    times = path.waypoint_times(len(X))
    assert (
        np.all(np.diff(times) >= 0)
        and times[0] == 0.0
        and times[-1] == pytest.approx(path.duration)
    )
    np.testing.assert_allclose(path(times)[0], X, atol=1e-6)


def test_body_rates_of_the_virtual_base_angles(rng):
    """omega_B from the angle rates matches R^T dR/dt by finite differences."""
    from uamkit.sim.reference import base_rates, base_rotation

    for _ in range(10):
        ang, rate = rng.uniform(-1, 1, 3), rng.normal(0, 1, 3)
        h = 1e-6
        dR = (base_rotation(ang + h * rate) - base_rotation(ang - h * rate)) / (2 * h)
        W = base_rotation(ang).T @ dR
        np.testing.assert_allclose(base_rates(ang, rate), [W[2, 1], W[0, 2], W[1, 0]], atol=1e-6)


def test_base_rotation_is_rx_ry_rz_and_vectorizes(rng):
    """R_x(a) R_y(b) R_z(c), one angle triple or many at once."""
    from uamkit.sim.reference import base_rotation
    from uamkit.spatial import rot_x, rot_y, rot_z

    A = rng.uniform(-3, 3, (6, 3))
    Rs = base_rotation(A)
    for a, R in zip(A, Rs, strict=True):
        np.testing.assert_allclose(R, rot_x(a[0]) @ rot_y(a[1]) @ rot_z(a[2]), atol=1e-12)
        np.testing.assert_allclose(base_rotation(a), R, atol=0)


def test_reference_sampled_at_once_matches_each_time(rng):
    """The whole run's reference, sampled in one call (as the simulator does), equals the
    reference evaluated time by time, across segment ends and holds."""
    from uamkit.sim.reference import Reference
    from uamkit.spatial import rot_x, rot_y, rot_z

    seg = next(_plan(2, 0.5).segments())
    back = Segment("back", seg.joint_names, seg.waypoints[::-1].copy(), seg.time_s)
    ref = Reference(_plan_of(seg, back), hold_s=0.3)
    ts = np.sort(rng.uniform(-0.1, ref.duration + 0.2, 200))
    s = ref.sample(ts)
    h = 1e-6
    for k, t in enumerate(ts):
        # the active segment: the first whose hold has not ended (the last one after the end)
        i = next((i for i, seg in enumerate(ref.segments) if t < seg.t_end), len(ref.segments) - 1)
        assert s.segment[k] == i
        seg = ref.segments[i]
        qt, qdt, qddt = seg.path(float(t) - seg.t0)
        np.testing.assert_allclose(s.q[k], qt, atol=1e-12)
        np.testing.assert_allclose(s.qd[k], qdt, atol=1e-12)
        np.testing.assert_allclose(s.qdd[k], qddt, atol=1e-12)
        # the body frame: position, R_x R_y R_z of the angles, body rates from dR/dt
        np.testing.assert_allclose(s.p[k], qt[:3], atol=1e-12)
        R = rot_x(qt[3]) @ rot_y(qt[4]) @ rot_z(qt[5])
        np.testing.assert_allclose(s.R[k], R, atol=1e-12)
        a1, a0 = qt[3:6] + h * qdt[3:6], qt[3:6] - h * qdt[3:6]
        dR = (
            rot_x(a1[0]) @ rot_y(a1[1]) @ rot_z(a1[2]) - rot_x(a0[0]) @ rot_y(a0[1]) @ rot_z(a0[2])
        ) / (2 * h)
        W = R.T @ dR
        np.testing.assert_allclose(s.w[k], [W[2, 1], W[0, 2], W[1, 0]], atol=1e-6)
    assert set(s.segment) == {0, 1}


def test_feedback_linearization_inverts_the_vehicle_dynamics(rng):
    """With the state on its reference, u_d of eqs. (11)-(13) makes eq. (1) produce exactly the
    reference accelerations, at any attitude, body rate and arm configuration."""
    from uamkit.dynamics.vehicle import VehicleDynamics
    from uamkit.models.platform import default_platform
    from uamkit.spatial import rpy_to_matrix

    platform = default_platform()
    fc, vd = FlightController(platform), VehicleDynamics(platform)
    for _ in range(5):
        R = rpy_to_matrix(rng.uniform(-1.5, 1.5, 3))
        p, v, w = rng.normal(0, 1, 3), rng.normal(0, 0.5, 3), rng.normal(0, 1, 3)
        a_r, dw_r = rng.normal(0, 1, 3), rng.normal(0, 2, 3)
        q_M = platform.neutral_arm() + np.r_[rng.uniform(-1, 1, 3), 0.0]
        fc.reset()
        u = fc.update(FlightReference(p, v, a_r, R, w, dw_r), p, v, R, w, q_M, 0.01)
        a, dw = vd.accelerations(q_M, R, w, u)
        np.testing.assert_allclose(a, a_r, atol=1e-9)
        np.testing.assert_allclose(dw, dw_r, atol=1e-9)


def test_bench_sim_reports_the_median_of_identical_runs(capsys):
    """``uamkit bench sim``: the drawer flown twice with one seed is the same run (only its wall
    time differs), the real-time factor is their median; bad --repeats exits 2."""
    import json

    from uamkit.cli.main import main

    assert main(["bench", "sim", "--repeats", "0"]) == 2
    assert "--repeats must be at least 1" in capsys.readouterr().err
    assert main(["bench", "sim", "--repeats", "2", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["success"] and r["deterministic"] and r["runs"] == 2
    assert r["real_time_factor_min"] <= r["real_time_factor"] <= r["real_time_factor_max"]
    assert r["loop_time_s"] == pytest.approx(r["duration_s"] / r["real_time_factor"])
    # the physics alone over the same strides (recorded inputs, no control) costs less
    assert 0 < r["physics_only_s"] < r["loop_time_s"] and r["overhead_ratio"] > 1.0
    assert set(r["allocator_us_per_call"]) == {"nullspace", "downwash", "pseudoinverse"}
    assert r["made_with"]["uamkit"] == uamkit.__version__ and r["made_with"]["cores"] >= 1


def test_a_slower_motion_capture_is_a_staler_one():
    """The remote PC controls on the latest motion-capture sample: at 20 Hz instead of 100 Hz
    the same flight (no noise) tracks measurably worse; at 100 Hz it is the default run."""
    plan = _plan(0, 0.6)
    fast = _fly(plan, **QUIET)
    assert (
        _fly(plan, mocap_hz=100, **QUIET).log.position_error.tolist()
        == fast.log.position_error.tolist()
    )
    slow = _fly(plan, mocap_hz=20, **QUIET)
    rmse = [float(np.sqrt(np.mean(r.log.position_error**2))) for r in (fast, slow)]
    assert rmse[1] > 1.2 * rmse[0], rmse


def _push_point_mass(
    gains,
    force,
    seconds=4.0,
    dt=0.01,
    target=(0.0, 0.0, 0.0),
    R=None,
    turning=lambda t: 0.0,
    lost=lambda k: False,
    lost_fresh=False,
):
    """The flight controller holding ``target`` from the origin while the body, a point mass
    at attitude ``R`` (upright by default), is pushed by a constant world ``force``, the
    reference turning at ``turning(t)`` rad/s about the body's x (the body itself does not
    turn: its translation alone is integrated): (estimate after each tick, position error
    after each tick, the world force commanded each tick). On the ticks ``k`` where
    ``lost(k)``, the frame is lost: the controller is given the last one's prediction at its
    velocity (as the simulator's link gives it), marked not fresh (``lost_fresh``: marked
    fresh, as a measurement)."""
    from uamkit.control.vehicle import FlightGains

    platform = default_platform()
    fc = FlightController(platform, FlightGains(**gains))
    q_M = platform.neutral_arm()
    mass = fc.dynamics.mass_properties(q_M).mass_kg
    zero = np.zeros(3)
    R = np.eye(3) if R is None else R
    p, v, estimates, errors, commanded = zero.copy(), zero.copy(), [], [], []
    seen = (p, v)
    for k in range(int(seconds / dt)):
        w_r = np.array([turning(k * dt), 0.0, 0.0])
        ref = FlightReference(np.array(target), zero, zero, R, w_r, zero)
        fresh = not lost(k)
        seen = (p, v) if fresh else (seen[0] + dt * seen[1], seen[1])
        u = fc.update(ref, *seen[:2], R, zero, q_M, dt, fresh=fresh or lost_fresh)
        fc.commanded(u[:3])
        f = R @ u[:3]
        v = v + dt * ((f + force) / mass - [0.0, 0.0, fc.g])
        p = p + dt * v
        estimates.append(fc.external_force)
        errors.append(np.linalg.norm(p - target))
        commanded.append(f)
    return np.array(estimates), np.array(errors), np.array(commanded)


def test_the_force_observer_finds_a_constant_push_at_its_bandwidth():
    """df_e/dt = K (f - f_e): the estimate of a constant push reaches 1 - 1/e of it after
    about 1/K (one tick of discretization either side) and all of it within 1 % by 6/K; with
    it, the position error left after 2 s is a fraction of the integral-only controller's."""
    force = np.array([1.5, -0.8, 0.6])  # N (wind on a 1.2 kg body)
    K = 3.0
    est, err, _ = _push_point_mass({"observer_bandwidth_rad_s": K, "observer_lag_s": 0.0}, force)
    share = est @ force / (force @ force)
    tick = int(np.argmax(share >= 1 - np.exp(-1)))
    assert abs(tick * 0.01 - 1 / K) <= 0.02
    np.testing.assert_allclose(est[int(6 / K / 0.01)], force, rtol=0.01, atol=0.02)
    _, err_off, _ = _push_point_mass({"observer_bandwidth_rad_s": 0.0}, force)
    assert err[200:].max() < 0.25 * err_off[200:].max()


def test_the_force_observer_acts_at_any_tilt_while_the_reference_is_still():
    """Upside down (150 degrees of roll), the observer's estimate is faded out while the
    reference turns (at 0.3 rad/s the force commanded is the observer-less controller's, to
    the bit) and used in full where it is still (the error left after 2 s a fraction of the
    observer-less one's); as the reference stops turning, the integral hands what it had
    taken up to the estimate: the force commanded does not jump. Fade bands of no width are
    refused."""
    import pinocchio as pin

    from uamkit.control.vehicle import FlightGains
    from uamkit.errors import ParameterError

    with pytest.raises(ParameterError, match=r"observer_still_rad_s.*below observer_turning"):
        FlightGains(observer_still_rad_s=0.2, observer_turning_rad_s=0.2)
    with pytest.raises(ParameterError, match="tilted_from_rad"):
        FlightGains(tilted_from_rad=1.3)
    force = np.array([1.5, -0.8, 0.6])
    on = {"observer_lag_s": 0.0}
    off = {"observer_bandwidth_rad_s": 0.0}
    R = pin.exp3(np.array([np.radians(150.0), 0.0, 0.0]))
    turn = {"R": R, "turning": lambda t: 0.3}
    _, _, f_turning = _push_point_mass(on, force, **turn)
    _, err_off, f_off = _push_point_mass(off, force, **turn)
    np.testing.assert_array_equal(f_turning, f_off)
    _, err_still, _ = _push_point_mass(on, force, R=R)
    assert err_still[200:].max() < 0.25 * err_off[200:].max()
    # turning for 3 s (the integral takes up the push), then still
    est, err, f = _push_point_mass(on, force, seconds=5.0, R=R, turning=lambda t: 0.3 * (t < 3.0))
    np.testing.assert_allclose(est[299], force, rtol=0.02, atol=0.02)  # a whole push to hand
    steps = np.linalg.norm(np.diff(f, axis=0), axis=1)
    assert steps[299] < 0.05 * np.linalg.norm(force), steps[295:305]
    assert err[-1] < 0.5 * err[299]  # and the error still goes


def test_the_force_observer_is_not_fooled_by_the_vehicle_s_own_acceleration():
    """No push, a 0.3 m step in the reference: the body accelerates under its own command, the
    model explains the motion and the estimate stays at zero while the step is flown."""
    est, err, _ = _push_point_mass(
        {"observer_lag_s": 0.0}, np.zeros(3), seconds=2.0, target=(0.3, 0.0, -0.2)
    )
    assert err[0] > 0.3 and err[-1] < 0.05  # it flew the step
    assert np.abs(est).max() < 1e-9


def test_the_force_observer_does_not_read_a_lost_frame_as_a_push():
    """No push, a 0.3 m step flown, 0.3 s of motion-capture frames lost as the body
    accelerates (the remote PC given the last frame's prediction at its velocity): the
    observer holds its estimate through the gap, and the next frame corrects the momentum for
    the whole of it, so the estimate stays at zero. The same predictions taken as
    measurements read the body's own acceleration as an external force."""
    gap = lambda k: 5 <= k < 35  # noqa: E731
    step = {"seconds": 2.0, "target": (0.3, 0.0, -0.2), "lost": gap}
    est, err, _ = _push_point_mass({"observer_lag_s": 0.0}, np.zeros(3), **step)
    assert err[0] > 0.3 and err[-1] < 0.05  # it flew the step
    assert np.abs(est).max() < 1e-9
    misread, _, _ = _push_point_mass({"observer_lag_s": 0.0}, np.zeros(3), lost_fresh=True, **step)
    assert np.linalg.norm(misread, axis=1).max() > 1.0  # N, on a 1.2 kg body


def test_motion_capture_samples_are_the_truth_with_its_noise(rng):
    """The compiled motion-capture sample is the body's position, velocity and rate plus their
    noise, and its attitude R exp([n]x) (Rodrigues' formula against Pinocchio's exp3), also
    for a vanishing rotation."""
    import pinocchio as pin

    from uamkit.sim.kernels import mocap_sample as _mocap_sample

    xmat = np.zeros((3, 9))
    for n_rot in (rng.normal(0, 0.3, 3), np.zeros(3), np.full(3, 1e-14)):
        R0 = pin.exp3(rng.normal(size=3))
        xmat[1] = R0.ravel()
        xpos, qvel = rng.normal(size=(3, 3)), rng.normal(size=10)
        n = np.r_[rng.normal(0, 0.01, 3), n_rot, rng.normal(0, 0.1, 6)]
        p, R, v, w = _mocap_sample(xpos, xmat, qvel, 1, 2, n)
        np.testing.assert_allclose(R, R0 @ pin.exp3(n[3:6]), atol=1e-14)
        np.testing.assert_allclose(p, xpos[1] + n[:3], atol=1e-15)
        np.testing.assert_allclose(v, qvel[2:5] + n[6:9], atol=1e-15)
        np.testing.assert_allclose(w, qvel[5:8] + n[9:12], atol=1e-15)


def test_the_fused_low_level_step_is_the_onboard_and_arm_loops(monkeypatch):
    """Where the onboard and arm loops run in the same stride the loop makes one compiled call
    for both; flown instead through the two loops' own methods, the run is the same to the bit.
    With the arm at 250 Hz (the loops apart) it still holds its move."""
    from uamkit.sim.loop import Plant

    plan = _plan(6, 0.8)
    fused = _fly(plan, hold_s=0.5, seed=2)

    def apart(self, thrust, angles, ref, noise, gripper_m):
        self.onboard(thrust, angles, noise[0])
        self.arm_step(ref, noise[1], gripper_m)

    monkeypatch.setattr(Plant, "low_level", apart)
    separate = _fly(plan, hold_s=0.5, seed=2)
    np.testing.assert_array_equal(fused.final_qpos, separate.final_qpos)
    monkeypatch.undo()
    slow_arm = _fly(plan, hold_s=2.0, arm_hz=250)
    assert slow_arm.stable and np.max(slow_arm.log.position_error) < 0.03
    end = slow_arm.log.t > slow_arm.log.t[-1] - 0.5
    np.testing.assert_allclose(slow_arm.log.state[end][:, 6], 0.8, atol=0.03)


def _turning_reference(platform, seconds: float = 6.0, hz: int = 100):
    """A reference sampled at ``hz`` that hovers while yawing at 0.3 rad/s, the arm still."""
    from types import SimpleNamespace

    from uamkit.sim.reference import base_rotation

    t = np.arange(0.0, seconds, 1.0 / hz)
    q = np.zeros((len(t), len(platform.robot_joint_names)))
    q[:, 2], q[:, 5] = 1.0, 0.3 * t
    q[:, 6:] = 0.2  # the arm bent a little, so that the TCP is off the body's axes
    return SimpleNamespace(
        t=t,
        p=q[:, :3].copy(),
        v=np.zeros((len(t), 3)),
        a=np.zeros((len(t), 3)),
        R=base_rotation(q[:, 3:6]),
        q=q,
    )


def test_grasp_offset_is_carried_with_the_tcp_and_faded_after_the_release():
    """A gripper that closes 8 mm off its reference holds the handle 8 mm off: the reference is
    shifted from then on by that offset fixed in the TCP frame (turning with it), its velocity
    by the rotation's derivative of it (w x offset), and back to the plan after the release."""
    from uamkit.control.grasp import FADE_S, MAX_OFFSET_M, RAMP_S, GraspCompensation

    platform = default_platform()
    refs = _turning_reference(platform)
    p0, v0 = refs.p.copy(), refs.v.copy()
    comp = GraspCompensation(platform, refs, open_times=[4.0])
    t_c, k_c = 1.0, 100
    e = np.array([0.006, -0.004, 0.003])  # the body off its reference as the gripper closes
    delta = comp.closed(t_c, refs.p[k_c] + e, refs.R[k_c], refs.q[k_c, 6:])
    R_tcp = refs.R[k_c] @ comp.tcp_in_body(refs.q[k_c, 6:]).rotation
    np.testing.assert_allclose(R_tcp @ delta, e, atol=1e-12)
    shift = refs.p - p0
    assert np.all(shift[:k_c] == 0.0)  # nothing before the closing
    for t in (t_c + RAMP_S + 0.1, 2.5, 3.9):  # held: the offset turned with the body's yaw
        k = round(t * 100)
        c, s = np.cos(0.3 * (t - t_c)), np.sin(0.3 * (t - t_c))
        Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        np.testing.assert_allclose(shift[k], Rz @ e, atol=1e-9)
        np.testing.assert_allclose(refs.v[k] - v0[k], np.cross([0, 0, 0.3], Rz @ e), atol=2e-5)
    assert np.all(shift[int((4.0 + FADE_S) * 100) + 1 :] == 0.0)  # back on the plan
    assert np.max(np.abs(np.diff(shift, axis=0))) < 1e-3  # no jump at the ramps
    # no offset: nothing moves; one too large to be a grasp error: left alone
    refs2 = _turning_reference(platform)
    comp2 = GraspCompensation(platform, refs2, open_times=[])
    assert not np.any(comp2.closed(t_c, refs2.p[k_c], refs2.R[k_c], refs2.q[k_c, 6:]))
    far = refs2.p[k_c] + [2 * MAX_OFFSET_M, 0.0, 0.0]
    assert not np.any(comp2.closed(t_c, far, refs2.R[k_c], refs2.q[k_c, 6:]))
    np.testing.assert_array_equal(refs2.p, _turning_reference(platform).p)


def test_the_integrals_are_held_while_the_gripper_holds_the_door(monkeypatch):
    """Holding the door's handle closes the chain through the world: the arm's integral (eq.
    16) and the platform's (eq. 12) are held from each grasp of the handle to its release (and
    advance again after), and the door ends its opening and its closing nearer the plan than
    with them advancing, and its opening nearer with the arm's closed-chain gains than with
    its free ones (a cabinet-family scene whose door opens to -1.39 rad and closes short of
    its stop, in still air)."""
    import functools
    from pathlib import Path

    import mujoco

    from uamkit.control import arm as arm_module
    from uamkit.control.arm import ArmController, ArmGains
    from uamkit.control.vehicle import FlightController
    from uamkit.pipeline import plan_task, simulate_plan
    from uamkit.scenario import load_scenario

    scenario = load_scenario(Path(__file__).parent / "scenes" / "cabinet_door_short.toml")
    planned = plan_task(scenario)
    opened = next(s for s in planned.plan.segments() if s.name.startswith("open the door"))
    told: dict[str, list[bool]] = {"arm": [], "flight": []}
    for name, cls in (("arm", ArmController), ("flight", FlightController)):
        monkeypatch.setattr(
            cls,
            "set_anchored",
            lambda self, on, f=cls.set_anchored, n=name: (told[n].append(on), f(self, on))[1],
        )

    def door_errors() -> tuple[float, float]:
        """How far the door is from the plan after the opening, and the joint check's value."""
        flight = simulate_plan(planned.plan, scenario)
        r = flight.result
        m = r.world.model
        q = r.qpos[
            :, m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "cabinet__door_joint")]
        ]
        k = min(int(r.segment_ends[1] / r.duration_s * (len(q) - 1)), len(q) - 1)
        check = next(c["value"] for c in flight.summary["task_checks"] if c["kind"] == "joint")
        return abs(float(q[k]) - float(opened.waypoints[-1][-1])), check

    held = door_errors()
    # the gripper's events: the handle (held), let go, the toy (not held), let go, the handle
    # (held to the plan's end)
    assert told["arm"] == told["flight"] == [True, False, False, False, True]
    # held, with the arm as stiff as in free flight: the chain bends, the door stops shorter
    free = ArmGains()
    monkeypatch.setattr(
        arm_module,
        "ArmGains",
        functools.partial(ArmGains, k_m1_closed=free.k_m1, k_m2_closed=free.k_m2),
    )
    soft = door_errors()
    monkeypatch.setattr(arm_module, "ArmGains", ArmGains)
    assert held[0] < 0.7 * soft[0], (held, soft)
    for cls in (ArmController, FlightController):
        monkeypatch.setattr(cls, "set_anchored", lambda self, on: None)
    advancing = door_errors()
    assert held[0] < 0.7 * advancing[0] and held[1] < 0.6 * advancing[1], (held, advancing)


def test_the_arm_holds_its_integral_and_stiffens_while_anchored():
    """Eq. (16) with the gripper holding the arm to the world: K_M1 and K_M2 become the
    closed-chain gains and the integral stays where it was; let go, the free gains and the
    integral advancing again."""
    from uamkit.control.arm import ArmController, desired_acceleration_into

    arm = ArmController(default_platform())
    k = arm.gains
    n = arm.n
    q_r, qd_r, qdd_r = np.full(n, 0.02), np.full(n, 0.1), np.full(n, 0.5)
    q, qd = np.zeros(n), np.zeros(n)

    def step() -> tuple[np.ndarray, np.ndarray]:
        before = arm.integral.copy()
        qdd = np.empty(n)
        desired_acceleration_into(
            q_r, qd_r, qdd_r, q, qd, arm.integral, arm.kernel_gains, 0.01, qdd
        )
        return qdd, arm.integral - before

    arm.integral[:] = 0.01
    arm.set_anchored(True)
    qdd, advanced = step()
    assert not np.any(advanced)
    np.testing.assert_allclose(
        qdd, 0.5 + k.k_m1_closed * 0.02 + k.k_m2_closed * 0.1 + k.k_m3 * 0.01, rtol=1e-12
    )
    arm.set_anchored(False)
    qdd, advanced = step()
    np.testing.assert_allclose(advanced, 0.02 * 0.01, rtol=1e-12)
    np.testing.assert_allclose(
        qdd, 0.5 + k.k_m1 * 0.02 + k.k_m2 * 0.1 + k.k_m3 * (0.01 + 0.0002), rtol=1e-12
    )
