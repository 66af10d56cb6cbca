"""A step whose goal is out of reach however the steps before it are done is answered at once
(the sequence planner's short reach search on a relaxed goal problem, uamkit.tasks.reach), and
the relaxed problem keeps every state the real one could end at."""

from __future__ import annotations

import re

import numpy as np
import pinocchio as pin
import pytest

from uamkit.bench.task import OUT_OF_REACH
from uamkit.campaign.trial import run_trial
from uamkit.models.platform import TCP_FRAME
from uamkit.pipeline import plan_task
from uamkit.planning.goals import Region, RegionGoal
from uamkit.planning.reach import goal_reach
from uamkit.scenario import load_scenario
from uamkit.spatial import se3
from uamkit.tasks.actions import base
from uamkit.tasks.actions.grasp import grasp_goal, grasp_ways
from uamkit.tasks.reach import _compose, _grid, relaxed_problem, step_reach
from uamkit.tasks.runner import HELD_AS_NEEDED, _Verdicts
from uamkit.tasks.steps import ArticulateStep, GraspStep, InsertStep, PlaceStep

BLOCKER = re.compile(r"[\w]+ / [\w]+ stay \d+ mm short of their clearance")


def test_a_placement_out_of_reach_is_answered_at_once_naming_what_blocks_it(monkeypatch):
    """The shipped out-of-reach cabinet (the toy by the hinge, the door 75 deg open): the
    placement is answered "out of reach" with the pair in the way, after one planner call for
    it (no cure tried: no other way of the grasp before, no other end state), and the full
    reach search on the relaxed problem agrees."""
    calls: list[str] = []
    real = base.plan

    def counting(problem, **kwargs):
        calls.append(problem.name)
        return real(problem, **kwargs)

    monkeypatch.setattr(base, "plan", counting)
    result = plan_task(load_scenario(OUT_OF_REACH))
    failed = result.failed_step
    assert failed is not None and failed.index == 3 and failed.failure == "out of reach"
    assert "out of reach however the steps before it are done" in (failed.error or "")
    assert BLOCKER.search(failed.error or ""), failed.error
    assert calls.count("put the toy into the cabinet: carry") == 1
    assert calls.count("ungrasp the handle and pick up the toy: approach") == 1  # no backtrack
    (problem,) = failed.problems
    (goal,) = problem.goals
    assert isinstance(goal, RegionGoal) and goal.frame == TCP_FRAME
    assert not any(f.name.startswith("toy__") for f in problem.vkc.model.frames)  # no toy
    full = goal_reach(problem)  # 20000 samples, 40 polished
    assert full.reachable is False and full.samples > 10000


def _goal_segment(result, step):
    if isinstance(step, ArticulateStep):
        (segment,) = result.segments
        return segment
    suffix = {GraspStep: ": approach", PlaceStep: ": carry", InsertStep: ": insert"}[type(step)]
    return next(s for s in result.segments if s.name.endswith(suffix))


def _assert_ends_inside(problem, seg, name, off=0.0):
    """The segment's last waypoint is inside the relaxed ``problem``'s goal (within its
    tolerance and one point tolerance more, ``off`` more in position)."""
    n = seg.n_robot
    q = problem.vkc.state(dict(zip(seg.joint_names[:n], seg.waypoints[-1, :n], strict=True)))
    data = problem.vkc.model.createData()
    pin.framesForwardKinematics(problem.vkc.model, data, q)
    (goal,) = problem.goals
    r = goal.residual(problem.vkc, data, q)
    slack = goal.tolerance() + goal.point_tolerance()[goal.rows]
    slack[: min(3, len(slack))] += off
    assert np.all(np.abs(r) <= slack), (name, r, slack)


@pytest.mark.parametrize("name", ["drawer", "cabinet", "lightbulb"])
def test_the_relaxed_goal_holds_where_each_shipped_step_ends(name):
    """Each grasp, articulation, placement and insertion of the shipped tasks ends inside its
    relaxed goal (the TCP anywhere under any way and hold: within the goal's tolerance, and one
    point tolerance more for a hold between grid points), on a chain without the carried or
    articulated object's joints."""
    plan = plan_task(load_scenario(name))
    assert plan.success
    checked = 0
    for k, step in enumerate(plan.task.steps):
        problem = relaxed_problem(plan.task, plan.platform, plan.scenes[k], k)
        if not isinstance(step, GraspStep | PlaceStep | InsertStep | ArticulateStep):
            assert problem is None
            continue
        assert problem is not None and not problem.vkc.chain_constraints  # free flight
        _assert_ends_inside(problem, _goal_segment(plan.steps[k], step), step.name)
        checked += 1
    assert checked >= 2


