"""Trajectory optimization on VKCs: problem structure, Jacobians, planner, verifier, errors."""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from uamkit.bench.problems import door_problem, drawer_problem, reach_problem
from uamkit.errors import ParameterError, PlanningError
from uamkit.models.tree import Geometry
from uamkit.planning.collision import CollisionModel
from uamkit.planning.evaluate import ChainEvaluator
from uamkit.planning.goals import JointGoal, PoseGoal, PositionGoal
from uamkit.planning.problem import PlannerOptions, TrajOptProblem
from uamkit.planning.solver import plan
from uamkit.planning.verify import CONTINUOUS_TOLERANCE_M, AttitudeLimits, verify_trajectory
from uamkit.spatial import se3
from uamkit.vkc import Obstacle, build_vkc


@pytest.fixture(scope="module")
def drawer():
    return drawer_problem()


def _random_states(problem, rng, n):
    lo, hi = problem.vkc.lower, problem.vkc.upper
    lo, hi = np.maximum(lo, problem.start - 0.3), np.minimum(hi, problem.start + 0.3)
    return [rng.uniform(lo, hi) for _ in range(n)]


def test_cost_matrices_are_eq4(drawer, rng):
    """0.5 X'PX + q'X + c equals the weighted velocity and acceleration sums of eq. (4)."""
    P, q, c = drawer.cost_matrices()
    for _ in range(5):
        X = drawer.start + rng.normal(scale=0.1, size=(drawer.T - 1, drawer.n))
        full = np.vstack([drawer.start, X])
        dv, da = np.diff(full, axis=0), full[2:] - 2 * full[1:-1] + full[:-2]
        expected = 25 * (np.sum(dv**2) + np.sum(da**2))
        x = X.ravel()
        assert 0.5 * x @ (P @ x) + q @ x + c == pytest.approx(expected, rel=1e-10)
        assert drawer.cost(full) == pytest.approx(expected, rel=1e-12)


def test_linear_rows_are_eq8(drawer, rng):
    """The step and second-difference rows hold exactly when eq. (8) holds."""
    A, l, u = drawer.linear_constraints()
    step = drawer.max_step()
    X = (
        np.cumsum(rng.uniform(-0.5, 0.5, size=(drawer.T - 1, drawer.n)) * step * 0.4, axis=0)
        + drawer.start
    )
    full = np.vstack([drawer.start, X])
    inside = np.all(np.abs(np.diff(full, axis=0)) <= step) and np.all(
        np.abs(full[2:] - 2 * full[1:-1] + full[:-2]) <= 0.5 * step
    )
    Ax = A @ X.ravel()
    assert bool(np.all((Ax >= l - 1e-12) & (Ax <= u + 1e-12))) == bool(inside)
    X[3] += 2 * step  # a jump breaks eq. (8)
    Ax = A @ X.ravel()
    assert not np.all((Ax >= l) & (Ax <= u))


def test_problem_structure_without_solving(drawer):
    """The problem object tells its sizes and terms before any solve."""
    d = drawer.describe()
    assert d["dof"] == 11 and d["waypoints"] == 30 and d["variables"] == 29 * 11
    assert d["chain_constraints"] == 1
    assert d["collision_pairs"] > 50
    lo, hi = drawer.bounds()
    k = drawer.vkc.index("gripper")
    assert lo[k] == hi[k] == drawer.start[k]  # the gripper is held during the action


def _fd(f, q, h=1e-6):
    return np.array([(f(q + h * e) - f(q - h * e)) / (2 * h) for e in np.eye(len(q))]).T


@pytest.mark.parametrize("make", [drawer_problem, door_problem])
def test_chain_jacobian_matches_finite_differences(make, rng):
    """d h_chain / dq (eq. 5) from Jlog6 and frame Jacobians equals central differences."""
    problem = make()
    ev = ChainEvaluator(problem)
    for q in _random_states(problem, rng, 5):
        ev.at(q, jacobians=True)
        J = ev.chain_jacobian()

        def h(x):
            ev.at(x, jacobians=False)
            return ev.chain()

        np.testing.assert_allclose(J, _fd(h, q), atol=1e-6)


