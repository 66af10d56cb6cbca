"""Goals as regions (Task Space Regions): the residual and its Jacobian, membership in the
independent verifier, the goal sampler drawing inside, and the optimizer choosing where in
the region to end where the region's centre is blocked."""

from __future__ import annotations

import dataclasses
import itertools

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


def _shipped(model, name, X_W=None, q=None, movable=False):
    from uamkit.assets import ASSET_ROOT
    from uamkit.models.affordances import load_object
    from uamkit.models.scene import SceneObject

    tree, affordances, _ = load_object(ASSET_ROOT / "objects" / model / "model.urdf")
    return SceneObject(
        name,
        tree,
        se3((1.0, 0.0, 0.5)) if X_W is None else X_W,
        q or {},
        movable,
        model,
        affordances,
    )


def _distance(gm, gd, a, b):
    import coal

    def shape(k):
        M = gd.oMg[k]
        return gm.geometryObjects[k].geometry, coal.Transform3s(M.rotation, M.translation)

    (ga, Ta), (gb, Tb) = shape(a), shape(b)
    return coal.distance(ga, Ta, gb, Tb, coal.DistanceRequest(), coal.DistanceResult())


def _extent_along(gm, gd, index, X_tcp, axis):
    """How far from the TCP the shape ``index`` reaches along the TCP's ``axis``, each way:
    where a probe point leaves it (0 where the TCP is outside it)."""
    import coal

    probe = coal.Sphere(1e-5)
    shape = gm.geometryObjects[index].geometry
    M = gd.oMg[index]
    T_shape = coal.Transform3s(M.rotation, M.translation)
    out = []
    for sign in (1.0, -1.0):
        for s in np.arange(0.0, 0.05, 0.0005):
            p = X_tcp.translation + sign * s * X_tcp.rotation[:, axis]
            req, res = coal.DistanceRequest(), coal.DistanceResult()
            d = coal.distance(shape, T_shape, probe, coal.Transform3s(np.eye(3), p), req, res)
            if d > 0:
                out.append(s)
                break
        else:
            out.append(0.05)
    return tuple(out)


SHIPPED_GRASPS = [
    ("door_cabinet", "handle_grasp", "handle", {"door_joint": 0.0}),
    ("door_cabinet", "handle_grasp", "handle", {"door_joint": -1.57}),
    ("drawer_cabinet", "handle_grasp", "handle", {"drawer_joint": 0.2}),
    ("toy", "grasp_side", "body", {}),
    ("toy", "grasp", "body", {}),
    ("light_bulb", "grasp", "body", {}),
]


@pytest.mark.parametrize(("model", "link", "part", "q"), SHIPPED_GRASPS)
def test_shipped_grasp_regions_hold_the_part_between_open_fingers(model, link, part, q, rng):
    """Every sampled grasp of the shipped objects' regions (each way the grasp step takes):
    the TCP inside the part it grasps, the part narrower along the finger motion than the
    gripper opens and wider than it closes, and the open fingers clear of the whole object."""
    from uamkit.models.scene import object_link
    from uamkit.tasks.actions.grasp import grasp_goal, grasp_ways
    from uamkit.tasks.steps import GraspStep

    obj = _shipped(model, "obj", q=q)
    assert link in obj.affordances.grasps
    platform = default_platform()
    gripper = platform.params.arm.gripper
    vkc = build_vkc(platform, objects=(obj,))
    problem = TrajOptProblem(vkc, vkc.state({"base_z": 1.0, "gripper": 0.01}), ())
    gm = vkc.collision
    gd = pin.GeometryData(gm)
    data = vkc.model.createData()
    names = [g.name for g in gm.geometryObjects]
    # the open fingers and the arm behind them
    hand = [
        names.index(f"{n}_0")
        for n in ("gripper_finger_left", "gripper_finger_right", "arm_link_3", "arm_link_2")
    ]
    prefix = object_link("obj", "")
    shapes = [k for k, n in enumerate(names) if n.startswith(prefix)]
    parts = [k for k in shapes if names[k].startswith(object_link("obj", part) + "_")]
    step = GraspStep(0, "grasp", "obj", link)
    checked = 0
    for way in range(grasp_ways(step, obj)):
        goal = grasp_goal(obj, step, way)
        assert isinstance(goal, RegionGoal)
        (region,) = goal.regions
        # the region's corners (every ranged coordinate at either bound), then random points
        ranged = [k for k in range(6) if region.half_width[k] > 0 and not region.free[k]]
        corners = []
        for signs in itertools.product((-1.0, 1.0), repeat=len(ranged)):
            d = np.zeros(6)
            d[ranged] = np.array(signs) * region.half_width[ranged]
            corners.append(d)
        for d in corners + [region.sample(rng) for _ in range(4)]:
            X = region.pose(d)
            qs = _state_with_frame_at(problem, X)
            qs[vkc.index("gripper")] = 0.5 * gripper.opening_max_m
            pin.framesForwardKinematics(vkc.model, data, qs)
            pin.updateGeometryPlacements(vkc.model, data, gm, gd, qs)
            X_tcp = vkc.frame_pose(qs, TCP_FRAME)
            inside = [k for k in parts if min(_extent_along(gm, gd, k, X_tcp, 1)) > 0.0]
            assert inside, f"the TCP is in no shape of {part} ({way=})"
            width = max(sum(_extent_along(gm, gd, k, X_tcp, 1)) for k in inside)
            assert gripper.opening_min_m < width < gripper.opening_max_m
            # the part spans the fingers' width (along the TCP's x) on either side
            span = max(min(_extent_along(gm, gd, k, X_tcp, 0)) for k in inside)
            assert span >= 0.5 * gripper.finger_size_m[0], (span, way)
            for f in hand:
                for k in shapes:
                    d = _distance(gm, gd, f, k)
                    assert d > 0.0, (names[f], names[k], d, way)
            checked += 1
    assert checked >= 8


