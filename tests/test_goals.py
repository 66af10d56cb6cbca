"""Goal-level tasks: the goal language, the PDDL abstraction and Fast Downward's sequences,
the steps they become, motion feedback, and the shipped tasks given as goals, planned and
flown."""

from __future__ import annotations

import dataclasses
import json
import tomllib
from pathlib import Path

import numpy as np
import pytest

from uamkit.cli.main import main
from uamkit.errors import ScenarioError
from uamkit.pipeline import plan_task, simulate_plan, write_plan_results
from uamkit.scenario import Scenario, load_scenario, parse_scenario, scenario_path
from uamkit.tasks.goals import Inside, Installed, JointAt
from uamkit.tasks.runner import check_task, plan_steps, robot_platform
from uamkit.tasks.symbolic import Abstraction, solve

FAST = {"waypoints": 30}


def _raw(name: str) -> dict:
    return tomllib.loads(scenario_path(name).read_text())


def _scenario(raw: dict, tmp: Path | None = None) -> Scenario:
    return parse_scenario(raw, source="<test>", base=tmp)


def _sequence(s: Scenario) -> list[str]:
    """The symbolic plan's action names for ``s`` (no motion planned)."""
    task = s.task
    scene = check_task(task, robot_platform(task))
    world = Abstraction(task.goals, scene, task.name)
    found = solve(world.problem())
    assert found.actions is not None
    steps, _ = world.steps(list(found.actions), task.goals.planner)
    return [f"{st.action}:{getattr(st, 'object', '')}" for st in steps]


# --- the language -----------------------------------------------------------------------


def test_goals_are_read_with_names_checked() -> None:
    s = load_scenario("drawer_goals")
    goals = s.task.goals.goals
    assert goals[0] == Inside(0, "toy", "cabinet", "drawer")
    assert goals[1] == JointAt(1, "cabinet", "drawer_joint", "closed", 0.0)
    bulb = load_scenario("lightbulb_goals").task.goals.goals
    assert bulb == (Installed(0, "bulb", "socket", "receptacle"),)
    assert s.task.steps == ()


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"steps": [{"action": "release"}]}, "not both"),
        ({"goals": [{"object": "toy", "inside": "table"}]}, "'table' has no containers"),
        ({"goals": [{"object": "toy", "inside": "cabinet/shelf"}]}, "no container 'shelf'"),
        ({"goals": [{"object": "toy", "on": "cabinet/top"}]}, "its surfaces: drawer"),
        ({"goals": [{"object": "cabinet", "joint": "hinge", "state": "open"}]}, "no moving joint"),
        ({"goals": [{"object": "cabinet", "joint": "drawer_joint", "state": "ajar"}]}, '"open" or'),
        ({"goals": [{"object": "cabinet", "joint": "drawer_joint", "value": 2.0}]}, "outside the"),
        ({"goals": [{"object": "cabinet", "inside": "cabinet"}]}, "is fixed"),
        ({"goals": [{"object": "toy", "inside": "cabinet", "on": "table/top"}]}, "exactly one"),
        ({"goals": [{"object": "toy", "inside": "cabinet", "state": "open"}]}, "does not go"),
        ({"goals": [{"object": "toy"}]}, "exactly one"),
        ({"goals": []}, "at least one"),
        ({"task_planner": {"rounds": 0}}, "task_planner.rounds"),
    ],
)
def test_bad_goals_are_refused_by_name(change: dict, message: str) -> None:
    raw = {**_raw("drawer_goals"), **change}
    with pytest.raises(ScenarioError, match=message) as info:
        _scenario(raw)
    assert str(info.value).startswith("<test>: ")


def test_two_goals_on_one_thing_are_refused() -> None:
    raw = _raw("drawer_goals")
    raw["goals"].append({"object": "toy", "on": "table/top"})
    with pytest.raises(ScenarioError, match=r"goals\[2\]: 'toy' has a goal already"):
        _scenario(raw)


# --- the sequences (task planning only) ------------------------------------------------------