def test_goal_jacobians_match_finite_differences(drawer, rng):
    """Pose, position and joint goals: analytic Jacobians equal central differences."""
    vkc = drawer.vkc
    X_goal = se3((1.2, 0.1, 1.0), (0.3, -0.2, 0.5))
    goals = (
        PoseGoal("gripper_tcp", X_goal),
        PositionGoal("arm_link_2", np.array([1.0, 0.0, 1.0])),
        JointGoal({"drawer_cabinet__drawer_joint": 0.2, "arm_joint_1": 0.1}),
    )
    problem = dataclasses.replace(drawer, goals=goals)
    ev = ChainEvaluator(problem)
    for q in _random_states(problem, rng, 5):
        ev.at(q, jacobians=True)
        J = ev.goals_jacobian(q)

        def r(x):
            ev.at(x, jacobians=False)
            return ev.goals(x)

        np.testing.assert_allclose(J, _fd(r, q), atol=1e-6)
        assert vkc.nq == J.shape[1]


def test_collision_gradients_match_finite_differences(rng):
    """dd/dq from witness points and normals equals central differences of coal's distance."""
    problem = reach_problem()
    col = CollisionModel(problem.vkc, 0.02)
    model, data = problem.vkc.model, problem.vkc.model.createData()
    checked = 0
    for q in _random_states(problem, rng, 40):
        q[:3] = rng.uniform([0.0, -0.5, 0.5], [1.6, 0.5, 1.5])
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        col.update(data)
        for pd in col.near(0.3):
            if pd.distance < 0.01:  # skip near-contact, where distance is not smooth
                continue
            g = col.gradient(data, pd)

            def d(x, k=pd.pair):
                pin.forwardKinematics(model, data, x)
                col.update(data)
                return col.distance(k).distance

            fd = _fd(d, q, 1e-5)
            pin.computeJointJacobians(model, data, q)
            col.update(data)
            np.testing.assert_allclose(g, fd, atol=1e-5, err_msg=str(col.pair_links[pd.pair]))
            checked += 1
    assert checked > 20


def _check(problem, result):
    report = verify_trajectory(
        problem.vkc,
        result.trajectory,
        problem.goals,
        problem.options.safety_distance_m,
        substeps=16,
        max_step=problem.max_step(),
    )
    assert report.ok, report.summary()
    np.testing.assert_allclose(result.trajectory[0], problem.start)
    # brute force, no certification: every pair at 32 samples per step
    brute = _sampled_min_distance(problem.vkc, result.trajectory, 32)
    assert brute >= problem.options.safety_distance_m - CONTINUOUS_TOLERANCE_M
    return report


def _sampled_min_distance(vkc, X, per_step):
    model, data = vkc.model, vkc.model.createData()
    gd = pin.GeometryData(vkc.collision)
    for req in gd.distanceRequests:
        req.enable_signed_distance = True
    closest = np.inf
    for t in range(len(X) - 1):
        for s in np.linspace(0.0, 1.0, per_step + 1):
            pin.framesForwardKinematics(model, data, (1 - s) * X[t] + s * X[t + 1])
            pin.updateGeometryPlacements(model, data, vkc.collision, gd)
            k = pin.computeDistances(vkc.collision, gd)
            closest = min(closest, gd.distanceResults[k].min_distance)
    return closest


@pytest.mark.parametrize("make", [drawer_problem, door_problem, reach_problem])
def test_planner_results_pass_an_independent_dense_check(make):
    """Each benchmark problem plans, and a denser re-check (16 samples per step) agrees."""
    problem = make()
    result = plan(problem)
    assert result.success and result.verification.ok
    report = _check(problem, result)
    assert report.min_clearance_m >= problem.options.safety_distance_m - 1e-6
    assert result.min_clearance_m >= problem.options.safety_distance_m - 1e-6