def test_holds_compose_exactly_with_a_pose_goal():
    """A carried frame at one pose and the TCP anywhere in a hold region relative to it: the
    composed region holds exactly the TCP poses the holds give (offsets equal to the hold's)."""
    rng = np.random.default_rng(3)
    X_goal = se3((0.4, -0.2, 0.9), (0.1, -0.2, 1.3))
    hold = Region(
        se3((0.0, 0.01, 0.03), (0.0, 0.0, 0.5)),
        np.array([0.0, 0.0, -0.015, 0.0, 0.0, -0.3]),
        np.array([0.0, 0.0, 0.01, 0.0, 0.0, 0.3]),
        se3((0.0, 0.0, 0.02), (np.pi, 0.0, 0.0)),
    )
    (composed,), lever, _ = _compose(
        (Region(X_goal, np.zeros(6), np.zeros(6)),), [hold], np.ones(6)
    )
    assert lever >= np.linalg.norm(hold.pose(np.zeros(6)).translation)
    for _ in range(20):
        d = hold.sample(rng)
        X_tcp = X_goal * hold.pose(d)  # the hold's TCP pose in the carried frame, carried there
        assert np.allclose(composed.offsets(X_tcp), d, atol=1e-9)


def test_a_region_goal_composes_with_a_grid_of_holds():
    """A carried frame anywhere in a region: each grid point of the hold, carried to any
    point of the region, is in one of the composed regions; the grid keeps both ends and
    points at most the spacing apart."""
    hold = Region(
        pin.SE3.Identity(),
        np.array([0.0, 0.0, -0.015, 0.0, 0.0, 0.0]),
        np.array([0.0, 0.0, 0.01, 0.0, 0.0, 0.0]),
    )
    points = _grid(hold, np.full(6, 0.01))
    z = sorted(p[2] for p in points)
    assert z[0] == pytest.approx(-0.0125) and z[-1] == pytest.approx(0.0125)
    assert np.all(np.diff(z) <= 0.01 + 1e-12) and len(points) == 4
    goal = Region(
        se3((1.0, 0.0, 0.3)),
        np.array([-0.1, -0.1, 0, 0, 0, -np.pi]),
        np.array([0.1, 0.1, 0, 0, 0, np.pi]),
    )
    composed, lever, _ = _compose((goal,), [hold], np.full(6, 0.01))
    assert len(composed) == len(points) and lever == 0.0
    rng = np.random.default_rng(0)
    for region, p in zip(composed, points, strict=True):
        X_frame = goal.pose(goal.sample(rng))
        X_tcp = X_frame * hold.pose(p)
        d = region.offsets(X_tcp)
        assert np.all(np.abs(d[:5]) <= region.half_width[:5] + 1e-9)


def test_a_campaign_checks_the_planners_out_of_reach_with_the_full_search():
    """The cabinet family with points over the whole shelf: its first instance asks for a
    point the platform cannot reach; the trial's record has the planner's "out of reach" and
    the full search's confirmation."""
    doc = {
        "campaign": {
            "family": "cabinet_points",
            "trials": 1,
            "mode": "plan",
            "redraw_out_of_reach": False,
        }
    }
    row = run_trial(doc, 0)
    assert row["plan_failure"] == "out of reach", row["plan_error"]
    assert row["reach_confirmed"] is True and row["out_of_reach"] == 0
    assert BLOCKER.search(row["plan_error"])


def test_a_goal_in_reach_gets_the_cures_as_before():
    """Where the relaxed goal is within reach, the verdict says so (and the sequence planner
    goes on to its cures): the shipped cabinet's placement."""
    plan = plan_task(load_scenario("cabinet"))
    verdict = step_reach(plan.task, plan.platform, plan.scenes[3], 3)
    assert verdict is not None and not verdict.out_of_reach
    (goal,) = verdict.problem.goals
    assert isinstance(goal, RegionGoal) and goal.frame == TCP_FRAME


CLOSING = max(s.index for s in load_scenario("drawer").task.steps if s.action == "articulate")


