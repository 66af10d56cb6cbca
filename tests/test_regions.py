"""Goals as regions (Task Space Regions): the residual and its Jacobian, membership in the
independent verifier, the goal sampler drawing inside, and the optimizer choosing where in
the region to end where the region's centre is blocked."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from uamkit.errors import PlanningError
from uamkit.models.platform import TCP_FRAME, default_platform
from uamkit.models.tree import Geometry
from uamkit.planning.evaluate import ChainEvaluator
from uamkit.planning.goals import COORDINATES, PoseGoal, Region, RegionGoal
from uamkit.planning.problem import PlannerOptions, TrajOptProblem
from uamkit.planning.scp import SequentialConvexSolver
from uamkit.planning.seeding import exact_goal_states
from uamkit.planning.solver import plan
from uamkit.planning.verify import verify_trajectory
from uamkit.spatial import se3
from uamkit.vkc import Obstacle, build_vkc


def _problem(goals, obstacles=()):
    vkc = build_vkc(default_platform(), obstacles=obstacles)
    start = vkc.state({"base_z": 1.0, "gripper": 0.00975})
    return TrajOptProblem(
        vkc, start, tuple(goals), PlannerOptions(restarts=1), fixed_joints=("gripper",)
    )


def _fd(f, q, h=1e-6):
    return np.array([(f(q + h * e) - f(q - h * e)) / (2 * h) for e in np.eye(len(q))]).T


def _region(X_W=None, lower=(-0.1, -0.05, -0.02, -0.3, -0.2, -0.5), upper=None, X_offset=None):
    lower = np.asarray(lower, dtype=float)
    upper = -lower if upper is None else np.asarray(upper, dtype=float)
    return Region(
        se3((1.0, 0.2, 1.1), (0.2, -0.1, 0.4)) if X_W is None else X_W,
        lower,
        upper,
        se3((0.05, 0.0, -0.1), (0.0, 0.3, 0.0)) if X_offset is None else X_offset,
    )


@pytest.mark.parametrize("free_yaw", [False, True])
def test_region_jacobian_matches_finite_differences(rng, free_yaw):
    """d r / dq of a region goal (translation through the offset, rpy rates) equals central
    differences, with and without a free angle."""
    lower = [-0.1, -0.05, -0.02, -0.3, -0.2, -4.0 if free_yaw else -0.5]
    upper = [0.1, 0.05, 0.02, 0.3, 0.2, 4.0 if free_yaw else 0.5]
    goal = RegionGoal(TCP_FRAME, (_region(lower=lower, upper=upper),))
    problem = _problem([goal])
    ev = ChainEvaluator(problem)
    assert goal.rows.size == (5 if free_yaw else 6)
    for _ in range(5):
        q = problem.start + rng.uniform(-0.4, 0.4, problem.n)
        q = np.clip(q, problem.vkc.lower, problem.vkc.upper)
        ev.at(q, jacobians=True)
        J = ev.goals_jacobian(q)

        def r(x):
            ev.at(x, jacobians=False)
            return ev.goals(x)

        np.testing.assert_allclose(J, _fd(r, q), atol=1e-5)


def _state_with_frame_at(problem, X_target):
    """A state of the free-flying chain whose TCP is at ``X_target`` (the base moved)."""
    vkc = problem.vkc
    q = problem.start.copy()
    X_WB = vkc.frame_pose(q, "base_link")
    X_BF = X_WB.actInv(vkc.frame_pose(q, TCP_FRAME))
    X = X_target * X_BF.inverse()
    q[:3] = X.translation
    R = X.rotation  # the base's x-y-z intrinsic angles
    from uamkit.spatial import matrix_to_xyz_intrinsic

    q[3:6] = matrix_to_xyz_intrinsic(R)
    np.testing.assert_allclose(
        vkc.frame_pose(q, TCP_FRAME).homogeneous, X_target.homogeneous, atol=1e-9
    )
    return q


@pytest.mark.parametrize("k", range(6))
def test_verifier_accepts_inside_and_refuses_a_millimetre_outside(k):
    """For each coordinate: a frame 1 mm (1 mrad) inside the region's bound passes the
    verifier, one 1 mm (1 mrad) outside fails, naming the goal."""
    region = _region()
    goal = RegionGoal(TCP_FRAME, (region,), 0.001, 0.001, name="in the box")
    problem = _problem([goal])
    for sign in (1.0, -1.0):
        for inside, expect in ((-0.001, True), (0.001, False)):
            d = np.zeros(6)
            d[k] = sign * (region.half_width[k] + inside)
            q = _state_with_frame_at(problem, region.pose(d))
            report = verify_trajectory(problem.vkc, q[None], (goal,), 0.02)
            goal_ok = not any(v.kind == "goal" for v in report.violations)
            assert goal_ok == expect, (COORDINATES[k], sign, inside)
            if not expect:
                assert any(v.where == "in the box" for v in report.violations)


def test_a_free_angle_is_free():
    """A yaw interval of the whole circle: any yaw is inside."""
    region = _region(
        lower=(-0.01, -0.01, -0.01, -0.05, -0.05, -np.pi),
        upper=(0.01, 0.01, 0.01, 0.05, 0.05, np.pi),
    )
    goal = RegionGoal(TCP_FRAME, (region,))
    problem = _problem([goal])
    for yaw in np.linspace(-3.1, 3.1, 7):
        q = _state_with_frame_at(problem, region.pose(np.array([0, 0, 0, 0, 0, yaw])))
        assert verify_trajectory(problem.vkc, q[None], (goal,), 0.02).ok


def test_bad_regions_are_refused():
    with pytest.raises(PlanningError, match="upper bound is below"):
        Region(pin.SE3.Identity(), np.zeros(6), np.array([0, 0, -1, 0, 0, 0.0]))
    with pytest.raises(PlanningError, match="only the yaw may be free"):
        Region(pin.SE3.Identity(), np.array([0, 0, 0, -4, 0, 0.0]), np.array([0, 0, 0, 4, 0, 0.0]))
    with pytest.raises(PlanningError, match="6 numbers"):
        Region(pin.SE3.Identity(), np.zeros(5), np.zeros(5))


def test_a_set_of_regions_is_met_in_any_of_them():
    """A goal of two regions (two sides of a box): a frame in either passes, one between
    them fails; the residual is the nearer region's."""
    a = _region(X_offset=pin.SE3.Identity())
    b = Region(a.X_W * se3((0, 0, 0), (0, 0, np.pi / 2)), a.lower, a.upper)
    goal = RegionGoal(TCP_FRAME, (a, b), 0.001, 0.001)
    problem = _problem([goal])
    for region, ok in ((a, True), (b, True)):
        q = _state_with_frame_at(problem, region.pose(np.zeros(6)))
        assert verify_trajectory(problem.vkc, q[None], (goal,), 0.02).ok == ok
    between = a.X_W * se3((0, 0, 0), (0, 0, np.pi / 4))
    q = _state_with_frame_at(problem, between)
    assert not verify_trajectory(problem.vkc, q[None], (goal,), 0.02).ok