def test_drawer_opens_along_its_slide(drawer):
    """Holding the handle, the drawer ends 0.3 m open and the carcass never moves."""
    result = plan(drawer)
    k = drawer.vkc.index("drawer_cabinet__drawer_joint")
    assert result.trajectory[-1, k] == pytest.approx(0.3, abs=0.01)
    assert result.verification.max_chain_error < 3e-3


def test_same_seed_same_plan(drawer):
    """Planning twice with the same seed gives identical waypoints."""
    a, b = plan(drawer), plan(drawer)
    np.testing.assert_array_equal(a.trajectory, b.trajectory)


def _free_problem(goals, obstacles=(), options=None):
    from uamkit.models.platform import default_platform

    vkc = build_vkc(default_platform(), obstacles=obstacles)
    start = vkc.state({"base_z": 1.0, "gripper": 0.00975})
    return TrajOptProblem(
        vkc, start, goals, options or PlannerOptions(restarts=1), fixed_joints=("gripper",)
    )


def test_verifier_catches_a_cut_between_waypoints():
    """Two waypoints clear of a thin wall on either side: the motion between them cuts it, and
    the verifier finds that even with no sample in between (its certification bisects)."""
    wall = Obstacle("wall", Geometry("box", (0.02, 3.0, 3.0)), se3((0.0, 0.0, 1.0)))
    problem = _free_problem((), (wall,))
    a = problem.vkc.state({"base_x": -0.6, "base_z": 1.0, "gripper": 0.00975})
    b = problem.vkc.state({"base_x": 0.6, "base_z": 1.0, "gripper": 0.00975})
    for end in (a, b):  # both waypoints are clear...
        assert verify_trajectory(problem.vkc, end[None], (), 0.02).ok
    for substeps in (1, 8):  # ...the motion between them is not
        report = verify_trajectory(problem.vkc, np.vstack([a, b]), (), 0.02, substeps=substeps)
        assert not report.ok
        assert any(
            v.kind == "collision" and 0 < v.waypoint < 1 and "wall" in v.where and v.value < 0.02
            for v in report.violations
        )


def test_certified_clearance_holds_between_samples(rng):
    """A motion the verifier passes with one sample per step has, at 64 samples per step, no
    pair closer than its required distance (less the certification tolerance); a motion that
    grazes an obstacle between samples is caught."""
    block = Obstacle("block", Geometry("box", (0.3, 0.3, 0.3)), se3((0.0, 0.0, 1.0)))
    problem = _free_problem((), (block,))
    vkc = problem.vkc
    checked = caught = 0
    for _ in range(12):
        a = vkc.state({"base_x": -0.9, "base_z": 1.0 + rng.uniform(-1.2, 1.2), "gripper": 0.00975})
        b = vkc.state({"base_x": 0.9, "base_z": 1.0 + rng.uniform(-1.2, 1.2), "gripper": 0.00975})
        a[5], b[5] = rng.uniform(-1, 1, 2)  # yaw too: rotation levers
        X = np.vstack([a, 0.5 * (a + b), b])
        report = verify_trajectory(vkc, X, (), 0.02, substeps=1)
        brute = _sampled_min_distance(vkc, X, 64)
        if report.ok:
            assert brute >= 0.02 - CONTINUOUS_TOLERANCE_M
            checked += 1
        elif brute < 0.02:
            caught += 1
    assert checked >= 2 and caught >= 2


def test_unreachable_goal_is_a_planning_error():
    """A TCP goal beyond the virtual base limits fails with a message naming the goal."""
    problem = _free_problem(
        (PositionGoal("gripper_tcp", np.array([25.0, 0.0, 1.0]), name="far away"),)
    )
    with pytest.raises(PlanningError, match="far away") as info:
        plan(problem)
    assert info.value.result is not None and not info.value.result.success
    assert info.value.problem is problem


def test_goal_inside_an_obstacle_never_succeeds():
    """A TCP goal inside a solid block fails; no colliding trajectory is returned as success."""
    block = Obstacle("block", Geometry("box", (0.4, 0.4, 0.4)), se3((1.0, 0.0, 1.0)))
    problem = _free_problem(
        (PositionGoal("gripper_tcp", np.array([1.0, 0.0, 1.0]), name="inside block"),), (block,)
    )
    with pytest.raises(PlanningError) as info:
        plan(problem)
    message = str(info.value)
    assert "block" in message or "inside block" in message
    assert not info.value.result.success