PLACE_SCENARIO = """
name = "put it on the other table"
[robot]
start = {{ base_x = 0.3, base_z = 1.2 }}
[[objects]]
name = "table"
model = "table"
position = [1.0, -0.5, 0.0]
[[objects]]
name = "table2"
model = "table"
position = [1.0, 0.6, 0.0]
[[objects]]
name = "toy"
model = "toy"
position = [1.0, -0.5, 0.70]
[[steps]]
name = "pick"
action = "grasp"
object = "toy"
link = "grasp"
[[steps]]
name = "put"
action = "place"
object = "toy"
{where}
"""


@pytest.mark.parametrize(
    "where",
    [
        'on = "table2/top"',
        'into = "table2"\nlink = "top"\nregion = { lower = [-0.2, -0.1, 0.003], upper = [0.0, 0.1, 0.01], yaw = [-0.5, 0.5] }',
    ],
)
def test_a_placement_on_a_surface_or_in_a_region_plans_and_flies(tmp_path, capsys, where):
    """``on`` a declared surface and ``region`` in a link's frame: the toy ends inside the
    region in the plan (the verifier's verdict) and in flight (the simulator's checks)."""
    import json

    from uamkit.cli.main import main

    path = tmp_path / "place.toml"
    path.write_text(PLACE_SCENARIO.format(where=where))
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out)]) == 0, capsys.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["plan"]["success"]
    checks = {c["name"].split(" ")[0]: c for c in summary["sim"]["task_checks"]}
    assert checks["toy"]["passed"], checks


def _user_object(tmp_path, sidecar):
    """A copy of the shipped toy as a user's URDF, with ``sidecar`` beside it."""
    from uamkit.assets import ASSET_ROOT

    (tmp_path / "block.urdf").write_text(
        (ASSET_ROOT / "objects" / "toy" / "model.urdf").read_text()
    )
    if sidecar is not None:
        (tmp_path / "block.uamkit.toml").write_text(sidecar)
    return tmp_path / "block.urdf"


@pytest.mark.parametrize(
    ("sidecar", "message"),
    [
        (
            "[grasps.handle]\nlower = [0,0,0,0,0,0]\nupper = [0,0,0,0,0,0]",
            "names the link 'handle'",
        ),
        ("[grasps.grasp]\nabout = 'nope'\nlower = [0,0,0,0,0,0]\nupper = [0,0,0,0,0,0]", "'nope'"),
        ("[grasps.grasp]\nlower = [0,0,0,0,0,0]\nupper = [0,0,-1,0,0,0]", "upper\\[2\\]"),
        ("[grasps.grasp]\nlower = [0,0,0]\nupper = [0,0,0,0,0,0]", "grasps.grasp.lower"),
        (
            "[grasps.grasp]\nlower = [0,0,0,-4,0,0]\nupper = [0,0,0,4,0,0]",
            "only the yaw may be free",
        ),
        (
            "[surfaces.top]\nlink = 'body'\nlower = [0.1, 0]\nupper = [0.0, 1]\nheight = 0",
            "upper\\[0\\]",
        ),
        ("[grasps.grasp\n", "not valid TOML"),
        ("[grip.grasp]\n", "grip"),
    ],
)
def test_a_bad_affordance_sidecar_is_refused_with_the_file_and_key_named(
    tmp_path, sidecar, message
):
    from uamkit.errors import ModelError
    from uamkit.models.affordances import load_object

    path = _user_object(tmp_path, sidecar)
    with pytest.raises(ModelError, match=message) as info:
        load_object(path)
    assert "block.uamkit.toml" in str(info.value)