def _drawer_planned_with(monkeypatch, grasp, articulate):
    """The drawer planned with the runner's grasp and articulate actions replaced (each hook
    calls the action it replaces); its plan, which must succeed."""
    from uamkit.tasks import runner

    monkeypatch.setitem(runner.ACTIONS, "grasp", grasp)
    monkeypatch.setitem(runner.ACTIONS, "articulate", articulate)
    plan = runner.plan_steps(load_scenario("drawer").task)
    assert plan.success, plan.failed_step and plan.failed_step.error
    return plan


def test_a_closing_that_fails_from_its_grasp_is_cured_by_the_hold_its_goal_needs(monkeypatch):
    """The shipped drawer task with its closing made to fail ("goal unreachable") unless the
    handle was grasped again where the short search's goal state for the closing holds it: the
    first cure plans the re-grasp at that hold (noted), the closing then plans, and the
    re-grasp's TCP ends on the hold."""
    from uamkit.errors import PlanningError
    from uamkit.tasks import runner

    holds: list = []
    grasp, articulate = runner.ACTIONS["grasp"], runner.ACTIONS["articulate"]

    def recording_grasp(ctx, scene, step):
        holds.append(ctx.hold)
        return grasp(ctx, scene, step)

    def picky_articulate(ctx, scene, step):
        if step.index == CLOSING and holds[-1] is None:
            raise PlanningError("the chain does not close", category="goal unreachable")
        return articulate(ctx, scene, step)

    plan = _drawer_planned_with(monkeypatch, recording_grasp, picky_articulate)
    closing, regrasp = plan.steps[CLOSING], plan.steps[CLOSING - 1]
    assert any(HELD_AS_NEEDED in note for note in closing.notes), closing.notes
    assert closing.backtracks == 1
    hold = holds[-1]
    assert hold is not None
    approach = next(s for s in regrasp.segments if s.name.endswith(": approach"))
    vkc = approach.problem.vkc
    X_end = vkc.frame_pose(approach.waypoints[-1], TCP_FRAME)
    assert np.linalg.norm(X_end.translation - hold.translation) <= 0.003 * np.sqrt(3) + 1e-6


def test_the_hold_a_closing_needs_is_a_grasp_of_the_handle():
    """For the shipped cabinet's closing, the hold the short search's goal state needs, carried
    to the handle as the re-grasp finds it, is inside the handle's grasp region (one of its
    ways)."""
    plan = plan_task(load_scenario("cabinet"))
    task, k = plan.task, 5
    verdicts = _Verdicts(task, plan.platform)
    reach = verdicts.get(plan.scenes[k], k)
    assert reach is not None and not reach.out_of_reach and reach.hold is not None
    regrasp = task.steps[k - 1]
    X_tcp = verdicts.hold_for(plan.scenes[k - 1], k, regrasp)
    assert X_tcp is not None
    assert verdicts.hold_for(plan.scenes[k - 1], k, task.steps[k - 2]) is None  # not a grasp
    obj = plan.scenes[k - 1].objects["cabinet"]
    ways = [grasp_goal(obj, regrasp, w) for w in range(grasp_ways(regrasp, obj))]
    inside = []
    for goal in ways:
        (region,) = goal.regions
        d = region.offsets(X_tcp)
        tol = np.maximum(region.half_width, goal.point_tolerance()) + goal.point_tolerance()
        inside.append(bool(np.all(np.abs(d) <= tol)))
    assert any(inside)


@pytest.mark.parametrize("name", ["drawer", "cabinet", "lightbulb"])
def test_the_predicted_scenes_are_relaxations_of_the_planned_ones(name):
    """Before each step, the scene predicted from the start alone (what is held, the joints
    the articulations before set, the objects nobody moved) holds what the planned scene holds,
    has its articulated joints at the planned values (within the articulation's tolerance),
    keeps no object the planned scene lacks, and its relaxed goal holds where the step ends
    (within the distance the planned articulations ended from their goal values: the goal of
    a placement into a drawer moves with it)."""
    from uamkit.tasks.reach import predicted_scenes

    plan = plan_task(load_scenario(name))
    assert plan.success
    predicted = predicted_scenes(plan.task, plan.scenes[0])
    checked = 0
    for k, step in enumerate(plan.task.steps):
        if k not in predicted:
            continue
        guess, real = predicted[k], plan.scenes[k]
        if not isinstance(step, GraspStep):
            assert guess.holding == real.holding, step.name
        assert set(guess.objects) <= set(real.objects)
        off = 0.0  # how far the planned articulations ended from the values predicted (m, rad)
        for n, obj in guess.objects.items():
            for joint, value in obj.q.items():
                off = max(off, abs(value - real.objects[n].q[joint]))
        assert off <= 0.0101, step.name  # within the articulations' joint tolerance
        problem = relaxed_problem(plan.task, plan.platform, guess, k)
        if problem is None:
            continue
        # a drawer's opening moves its goal by as much (m); a door's, times a lever < 1 m
        _assert_ends_inside(problem, _goal_segment(plan.steps[k], step), step.name, off)
        checked += 1
    assert checked >= 2