def test_verifier_verdict_matches_every_pair_distance(rng):
    """The verifier's collision sweep (per-pair security margins) flags exactly the configurations
    where some pair is closer than its required distance, overrides included."""
    problem = reach_problem()
    vkc = problem.vkc
    gm = vkc.collision
    gd = pin.GeometryData(gm)
    data = vkc.model.createData()
    names = [
        (
            vkc.model.frames[gm.geometryObjects[p.first].parentFrame].name,
            vkc.model.frames[gm.geometryObjects[p.second].parentFrame].name,
        )
        for p in gm.collisionPairs
    ]
    overrides = {frozenset(names[k]): 0.0 for k in range(0, len(names), 7)}
    required = np.array([overrides.get(frozenset(n), 0.02) for n in names])
    flagged = 0
    for _ in range(60):
        q = problem.start.copy()
        q[:3] = rng.uniform([0.2, -0.4, 0.3], [1.8, 0.4, 1.4])
        q[3:9] = rng.uniform(-1.0, 1.0, 6)
        pin.forwardKinematics(vkc.model, data, q)
        pin.updateGeometryPlacements(vkc.model, data, gm, gd)
        pin.computeDistances(gm, gd)
        d = np.array([r.min_distance for r in gd.distanceResults])
        expected = bool(np.all(d >= required - 1e-6))
        report = verify_trajectory(vkc, q[None, :], (), 0.02, pair_safety=overrides, substeps=1)
        assert report.ok == expected
        assert report.min_clearance_m == pytest.approx(d.min(), abs=1e-9)
        flagged += not expected
    assert 5 < flagged < 55  # both verdicts occur


def test_broad_phase_never_drops_a_close_pair(rng):
    """The batched broad phase keeps every pair whose exact distance is below the cutoff, over
    many configurations at once, and drops most of the far ones; one configuration at a time
    (after an update) it keeps the same pairs."""
    problem = reach_problem()
    ev = ChainEvaluator(problem)
    col = ev.collision
    qs = []
    for _ in range(40):
        q = problem.start.copy()
        q[:3] = rng.uniform([0.2, -0.4, 0.3], [1.8, 0.4, 1.4])
        q[3:9] = rng.uniform(-1.0, 1.0, 6)
        qs.append(q)
    cutoff = np.full(col.n_pairs, 0.05)
    H = np.empty((len(qs), len(col.moving_joints), 4, 4))
    for s, q in enumerate(qs):
        pin.forwardKinematics(ev.model, ev.data, q)
        H[s] = col.joint_placements(ev.data)
    mask = col.candidates_batch(H, cutoff)
    close = dropped = 0
    for s, q in enumerate(qs):
        pin.forwardKinematics(ev.model, ev.data, q)
        col.update(ev.data)
        assert np.array_equal(col.candidates(cutoff), np.flatnonzero(mask[s]))
        for k in range(col.n_pairs):
            d = col.distance_value(k)
            if d < cutoff[k]:
                close += 1
                assert mask[s, k], (s, col.pair_links[k], d)
            elif not mask[s, k]:
                dropped += 1
    assert close > 20
    assert dropped > 0.5 * (mask.size - close)