def test_a_user_urdf_takes_its_sidecar_and_a_step_narrows_the_region(tmp_path):
    """A user's URDF with a sidecar beside it: the scenario's object has its grasp regions; a
    step narrows one (the goal's region is the narrowed one), asks for the frame itself (a
    point goal), or is refused where it widens the declared region."""
    from uamkit.errors import ScenarioError
    from uamkit.scenario import parse_scenario
    from uamkit.tasks.actions.grasp import grasp_goal

    path = _user_object(
        tmp_path,
        "[grasps.grasp]\nabout = 'body'\nlower = [0,0,-0.01,0,0,-0.5]\nupper = [0,0,0.01,0,0,0.5]\n",
    )

    def scenario(region):
        step = {"name": "pick", "action": "grasp", "object": "block", "link": "grasp"}
        if region is not None:
            step["region"] = region
        return parse_scenario(
            {
                "name": "t",
                "objects": [
                    {"name": "block", "urdf": str(path), "position": [1, 0, 0.5], "movable": True}
                ],
                "steps": [step],
            }
        ).task

    task = scenario(None)
    obj = task.object("block")
    assert obj.affordances.grasps["grasp"].upper[5] == 0.5
    goal = grasp_goal(obj, task.steps[0], 0)
    assert isinstance(goal, RegionGoal)
    np.testing.assert_allclose(goal.regions[0].half_width[[2, 5]], [0.01, 0.5])
    narrow = scenario({"lower": [0, 0, 0, 0, 0, -0.1], "upper": [0, 0, 0.01, 0, 0, 0.1]})
    goal = grasp_goal(obj, narrow.steps[0], 0)
    np.testing.assert_allclose(goal.regions[0].half_width[[2, 5]], [0.005, 0.1])
    assert isinstance(grasp_goal(obj, scenario(False).steps[0], 0), PoseGoal)
    with pytest.raises(ScenarioError, match="must narrow the declared"):
        scenario({"lower": [0, 0, 0, 0, 0, -1.0], "upper": [0, 0, 0, 0, 0, 0.1]})


def test_a_surface_too_small_for_the_object_and_an_unknown_one_are_refused(tmp_path):
    from uamkit.errors import ScenarioError
    from uamkit.scenario import parse_scenario

    path = _user_object(
        tmp_path,
        "[surfaces.tiny]\nlink = 'body'\nlower = [0, 0]\nupper = [0.03, 0.03]\nheight = 0.08\n",
    )

    def scenario(on):
        return parse_scenario(
            {
                "name": "t",
                "objects": [
                    {"name": "stand", "urdf": str(path), "position": [1, 0, 0.5]},
                    {"name": "toy", "model": "toy", "position": [0.5, 0, 0.5]},
                ],
                "steps": [
                    {"name": "pick", "action": "grasp", "object": "toy", "link": "grasp"},
                    {"name": "put", "action": "place", "object": "toy", "on": on},
                ],
            }
        )

    with pytest.raises(ScenarioError, match="does not fit on stand/tiny"):
        scenario("stand/tiny")
    with pytest.raises(ScenarioError, match="declares no surface 'top'; its surfaces: tiny"):
        scenario("stand/top")


def test_the_reach_search_samples_the_region_finding_it_where_only_an_edge_is_free():
    """The reach search draws inside a region goal: a box whose middle and most of whose
    extent lie inside a block is reachable at its free edge (the state found is in the region
    and passes the verifier); shrunk to the blocked part, it is out of reach with the block
    named."""
    from uamkit.planning.reach import goal_reach
    from uamkit.planning.solver import verify_problem

    block = Obstacle("block", Geometry("box", (0.3, 0.3, 0.3)), se3((1.2, 0.0, 1.0)))
    X_W = se3((1.2, 0.0, 1.0))

    def box(y_max):
        lower = np.array([-0.05, -0.05, -0.05, -0.1, -0.1, -0.1])
        return Region(X_W, lower, np.array([0.05, y_max, 0.05, 0.1, 0.1, 0.1]))

    wide = box(0.4)
    problem = _problem([RegionGoal(TCP_FRAME, (wide,), name="edge free")], (block,))
    verdict = goal_reach(problem, samples=3000)
    assert verdict.reachable is True
    d = wide.offsets(problem.vkc.frame_pose(verdict.state, TCP_FRAME))
    assert np.all(np.abs(d) <= wide.half_width + 1e-9) and d[1] > 0.15
    start = dataclasses.replace(problem, start=verdict.state.copy())
    assert verify_problem(start, np.vstack([verdict.state, verdict.state])).ok
    inside = box(0.05)
    blocked = _problem([RegionGoal(TCP_FRAME, (inside,), name="inside")], (block,))
    verdict = goal_reach(blocked, samples=3000)
    assert verdict.reachable is False
    assert verdict.blocked_by is not None and "block" in verdict.blocked_by[1]
    assert "block" in verdict.summary()