def test_goal_sampler_draws_inside_the_region(rng):
    """The goal sampler's exact goal states put the frame inside the region (and spread
    across it, not at one point)."""
    region = _region(X_offset=pin.SE3.Identity())
    goal = RegionGoal(TCP_FRAME, (region,), 0.001, 0.001)
    problem = _problem([goal])
    solver = SequentialConvexSolver(problem)
    states = exact_goal_states(solver, rng, 40)
    assert len(states) >= 30
    coords = []
    for q in states:
        X = problem.vkc.frame_pose(q, TCP_FRAME)
        d = region.offsets(X)
        assert np.all(np.abs(d) <= region.half_width + 1e-9)
        coords.append(d)
    assert np.ptp(np.array(coords)[:, 1]) > region.half_width[1]  # spread along y


def test_the_optimizer_ends_inside_a_region_whose_centre_is_blocked():
    """A post stands where the region's centre is: the point goal there fails, the region
    goal plans, verifies and ends inside the region, clear of the post."""
    X_W = se3((1.2, 0.0, 1.0))
    post = Obstacle("post", Geometry("box", (0.08, 0.08, 0.6)), se3((1.2, 0.0, 1.0)))
    with pytest.raises(PlanningError):
        plan(_problem([PoseGoal(TCP_FRAME, X_W, name="centre")], (post,)))
    region = Region(
        X_W,
        np.array([-0.05, -0.3, -0.05, -0.1, -0.1, -0.1]),
        np.array([0.05, 0.3, 0.05, 0.1, 0.1, 0.1]),
    )
    goal = RegionGoal(TCP_FRAME, (region,), name="beside the post")
    problem = _problem([goal], (post,))
    result = plan(problem)
    assert result.success
    report = verify_trajectory(
        problem.vkc, result.trajectory, (goal,), 0.02, pair_safety=problem.pair_safety
    )
    assert report.ok
    X_end = problem.vkc.frame_pose(result.trajectory[-1], TCP_FRAME)
    d = region.offsets(X_end)
    assert np.all(np.abs(d) <= region.half_width + 1e-9)
    assert abs(d[1]) > 0.04  # beside the post, not at the centre