def test_attitude_terms_match_finite_differences(rng):
    """The generator-twist and body-tilt heights and their Jacobians, against finite differences
    and against the twist the allocation model needs for a straight-up force."""
    from uamkit.planning.gimbal import body_tilt, generator_tilting_room, generator_twist

    problem = reach_problem()
    vkc = problem.vkc
    model, data = vkc.model, vkc.model.createData()
    terms = (generator_twist(vkc), body_tilt(vkc), generator_tilting_room(vkc, 2.5))
    assert terms[0].n == 4 and terms[1].n == 1 and terms[2].n == 4
    for _ in range(10):
        q = problem.start.copy()
        q[3:6] = rng.uniform(-2.8, 2.8, 3)
        for term in terms:

            def h(x, term=term):
                pin.framesForwardKinematics(model, data, x)
                return term.values(data).copy()

            pin.computeJointJacobians(model, data, q)
            pin.updateFramePlacements(model, data)
            J = term.jacobian(data)
            np.testing.assert_allclose(J, _fd(h, q, 1e-6), atol=1e-6)
        # the twist: sin(beta) of the unit force that points straight up, in the mount frame;
        # the tilting room: >= 0 exactly where that force's alpha is within +-2.5 rad
        pin.framesForwardKinematics(model, data, q)
        s = terms[0].values(data)
        room = terms[2].values(data)
        for i in range(4):
            R_WG = data.oMf[model.getFrameId(f"generator_{i}_gimbal")].rotation
            up_local = R_WG.T @ np.array([0.0, 0.0, 1.0])
            assert s[i] == pytest.approx(up_local[0], abs=1e-12)
            alpha = np.arctan2(-up_local[1], up_local[2])
            assert (room[i] >= 0) == (abs(alpha) <= 2.5)


def test_a_tilted_start_funnels_into_the_tilt_limit():
    """A segment that starts tilted beyond its limit (as after reaching into a shelf) comes
    upright: the bound holds the start tilt (plus a slack) for the first quarter of the
    waypoints, then closes linearly to the limit by three quarters, planner and verifier
    alike; staying tilted is caught after the start."""
    from uamkit.planning.gimbal import FUNNEL_FRACTION, FUNNEL_SLACK_RAD, funnel

    limit = 0.4
    start_tilt = np.array([1.2])
    top = 1.2 + FUNNEL_SLACK_RAD
    np.testing.assert_allclose(funnel(limit, start_tilt, [0.0, 7.5], 31), [[top], [top]])
    np.testing.assert_allclose(funnel(limit, start_tilt, 15.0, 31), [0.4 + 0.5 * (top - 0.4)])
    np.testing.assert_allclose(funnel(limit, start_tilt, [22.5, 30.0], 31), [[0.4], [0.4]])
    np.testing.assert_allclose(funnel(limit, np.array([0.1]), 0.0, 31), [0.4])  # already inside

    options = PlannerOptions(restarts=1, max_tilt_rad=limit)
    problem = _free_problem(
        (PositionGoal("gripper_tcp", np.array([0.8, 0.2, 0.8]), name="reach"),), options=options
    )
    problem = TrajOptProblem(
        problem.vkc,
        problem.vkc.state({"base_z": 1.0, "base_roll": 1.2, "gripper": 0.00975}),
        problem.goals,
        options,
        fixed_joints=("gripper",),
    )
    result = plan(problem)
    X = result.trajectory
    T = len(X)
    model, data = problem.vkc.model, problem.vkc.model.createData()
    base = model.getFrameId("base_link")
    for t, x in enumerate(X):
        pin.framesForwardKinematics(model, data, x)
        tilt = np.arccos(np.clip(data.oMf[base].rotation[2, 2], -1, 1))
        assert tilt <= funnel(limit, start_tilt, t, T)[0] + 1e-9, (t, tilt)
        if t >= FUNNEL_FRACTION * (T - 1):
            assert tilt <= limit + 1e-9
    # the start held throughout: fine at the start, a violation once the funnel has closed in
    still = np.repeat(X[:1], T, axis=0)
    report = verify_trajectory(
        problem.vkc, still, (), 0.02, attitude=AttitudeLimits(max_tilt_rad=limit)
    )
    tilts = [v for v in report.violations if v.kind == "tilt"]
    assert tilts and min(v.waypoint for v in tilts) > 0
    assert max(v.waypoint for v in tilts) == pytest.approx(T - 1)