def test_the_shipped_tasks_get_the_papers_sequences() -> None:
    drawer = [
        "grasp:cabinet",
        "articulate:cabinet",
        "grasp:toy",
        "place:toy",
        "grasp:cabinet",
        "articulate:cabinet",
    ]
    assert _sequence(load_scenario("drawer_goals")) == drawer
    assert _sequence(load_scenario("cabinet_goals")) == drawer
    assert _sequence(load_scenario("lightbulb_goals")) == [
        "goto:",
        "grasp:bulb",
        "goto:",
        "insert:bulb",
    ]


def test_a_drawer_that_starts_open_is_not_opened_again() -> None:
    raw = _raw("drawer_goals")
    raw["objects"][0]["joints"] = {"drawer_joint": 0.30}
    assert _sequence(_scenario(raw)) == [
        "grasp:toy",
        "place:toy",
        "grasp:cabinet",
        "articulate:cabinet",
    ]


def test_two_toys_into_one_drawer_open_and_close_it_once() -> None:
    raw = _raw("drawer_goals")
    raw["objects"].append({"name": "toy2", "model": "toy", "position": [1.9, 1.25, 0.70]})
    raw["goals"].insert(1, {"object": "toy2", "inside": "cabinet"})
    seq = _sequence(_scenario(raw))
    assert seq.count("articulate:cabinet") == 2  # one opening, one closing
    assert len(seq) == 8
    assert seq[0] == "grasp:cabinet" and seq[-1] == "articulate:cabinet"


def test_a_goal_already_true_gives_no_steps(tmp_path: Path) -> None:
    s = load_scenario("drawer_goals")
    drawer = s.object("cabinet").link_poses()["drawer"]
    raw = _raw("drawer_goals")
    # the toy already in the (closed) drawer: both goals hold
    raw["objects"][2]["position"] = drawer.act(np.array([-0.1, 0.0, -0.07])).tolist()
    s = _scenario(raw)
    assert _sequence(s) == []
    plan = plan_task(s)
    assert plan.success and plan.steps == ()
    doc = json.loads(write_plan_results(plan, tmp_path).read_text())
    assert doc["task_planner"]["sequence"] == []
    # and the drawer alone: its goal holds, only the toy's is planned
    raw["goals"] = [{"object": "cabinet", "joint": "drawer_joint", "state": "closed"}]
    assert _sequence(_scenario(raw)) == []


# --- what cannot be done ----------------------------------------------------------------------


def _tray(tmp: Path) -> None:
    """A tray whose one surface (20 x 20 mm) is too small for the toy."""
    (tmp / "tray.urdf").write_text(
        """<robot name="tray"><link name="base"><collision><geometry><box size="0.1 0.1 0.02"/>
        </geometry></collision></link></robot>"""
    )
    (tmp / "tray.uamkit.toml").write_text(
        '[surfaces.top]\nlink = "base"\nlower = [-0.01, -0.01]\nupper = [0.01, 0.01]\nheight = 0.01\n'
    )