def test_a_placement_on_a_surface_keeps_clear_of_an_object_already_there_and_of_the_edge():
    """A toy put ``on`` a table whose middle a second toy already stands on: it ends inside
    the surface less its footprint, clear of the other toy by the safety distance, and the
    plan passes the verifier (which checks both)."""
    from uamkit.scenario import parse_scenario
    from uamkit.tasks.actions.place import footprint_radius
    from uamkit.tasks.runner import plan_steps

    task = parse_scenario(
        {
            "name": "second on the table",
            "robot": {"start": {"base_x": 0.3, "base_z": 1.2}},
            "objects": [
                {"name": "table", "model": "table", "position": [1.0, -0.5, 0.0]},
                {"name": "small", "model": "table", "position": [1.0, 0.6, 0.0]},
                {"name": "toy", "model": "toy", "position": [1.0, -0.5, 0.70]},
                {"name": "other", "model": "toy", "position": [1.0, 0.6, 0.70]},
            ],
            "steps": [
                {"name": "pick", "action": "grasp", "object": "toy", "link": "grasp"},
                {"name": "put", "action": "place", "object": "toy", "on": "small/top"},
            ],
        }
    ).task
    result = plan_steps(task)
    assert result.success, result.failed_step
    placed = result.scenes[-1].objects["toy"].X_W_root.translation
    other = np.array([1.0, 0.6, 0.70])
    r = footprint_radius(task.object("toy").tree)
    assert r == pytest.approx(np.hypot(0.015, 0.015))
    # apart by the safety distance at least (their boxes' nearest faces)
    assert np.max(np.abs(placed[:2] - other[:2])) >= 0.03 + 0.02 - 1e-3
    # on the top, its footprint within the top's extent
    assert abs(placed[0] - 1.0) <= 0.4 - r and abs(placed[1] - 0.6) <= 0.3 - r
    assert 0.70 < placed[2] < 0.71


def test_a_retreat_any_way_backs_off_back_up_or_sideways_not_ahead():
    """The last cure's retreat region set: the TCP the retreat distance back, up (the world's
    vertical) or along its x or y either way is in it (orientation unchanged); ahead, or not
    far enough, is not; the straight retreat has the back region only."""
    from uamkit.tasks.actions.release import retreat_directions, retreat_goal

    X_tcp = se3((1.0, 0.2, 0.8), (0.0, np.pi / 2 + 0.6, 0.3))  # pointing down and forward
    r = 0.06
    straight = retreat_goal(X_tcp, r, 0.05, "back")
    anyway = retreat_goal(X_tcp, r, 0.2, "any", any_way=True)
    dirs = retreat_directions(X_tcp)
    assert len(straight.regions) == 1 and len(anyway.regions) == len(dirs) == 6
    up_in_tcp = X_tcp.rotation.T @ np.array([0.0, 0.0, 1.0])

    def inside(goal, offset_tcp):
        X = X_tcp * pin.SE3(np.eye(3), np.asarray(offset_tcp, dtype=float))
        tol = goal.tolerance() + 1e-9
        return any(np.all(np.abs(reg.offsets(X)[goal.rows]) <= tol) for reg in goal.regions)

    for d in ([0, 0, -1], up_in_tcp, [1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0]):
        d = np.asarray(d, dtype=float)
        assert inside(anyway, (r + 0.01) * d), d
        assert not inside(anyway, 0.5 * r * d), d  # not far enough
    assert not inside(anyway, [0, 0, r + 0.01])  # ahead, into what it let go of
    assert inside(straight, [0, 0, -r - 0.01]) and not inside(straight, [r + 0.01, 0, 0])
    # pointing down, up is straight back; pointing level, up is along one of its sides: one
    # region fewer
    assert len(retreat_directions(se3(rpy=(np.pi, 0.0, 0.0)))) == 5
    assert len(retreat_directions(se3(rpy=(0.0, np.pi / 2, 0.0)))) == 5