@pytest.mark.parametrize(
    ("limit", "roll"), [("max_generator_twist_rad", 1.2), ("max_generator_tilting_rad", 2.6)]
)
def test_generator_limits_funnel_in_too(limit, roll):
    """Started rolled beyond a generator limit, a plan comes within it (the verifier passes
    it); holding the start still is caught by that term once the funnel's hold is over, before
    it has closed."""
    from uamkit.planning.gimbal import FUNNEL_FRACTION, FUNNEL_HOLD

    options = PlannerOptions(restarts=1, **{limit: 0.5 if "twist" in limit else 2.0})
    vkc = _free_problem(()).vkc
    start = vkc.state({"base_z": 1.0, "base_roll": roll, "gripper": 0.00975})
    goal = PositionGoal("gripper_tcp", np.array([0.8, 0.2, 0.8]), name="reach")
    problem = TrajOptProblem(vkc, start, (goal,), options, fixed_joints=("gripper",))
    result = plan(problem)
    assert result.verification.ok
    still = np.repeat(result.trajectory[:1], problem.T, axis=0)
    report = verify_trajectory(vkc, still, (), 0.02, attitude=AttitudeLimits.of(options))
    kind = "twist" if "twist" in limit else "tilting"
    assert report.violations and {v.kind for v in report.violations} == {kind}
    first = min(v.waypoint for v in report.violations)
    assert FUNNEL_HOLD * (problem.T - 1) < first <= FUNNEL_FRACTION * (problem.T - 1)


def test_plans_keep_within_the_attitude_limits():
    """Reaching up, the free flight tilts the body by about 0.35 rad; with a 0.25 rad tilt limit
    it stays within it at every sample; a base goal beyond the limit fails naming the term."""
    goal = PositionGoal("gripper_tcp", np.array([1.2, 0.3, 1.6]), name="reach up")

    def max_tilt(problem, X):
        model, data = problem.vkc.model, problem.vkc.model.createData()
        base = model.getFrameId("base_link")
        worst = 0.0
        for t in range(len(X) - 1):
            for s in np.linspace(0.0, 1.0, 9):
                pin.framesForwardKinematics(model, data, (1 - s) * X[t] + s * X[t + 1])
                worst = max(worst, np.arccos(np.clip(data.oMf[base].rotation[2, 2], -1, 1)))
        return worst

    free = _free_problem((goal,), options=PlannerOptions(restarts=1))
    assert max_tilt(free, plan(free).trajectory) > 0.3
    options = PlannerOptions(restarts=1, max_tilt_rad=0.25, max_generator_twist_rad=0.25)
    problem = _free_problem((goal,), options=options)
    assert max_tilt(problem, plan(problem).trajectory) <= 0.25 + 1e-9
    tilted = PoseGoal(
        "base_link",
        pin.SE3(pin.rpy.rpyToMatrix(0.6, 0.0, 0.0), np.array([1.0, 0.5, 1.3])),
        0.01,
        0.05,
        name="tilted base",
    )
    with pytest.raises(PlanningError, match="tilt") as info:
        plan(_free_problem((tilted,), options=options))
    # the goal state itself is clear: the error says the limits, not an obstacle, keep it away
    assert info.value.category == "goal beyond attitude limits"
    assert (
        "clear of obstacles but outside the attitude limits (max_generator_twist_rad 0.25, "
        "max_tilt_rad 0.25" in str(info.value)
    )
    with pytest.raises(ParameterError, match=r"'max_tilt_rad'.*in \(0, 3.142\) rad"):
        PlannerOptions(max_tilt_rad=4.0)
    # upside down about the x axis, the generators tilting about it need alpha near pi
    flipped = PoseGoal(
        "base_link",
        pin.SE3(pin.rpy.rpyToMatrix(3.0, 0.0, 0.0), np.array([0.0, 0.0, 1.3])),
        0.01,
        0.05,
        name="flipped base",
    )
    assert plan(_free_problem((flipped,), options=PlannerOptions(restarts=0))).success
    limited = PlannerOptions(restarts=0, max_generator_tilting_rad=2.5)
    with pytest.raises(PlanningError, match=r"tilting|flipped base"):
        plan(_free_problem((flipped,), options=limited))