def test_a_later_step_out_of_reach_ends_the_task_before_the_cures_of_an_earlier_one(monkeypatch):
    """The shipped out-of-reach cabinet with its door's opening made to fail at first: before
    any cure of the opening, the later placement's goal is found out of reach (on the scene
    the steps before it leave), and the task fails there, no cure tried."""
    from uamkit.errors import PlanningError
    from uamkit.tasks import runner

    calls: list[int] = []

    def failing_articulate(ctx, scene, step):
        calls.append(step.index)
        raise PlanningError("the chain does not close", category="chain")

    monkeypatch.setitem(runner.ACTIONS, "articulate", failing_articulate)
    result = plan_task(load_scenario(OUT_OF_REACH))
    failed = result.failed_step
    assert failed is not None and failed.index == 3 and failed.failure == "out of reach"
    assert "step 2 failed before it: chain" in (failed.error or "")
    assert BLOCKER.search(failed.error or ""), failed.error
    assert calls == [1]  # the opening tried once: no cure
    assert [s.index for s in result.steps] == [0, 3]
    (problem,) = failed.problems
    assert goal_reach(problem).reachable is False  # the full search agrees


def test_a_later_steps_verdict_does_not_mind_a_start_its_scene_collides_with():
    """The cabinet family's trial 38 starts where the opened door swings: the scene predicted
    for the re-grasp of the handle has the robot's start in the door, which the verdict (asked
    about the goal only) does not mind."""
    from uamkit.campaign.spec import load_spec
    from uamkit.errors import PlanningError
    from uamkit.scenario import parse_scenario
    from uamkit.tasks.actions import ActionContext
    from uamkit.tasks.reach import predicted_scenes
    from uamkit.tasks.runner import check_task, robot_platform

    inst, _, _ = load_spec("cabinet").instance(38, 0)
    task = parse_scenario(inst.raw).task
    platform = robot_platform(task)
    predicted = predicted_scenes(task, check_task(task, platform))
    regrasp = max(k for k in predicted if isinstance(task.steps[k], GraspStep))
    ctx = ActionContext(platform, task.steps[regrasp].planner)
    with pytest.raises(PlanningError, match="starts in collision"):  # the case is the one meant
        base.segment_problem(ctx, predicted[regrasp], [], name="start")
    for k, scene in predicted.items():
        reach = step_reach(task, platform, scene, k)
        assert reach is not None and reach.verdict.reachable, task.steps[k].name


def test_held_as_needed_then_failing_on_the_way_tries_that_hold_toward_other_end_states(
    monkeypatch,
):
    """The shipped drawer task with its closing made to fail unless the re-grasp took the hold
    the short search's goal state needs ("goal unreachable") and then, from the first end state
    of that re-grasp, on the way ("collision"): the backtrack plans the re-grasp at the same hold
    toward another end state, and the closing plans from there."""
    from uamkit.errors import PlanningError
    from uamkit.tasks import runner

    tries: list = []
    grasp, articulate = runner.ACTIONS["grasp"], runner.ACTIONS["articulate"]

    def recording_grasp(ctx, scene, step):
        tries.append((ctx.hold, bool(ctx.avoid)))
        return grasp(ctx, scene, step)

    def picky_articulate(ctx, scene, step):
        if step.index == CLOSING:
            hold, away = tries[-1]
            if hold is None:
                raise PlanningError("the chain does not close", category="goal unreachable")
            if not away:
                raise PlanningError("a generator strikes the chest", category="collision")
        return articulate(ctx, scene, step)

    plan = _drawer_planned_with(monkeypatch, recording_grasp, picky_articulate)
    closing = plan.steps[CLOSING]
    assert any(f"{HELD_AS_NEEDED}, toward another end state" in n for n in closing.notes)
    assert closing.backtracks == 2  # held as needed, then the same hold elsewhere
    held = [t for t in tries if t[0] is not None]
    assert [away for _, away in held] == [False, True]
    assert held[0][0] is held[1][0]  # the same hold