def test_a_container_too_small_is_refused_with_exit_2(tmp_path: Path, capsys) -> None:
    _tray(tmp_path)
    raw = _raw("drawer_goals")
    raw["objects"].append({"name": "tray", "urdf": "tray.urdf", "position": [1.5, 1.0, 0.5]})
    raw["goals"] = [{"object": "toy", "on": "tray/top"}]
    path = tmp_path / "small.toml"
    import tomli_w

    path.write_text(tomli_w.dumps(raw))
    assert main(["plan", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "goals[0]" in err and "does not fit on tray/top" in err
    assert "Traceback" not in err


def test_a_receptacle_out_of_reach_fails_with_the_goal_named(tmp_path: Path, capsys) -> None:
    raw = _raw("lightbulb_goals")
    # a cupboard stands under the socket, its top 4 cm below the socket's opening: nothing
    # can come up into the socket from below
    raw["obstacles"].append(
        {"name": "cupboard", "box": [0.6, 0.6, 2.12], "position": [2.6, 0.0, 1.06]}
    )
    raw["planner"] = {**raw.get("planner", {}), **FAST}
    # two rounds: the sequence without cures, then "no other sequence" (the cures would come
    # next, and take half a minute to find the same)
    raw["task_planner"] = {"rounds": 2}
    import tomli_w

    path = tmp_path / "high.toml"
    path.write_text(tomli_w.dumps(raw))
    assert main(["plan", str(path), "--out", str(tmp_path / "out")]) == 1
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err
    assert "bulb installed in socket/receptacle" in captured.err
    doc = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert doc["success"] is False
    assert doc["task_planner"]["rounds"][0]["learnt"].startswith("bulb, held by grasp")


# --- motion feedback ------------------------------------------------------------------------


def test_a_motion_failure_is_fed_back_and_the_next_sequence_plans(tmp_path: Path) -> None:
    """A crate fills the cabinet's shelf: putting the toy there fails, the task planner
    learns it and puts the toy on the cabinet's floor instead; the first three steps are
    taken as the first round planned them."""
    raw = _raw("cabinet_goals")
    raw["obstacles"].append(
        {"name": "crate", "box": [0.34, 0.42, 0.20], "position": [1.0, 0.0, 0.862]}
    )
    plan = plan_task(_scenario(raw))
    assert plan.success
    first, second = plan.rounds
    assert first.failed_step == 3 and "cannot be put on cabinet/shelf" in first.learnt
    assert not first.cures  # the other sequence before the cures
    assert second.failed_step is None and second.reused_steps == 3
    assert [s.name for s in plan.steps][3] == "put toy into cabinet/floor"
    doc = json.loads(write_plan_results(plan, tmp_path).read_text())
    assert doc["task_planner"]["feedback_rounds"] == 1
    # the steps taken over are bit for bit what planning the second sequence anew gives
    fresh = plan_steps(plan.task)
    assert fresh.success
    for a, b in zip(plan.steps, fresh.steps, strict=True):
        for sa, sb in zip(a.segments, b.segments, strict=True):
            np.testing.assert_array_equal(sa.waypoints, sb.waypoints)
    assert "(ok-place toy toy__grasp_side cabinet__floor)" in (tmp_path / "task.pddl").read_text()
    assert (
        "(ok-place toy toy__grasp_side cabinet__shelf)" not in (tmp_path / "task.pddl").read_text()
    )


# --- planned and flown -------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("task", "n"), [("drawer_goals", 6), ("cabinet_goals", 6), ("lightbulb_goals", 4)]
)
def test_the_shipped_goal_tasks_plan_and_fly(task: str, n: int) -> None:
    s = load_scenario(task)
    plan = plan_task(s)
    assert plan.success and len(plan.steps) == n
    assert len(plan.rounds) == 1 and plan.rounds[0].failed_step is None
    flight = simulate_plan(plan, s)
    assert flight.success, flight.summary["task_checks"]


def test_a_thing_put_on_another_table_and_a_final_hover_plan() -> None:
    """``on`` a surface and the robot's hover: pick the toy up (from above, the grasp its
    model lists first), put it on the second table, hover where asked."""
    raw = _raw("drawer_goals")
    raw["objects"].append({"name": "side_table", "model": "table", "position": [2.0, -0.6, 0.0]})
    raw["goals"] = [
        {"object": "toy", "on": "side_table/top"},
        {"robot": {"position": [2.1, 0.3, 1.2]}},
    ]
    plan = plan_task(_scenario(raw))
    assert plan.success, plan.failed_step and plan.failed_step.error
    assert [s.name for s in plan.steps] == [
        "pick up toy",
        "put toy on side_table/top",
        "hover at the end",
    ]
    body = plan.scenes[-1]
    np.testing.assert_allclose(
        [body.value("base_x"), body.value("base_y"), body.value("base_z")],
        [2.1, 0.3, 1.2],
        atol=0.01,
    )
    toy = plan.scenes[-1].objects["toy"].X_W_root.translation
    assert abs(toy[1] + 0.6) < 0.3 and abs(toy[2] - 0.70) < 0.01


def _solve_room(_: int) -> int:
    s = load_scenario("room")
    world = Abstraction(s.task.goals, check_task(s.task, robot_platform(s.task)), s.task.name)
    found = solve(world.problem())
    return -1 if found.actions is None else len(found.actions)


def test_task_planners_running_at_once_do_not_disturb_each_other() -> None:
    """Two processes solving at once (a campaign's workers) each get their own plan (Fast
    Downward's intermediate file is private to each call)."""
    import multiprocessing

    with multiprocessing.get_context("spawn").Pool(2) as pool:
        lengths = pool.map(_solve_room, range(6))
    assert lengths == [lengths[0]] * 6 and lengths[0] > 0


def test_a_campaign_takes_a_goal_scenario_unchanged(tmp_path: Path) -> None:
    """``uamkit campaign`` over a goal-level scenario (with [vary]) plans each instance
    through the task planner and records the task planner's figures."""
    import tomli_w

    from uamkit.campaign.run import run_campaign
    from uamkit.campaign.spec import load_spec

    raw = _raw("lightbulb_goals")
    raw["vary"] = {"objects.bulb.position": {"uniform": [[1.45, -0.1, 0.7], [1.55, 0.1, 0.7]]}}
    (tmp_path / "bulb.toml").write_text(tomli_w.dumps(raw))
    (tmp_path / "spec.toml").write_text(
        '[campaign]\nscenario = "bulb.toml"\ntrials = 2\nmode = "plan"\n'
    )
    run_campaign(load_spec(tmp_path / "spec.toml"), tmp_path / "out", workers=0)
    doc = json.loads((tmp_path / "out" / "campaign.json").read_text())
    assert doc["planning"]["successes"] == 2, doc["failures"]
    assert doc["goal_level"]["steps"] == {"4": 2}


def test_a_joint_of_a_model_without_declarations_opens_to_its_limit(tmp_path: Path) -> None:
    """A URDF with no sidecar: the handle is the one grasp-named link the joint moves, open
    its far limit."""
    import shutil

    from uamkit.assets import ASSET_ROOT

    shutil.copy(ASSET_ROOT / "objects" / "drawer_cabinet" / "model.urdf", tmp_path / "chest.urdf")
    raw = _raw("drawer_goals")
    raw["objects"][0] = {**raw["objects"][0], "urdf": "chest.urdf"}
    del raw["objects"][0]["model"]
    raw["goals"] = [{"object": "cabinet", "joint": "drawer_joint", "state": "open"}]
    s = _scenario(raw, tmp_path)
    assert s.task.goals.goals[0].value == pytest.approx(0.32)  # the limit
    task = s.task
    world = Abstraction(task.goals, check_task(task, robot_platform(task)), task.name)
    steps, _ = world.steps(list(solve(world.problem()).actions), task.goals.planner)
    assert [(st.action, getattr(st, "link", None)) for st in steps] == [
        ("grasp", "handle_grasp"),
        ("articulate", None),
    ]
    assert steps[1].value == pytest.approx(0.32)


def test_a_goto_after_a_handle_lets_go_of_it_first() -> None:
    """A bulb picked with its straight approach (a goto) after the chest's drawer was moved:
    the gripper lets go of the handle before the goto (a goto may not drag a door); the same
    sequence's grasp of a toy needs no release (the grasp lets go itself)."""
    from uamkit.tasks.symbolic import SymbolicAction as A

    s = load_scenario("room")
    world = Abstraction(s.task.goals, check_task(s.task, robot_platform(s.task)), s.task.name)
    j = "chest__drawer_joint"
    opened = [
        A("grasp-handle", (j,)),
        A("move-joint", (j, f"{j}__closed", f"{j}__open")),
        A("let-go", (j,)),
    ]
    bulb = A("pick", ("bulb", "bulb__grasp", "bench__top", "on__bench__top", "free", "free__open"))
    steps, origin = world.steps([*opened, bulb], s.task.goals.planner)
    assert [st.action for st in steps] == ["grasp", "articulate", "release", "goto", "grasp"]
    assert origin == (0, 1, 3, 3, 3)
    toy = A("pick", ("toy", "toy__grasp", "table__top", "on__table__top", "free", "free__open"))
    steps, _ = world.steps([*opened, toy], s.task.goals.planner)
    assert [st.action for st in steps] == ["grasp", "articulate", "grasp"]
    check_task(
        dataclasses.replace(s.task, steps=world.steps([*opened, bulb], s.task.goals.planner)[0]),
        robot_platform(s.task),
    )