def test_goal_sampler_puts_the_goal_frame_exactly_on_its_target(rng):
    """Each sampled goal configuration of the free-flying chain has the TCP on the goal pose
    (the base solves it exactly for any arm configuration), within the joint limits."""
    from uamkit.planning.scp import SequentialConvexSolver
    from uamkit.planning.seeding import goal_candidates

    problem = reach_problem()
    solver = SequentialConvexSolver(problem)
    (goal,) = problem.goals
    candidates = goal_candidates(solver, rng)
    assert candidates and solver.goal_samples >= len(candidates)
    lo, hi = problem.bounds()
    for q in candidates:
        X = problem.vkc.frame_pose(q, goal.frame)
        assert np.linalg.norm(X.translation - goal.X_W_goal.translation) < 1e-9
        assert np.linalg.norm(pin.log3(X.rotation.T @ goal.X_W_goal.rotation)) < 1e-9
        assert np.all(q >= lo[: problem.n] - 1e-9) and np.all(q <= hi[: problem.n] + 1e-9)


def test_a_blocked_goal_is_told_apart_from_an_unreachable_one():
    """A TCP pose inside a solid block: every configuration meeting it collides, and the error
    says so, naming what is in the way (category 'goal blocked')."""
    block = Obstacle("block", Geometry("box", (0.6, 0.6, 0.6)), se3((1.0, 0.0, 1.0)))
    X_goal = pin.SE3(pin.rpy.rpyToMatrix(0.0, np.pi / 2, 0.0), np.array([1.0, 0.0, 1.0]))
    problem = _free_problem((PoseGoal("gripper_tcp", X_goal, name="inside block"),), (block,))
    with pytest.raises(PlanningError) as info:
        plan(problem)
    assert info.value.category == "goal blocked"
    assert "No collision-free configuration reaches the goal" in str(info.value)
    assert "block" in str(info.value).split("the best still has")[1]


def test_a_heading_across_the_yaw_cut_is_reached_the_short_way():
    """From a heading of +3.0 rad to one of -3.0 rad (0.28 rad apart across +-pi): the base
    turns by about 0.28 rad, not by 6 rad the long way round."""
    from uamkit.models.platform import default_platform

    vkc = build_vkc(default_platform())
    start = vkc.state({"base_z": 1.0, "base_yaw": 3.0, "gripper": 0.00975})
    X_goal = pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.0, -3.0), np.array([0.3, 0.0, 1.0]))
    problem = TrajOptProblem(
        vkc,
        start,
        (PoseGoal("base_link", X_goal, name="turned"),),
        PlannerOptions(restarts=1),
        fixed_joints=("gripper",),
    )
    result = plan(problem)
    yaw = result.trajectory[:, vkc.index("base_yaw")]
    assert abs(yaw[-1] - yaw[0]) == pytest.approx(2 * np.pi - 6.0, abs=0.05)
    assert np.max(np.abs(yaw - yaw[0])) < 0.4


def test_a_problem_told_to_avoid_its_end_state_ends_elsewhere_and_verifies():
    """``avoid_goals``: the planner goes only to the goal sampler's other goal states, at least
    DISTINCT_GOAL_RAD from each state to avoid, and the plan still passes the verifier."""
    from uamkit.planning.seeding import DISTINCT_GOAL_RAD

    problem = reach_problem()
    first = plan(problem)
    again = plan(dataclasses.replace(problem, avoid_goals=(first.trajectory[-1],)))
    assert first.success and again.success and again.verification.ok
    assert np.max(np.abs(again.trajectory[-1] - first.trajectory[-1])) >= DISTINCT_GOAL_RAD
    with pytest.raises(PlanningError, match="end state to avoid has shape"):
        dataclasses.replace(problem, avoid_goals=(np.zeros(3),))


def test_a_goal_met_with_the_chain_open_is_not_called_out_of_reach():
    """The failure hint tells a goal no configuration meets (how far the closest is) from one
    the IK meets with the chain left open (the closure error), both 'goal unreachable'."""
    from uamkit.planning.ik import IKResult
    from uamkit.planning.scp import SequentialConvexSolver
    from uamkit.planning.solver import _failure_hint

    solver = SequentialConvexSolver(door_problem())
    q = solver.p.start
    open_chain, category = _failure_hint(solver, IKResult(q, 0.01, 0.004, 0.0, 10))
    assert category == "goal unreachable"
    assert "cannot close the chain" in open_chain and "4.0 mm" in open_chain
    far, category = _failure_hint(solver, IKResult(q, 3.5, 0.0, 0.0, 10))
    assert category == "goal unreachable" and "3.5 x its tolerance" in far
    assert _failure_hint(solver, IKResult(q, 0.5, 0.0, 0.0, 10)) == ("", None)


def test_a_small_safety_distance_keeps_room_where_there_is_room(monkeypatch):
    """At a 5 mm safety distance the reach over the wall is planned first keeping
    ROOMY_MARGIN_M (it has the room: its clearance is that of the 20 mm plan, not 5 mm) and
    verified at 5 mm; where the room is not there (a margin nothing can keep), the planner
    falls back to the distance asked for and still plans."""
    from uamkit.planning import solver as solver_module

    small = dataclasses.replace(PlannerOptions(), safety_distance_m=0.005)
    roomy = plan(reach_problem(small))
    assert roomy.success and roomy.verification.ok
    assert roomy.min_clearance_m > 0.015
    monkeypatch.setattr(solver_module, "ROOMY_MARGIN_M", 0.5)
    tight = plan(reach_problem(small))
    assert tight.success and tight.attempts >= 2
    assert tight.min_clearance_m >= 0.005


def test_a_warm_replan_of_the_rest_of_a_motion_verifies_and_joins_where_the_robot_is():
    """The rest of a planned motion, re-optimized from a state off its path (pushed 1 cm), from
    the warm seed: the seed starts at that state and ends where the plan ended; the replan
    starts exactly there, meets the goal, verifies, takes fewer iterations than planning cold,
    and is the same on a second call (deterministic)."""
    import dataclasses

    from uamkit.bench.problems import reach_problem
    from uamkit.planning.result import Round
    from uamkit.planning.solver import plan, replan, warm_seed

    problem = reach_problem()
    cold = plan(problem)
    X = cold.trajectory
    at = 6.5
    k = np.arange(len(X))
    state = np.array([np.interp(at, k, X[:, j]) for j in range(X.shape[1])])
    state[2] += 0.01  # a gust lifted it
    warm = warm_seed(X, state, at, problem.T)
    assert warm.shape == X.shape
    np.testing.assert_allclose(warm[0], state)
    np.testing.assert_allclose(warm[-1], X[-1])
    pushed = dataclasses.replace(problem, start=state)
    first, again = replan(pushed, warm), replan(pushed, warm)
    assert first.success and first.verification.ok and first.round is Round.WARM
    np.testing.assert_allclose(first.trajectory[0], state)
    assert first.iterations < cold.iterations
    np.testing.assert_array_equal(first.trajectory, again.trajectory)
    with pytest.raises(PlanningError, match="a warm start of shape"):
        replan(pushed, warm[:-1])
    with pytest.raises(PlanningError, match="a warm start from waypoint"):
        warm_seed(X, state, len(X), problem.T)


def test_the_replan_benchmark_reports_latencies_against_the_cold_plan(capsys):
    """`uamkit bench replan`: per problem the cold plan's time, the replans' median and 99th
    percentile and their ratios to it, how many verified; bad counts exit 2."""
    import json

    from uamkit.cli.main import main

    assert main(["bench", "replan", "--repeats", "1", "--cuts", "2", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert {r["problem"] for r in report["rows"]} == {"drawer", "door", "reach_over_wall"}
    for r in report["rows"]:
        assert 0 < r["replan_p50_s"] <= r["replan_p99_s"]
        assert r["p99_over_cold"] == pytest.approx(r["replan_p99_s"] / r["cold_s"])
        assert r["replans"] == 2 and 0 <= r["verified"] <= 2
    assert report["made_with"]["cores"] >= 1
    assert main(["bench", "replan", "--cuts", "0"]) == 2
    assert "--cuts" in capsys.readouterr().err
