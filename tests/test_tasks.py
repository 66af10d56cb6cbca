"""Sequential tasks: the shipped scenarios plan end to end, the scene carries over, a user's
own URDF works, and bad scenario files are refused with a clear message."""

from __future__ import annotations

import dataclasses
import importlib
import json
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pytest

from uamkit.cli.main import main
from uamkit.errors import ScenarioError
from uamkit.pipeline import plan_task
from uamkit.planning.verify import verify_trajectory
from uamkit.scenario import load_scenario, parse_scenario, scenario_path
from uamkit.typed_config import Key, Keys

SCENARIOS = {name: scenario_path(name) for name in ("drawer", "cabinet", "lightbulb")}


@pytest.fixture(scope="module")
def plans(shipped):
    return {name: shipped[name][0] for name in SCENARIOS}


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_shipped_scenarios_plan_and_verify_densely(plans, name):
    """Every step plans; each segment passes a denser independent check and starts where the last ended."""
    plan = plans[name]
    assert plan.success, plan.failed_step.error if plan.failed_step else ""
    assert len(plan.steps) == {"drawer": 6, "cabinet": 6, "lightbulb": 4}[name]
    previous = plan.scenes[0].q
    for step in plan.steps:
        for seg in step.segments:
            p = seg.problem
            report = verify_trajectory(
                p.vkc,
                seg.waypoints,
                p.goals,
                p.options.safety_distance_m,
                pair_safety=p.pair_safety,
                substeps=16,
                max_step=p.max_step(),
            )
            assert report.ok, f"{seg.name}: {report.summary()}"
            np.testing.assert_allclose(seg.robot_waypoints[0], previous, atol=1e-9)
            previous = seg.robot_waypoints[-1]


def test_drawer_task_leaves_the_toy_in_the_closed_drawer(plans):
    """After the drawer task the drawer is shut and the toy rests inside it."""
    final = plans["drawer"].scenes[-1]
    cab = final.objects["cabinet"]
    assert cab.q["drawer_joint"] == pytest.approx(0.0, abs=0.001)  # closed means closed
    X_drawer = cab.link_poses()["drawer"]
    p = X_drawer.actInv(final.objects["toy"].X_W_root).translation
    assert -0.33 < p[0] < 0.0 and abs(p[1]) < 0.2 and p[2] == pytest.approx(-0.065, abs=0.01)
    assert final.supports["toy"][:2] == ("cabinet", "drawer")


def test_cabinet_task_leaves_the_toy_on_the_shelf_behind_the_door(plans):
    """The toy stands on the shelf inside the carcass, the door is closed."""
    final = plans["cabinet"].scenes[-1]
    cab = final.objects["cabinet"]
    assert cab.q["door_joint"] == pytest.approx(0.0, abs=0.005)  # closed means closed
    p = cab.X_W_root.actInv(final.objects["toy"].X_W_root).translation
    assert 0.0 < p[0] < 0.19 and p[2] == pytest.approx(0.265, abs=0.01)
    R = final.objects["toy"].X_W_root.rotation
    assert R[2, 2] > 0.99  # upright


def test_bulb_ends_in_its_socket(plans):
    """The bulb's base tip sits 10 mm up the receptacle, pointing into it, and the gripper let go."""
    final = plans["lightbulb"].scenes[-1]
    tip = final.objects["bulb"].link_poses()["base_tip"]
    rec = final.objects["socket"].link_poses()["receptacle"]
    e = rec.actInv(tip)
    np.testing.assert_allclose(e.translation, [0, 0, 0.01], atol=0.003)
    assert e.rotation[2, 2] > 0.99
    assert final.holding is None
    # the platform flew inverted enough to point the arm up
    roll = [seg.robot_waypoints[:, 3] for seg in plans["lightbulb"].steps[2].segments]
    assert np.max(np.abs(np.concatenate(roll))) > np.pi / 2


def test_bulb_task_succeeds_in_closed_loop(plans, shipped):
    """Task 1 flown in the simulator with the default noise and delay: the platform flips, the
    bulb is let go inside the socket's funnel and ends seated; tracking stays tight."""
    from uamkit.sim.metrics import task_checks

    scenario = load_scenario(SCENARIOS["lightbulb"])
    plan = plans["lightbulb"].plan
    result = shipped["lightbulb"][1]  # flown with the scenario's settings, the paper's
    assert result.stable
    checks = task_checks(result, scenario.world, plan)
    assert checks and all(c.passed for c in checks), checks
    assert result.socket_capture is not None and result.socket_capture.captured
    assert float(np.sqrt(np.mean(result.log.position_error**2))) < 0.03
    # the body was upside down at some point (its z axis pointing down)
    R_down = [np.cos(r) * np.cos(p) for r, p in result.log.state[:, 3:5]]
    assert min(R_down) < -0.5
    # the pictures look at it from below the ceiling, not at the ceiling from above
    from uamkit.viz.render import _camera

    cam = _camera(result)
    cam_z = cam.lookat[2] - cam.distance * np.sin(np.radians(cam.elevation))
    assert cam_z < 2.2


def test_cabinet_task_succeeds_in_closed_loop(plans, shipped):
    """Task 2 flown with the default noise and delay: the door opened, the toy put on the
    shelf with the body tilted past 90 degrees, then upright again (the steps' tilt limit
    funnels in) to close the door; the simulator's checks find the door shut and the toy in."""
    from uamkit.sim.metrics import task_checks

    scenario = load_scenario(SCENARIOS["cabinet"])
    plan = plans["cabinet"].plan
    result = shipped["cabinet"][1]  # flown with the scenario's settings, the paper's
    assert result.stable
    checks = task_checks(result, scenario.world, plan)
    assert {c.name.split(" ")[0] for c in checks} >= {"cabinet/door_joint", "toy"}
    assert all(c.passed for c in checks), checks
    # the arm's model carries the toy, so its weight does not sag the arm at the release
    toy = next(c for c in checks if c.name.startswith("toy"))
    assert toy.value < 0.015, toy
    log = result.log
    tilt = np.degrees(np.arccos(np.cos(log.state[:, 3]) * np.cos(log.state[:, 4])))
    closing = log.segment == len(result.segments) - 1
    limit = scenario.task.steps[-1].planner.max_tilt_rad
    assert tilt.max() > 90 and tilt[closing].max() < np.degrees(limit) + 10


def test_the_grasp_offset_carried_with_the_tcp_puts_the_bulb_nearer_its_socket(plans):
    """The light-bulb task flown twice on the same seed: with the offset measured as the
    gripper closes carried through the grasp (the default), the bulb is let go nearer the
    socket's axis than with the plan flown as it is (9.9 and 11.6 mm here), and both flights
    succeed. (The drawer's toy showed it too, 12 and 16 mm, until the integrals were held on
    the drawer's handle: 11 and 10 mm since.)"""
    import dataclasses

    from uamkit.pipeline import simulate_plan

    scenario = load_scenario(SCENARIOS["lightbulb"])
    errors = {}
    for on in (True, False):
        cfg = dataclasses.replace(scenario.sim, grasp_compensation=on)
        flight = simulate_plan(plans["lightbulb"], scenario, cfg)
        assert flight.success
        let_go = next(
            c for c in flight.summary["task_checks"] if c["name"].startswith("bulb let go")
        )
        errors[on] = let_go["value"]
    assert errors[True] < 0.9 * errors[False], errors


def test_socket_holds_only_a_bulb_let_go_in_its_funnel(plans):
    """Let go far from the socket (at the start), the bulb is not captured."""
    import mujoco

    from uamkit.sim.events import CAPTURE_RADIUS_M, Gripper
    from uamkit.sim.loop import Simulator
    from uamkit.tasks.runner import robot_platform

    scenario = load_scenario(SCENARIOS["lightbulb"])
    plan = plans["lightbulb"].plan
    sim = Simulator(robot_platform(scenario.task), scenario.world, plan)
    mujoco.mj_forward(sim.world.model, sim.world.data)  # the start state, placed
    [(bulb, seat)] = plan.seats()
    capture = Gripper(sim.world, scenario.world, plan).socket_capture(bulb, seat)
    assert not capture.captured and capture.lateral_m > CAPTURE_RADIUS_M


def test_plan_cli_writes_summary_and_plan(tmp_path, capsys):
    """`uamkit plan` exits 0 and writes summary.json with the documented keys and plan.json."""
    out = tmp_path / "out"
    assert main(["plan", str(SCENARIOS["lightbulb"]), "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scenario"] == "lightbulb" and summary["success"] is True
    assert summary["plan"]["success"] is True and summary["plan"]["planning_time_s"] > 0
    for step in summary["plan"]["steps"]:
        assert {
            "name",
            "action",
            "success",
            "planning_time_s",
            "iterations",
            "min_clearance_m",
            "max_constraint_violation",
        } <= set(step)
        assert step["success"] is True
    plan = json.loads((out / "plan.json").read_text())
    assert plan["format"] == "uamkit-plan/2" and len(plan["steps"]) == 4
    seg = plan["steps"][2]["segments"][0]
    assert len(seg["waypoints"]) == 30 and len(seg["time_s"]) == 30
    assert seg["attachment"]["kind"] == "carried" and seg["attachment"]["object"] == "bulb"
    assert np.all(np.diff(seg["time_s"]) > 0)


def test_same_seed_same_plan(tmp_path):
    """Planning a scenario twice gives identical waypoints."""
    a, b = tmp_path / "a", tmp_path / "b"
    assert main(["plan", str(SCENARIOS["lightbulb"]), "--out", str(a)]) == 0
    assert main(["plan", str(SCENARIOS["lightbulb"]), "--out", str(b)]) == 0
    pa, pb = (json.loads((d / "plan.json").read_text()) for d in (a, b))
    # everything but the wall-clock planning times
    assert [s["segments"] for s in pa["steps"]] == [s["segments"] for s in pb["steps"]]
    assert pa["objects_final"] == pb["objects_final"]


USER_CABINET = """<?xml version="1.0"?>
<robot name="user_chest">
  <link name="frame">
    <collision><origin xyz="0 0 0.01"/><geometry><box size="0.5 0.7 0.02"/></geometry></collision>
    <collision><origin xyz="0 0 0.25"/><geometry><box size="0.5 0.7 0.02"/></geometry></collision>
    <collision><origin xyz="0 0.34 0.13"/><geometry><box size="0.5 0.02 0.26"/></geometry></collision>
    <collision><origin xyz="0 -0.34 0.13"/><geometry><box size="0.5 0.02 0.26"/></geometry></collision>
    <collision><origin xyz="-0.24 0 0.13"/><geometry><box size="0.02 0.7 0.26"/></geometry></collision>
  </link>
  <link name="tray">
    <inertial><mass value="0.5"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><origin xyz="0.01 0 0"/><geometry><box size="0.02 0.64 0.2"/></geometry></collision>
    <collision><origin xyz="-0.22 0 -0.09"/><geometry><box size="0.44 0.6 0.01"/></geometry></collision>
  </link>
  <link name="knob"><collision><geometry><sphere radius="0.012"/></geometry></collision></link>
  <link name="knob_grasp"/>
  <joint name="slide" type="prismatic"><parent link="frame"/><child link="tray"/>
    <origin xyz="0.25 0 0.13"/><axis xyz="1 0 0"/><limit lower="0" upper="0.4" effort="10" velocity="0.5"/></joint>
  <joint name="knob_mount" type="fixed"><parent link="tray"/><child link="knob"/><origin xyz="0.06 0 0"/></joint>
  <joint name="knob_grasp_mount" type="fixed"><parent link="knob"/><child link="knob_grasp"/>
    <origin rpy="1.5707963267948966 0 -1.5707963267948966"/></joint>
</robot>
"""


CHEST_SCENARIO = """
name = "user_chest"
[robot]
start = { base_x = -0.4, base_y = 1.6, base_z = 1.1 }
[[objects]]
name = "chest"
urdf = "chest.urdf"
position = [-0.3, 0.6, 0.5]
rpy = [0.0, 0.0, 1.5707963267948966]
[[steps]]
action = "grasp"
object = "chest"
link = "knob_grasp"
[[steps]]
action = "articulate"
object = "chest"
joint = "slide"
value = 0.2
[[steps]]
action = "release"
"""


def _scenario(tmp_path: Path, body: str) -> Path:
    path = tmp_path / "scenario.toml"
    path.write_text(body)
    return path


def test_user_urdf_object_works_without_code_changes(tmp_path, capsys):
    """A differently sized chest from the user's own URDF, rotated and placed elsewhere, opens."""
    (tmp_path / "chest.urdf").write_text(USER_CABINET)
    path = _scenario(tmp_path, CHEST_SCENARIO)
    out = tmp_path / "out"
    assert main(["plan", str(path), "--out", str(out)]) == 0, capsys.readouterr().err
    plan = json.loads((out / "plan.json").read_text())
    assert plan["objects_final"]["chest"]["joints"]["slide"] == pytest.approx(0.2, abs=0.011)


def test_a_step_may_set_its_own_planner_options():
    """A step's ``planner`` table overrides the scenario's ``[planner]`` for that step only;
    the keys it leaves out come from the scenario."""
    sc = load_scenario(SCENARIOS["cabinet"])
    steps = {s.name: s for s in sc.steps}
    scenario_wide = steps["open the door"].planner  # no planner table of its own
    assert scenario_wide.max_generator_twist_rad == pytest.approx(0.9)
    assert scenario_wide.max_tilt_rad is None
    close = steps["close the door"].planner
    assert close.max_tilt_rad == pytest.approx(0.8)
    assert close.max_generator_twist_rad == pytest.approx(0.9)  # inherited


def test_a_scenario_sets_the_simulation_and_the_command_line_overrides_it(tmp_path):
    """``[sim]`` sets the closed loop (Table I values where a key is left out, the scenario's
    seed unless given); ``uamkit run/simulate`` flags go over it."""
    import argparse

    from uamkit.cli.simulate import sim_config
    from uamkit.sim.config import SimConfig

    sc = parse_scenario(
        {
            "name": "x",
            "seed": 7,
            "sim": {
                "delay_s": 0.03,
                "allocator": "downwash",
                "mocap_hz": 50,
                "grasp_compensation": False,
            },
            "steps": [{"action": "goto", "base": {"position": [0, 0, 1]}}],
        }
    )
    assert (sc.sim.delay_s, sc.sim.allocator, sc.sim.mocap_hz, sc.sim.seed) == (
        0.03,
        "downwash",
        50,
        7,
    )
    assert sc.sim.grasp_compensation is False
    with pytest.raises(
        ScenarioError, match=r"sim.grasp_compensation: got 1, expected true or false"
    ):
        parse_scenario({"name": "x", "sim": {"grasp_compensation": 1}, "steps": []})
    assert sc.sim.imu_angle_noise_rad == SimConfig().imu_angle_noise_rad
    none = argparse.Namespace(allocator=None, delay_s=None, seed=None, no_noise=False)
    assert sim_config(none, sc) == sc.sim
    flags = argparse.Namespace(allocator="nullspace", delay_s=0.0, seed=3, no_noise=True)
    c = sim_config(flags, sc)
    assert (c.allocator, c.delay_s, c.seed, c.mocap_hz) == ("nullspace", 0.0, 3, 50)
    assert c.command_noise_n == 0.0 and c.mocap_position_noise_m == 0.0


BASE = """
name = "bad"
[[objects]]
name = "cabinet"
model = "drawer_cabinet"
position = [1.0, 0.0, 0.6]
"""


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ("name = \"bad\"\n[[steps]\naction = 'grasp'", "not valid TOML"),
        (BASE + "[[steps]]\naction = 'fly'", "unknown action 'fly'; actions are: goto, grasp"),
        (
            BASE + "[[steps]]\naction = 'grasp'\nobject = 'cabnet'\nlink = 'handle_grasp'",
            "steps[0].object: unknown object 'cabnet'; objects are: cabinet",
        ),
        (
            BASE + "[[steps]]\naction = 'grasp'\nobject = 'cabinet'\nlink = 'handel'",
            "unknown link 'handel'; links of 'cabinet' are: carcass, drawer, handle, handle_grasp",
        ),
        (
            BASE
            + "[[steps]]\naction = 'articulate'\nobject = 'cabinet'\njoint = 'drawer'\nvalue = 0.1",
            "unknown joint 'drawer'; joints of 'cabinet' are: drawer_joint",
        ),
        (
            BASE
            + "[[steps]]\naction = 'articulate'\nobject = 'cabinet'\njoint = 'drawer_joint'\nvalue = 2.0",
            "2.0 is outside the limits of 'drawer_joint'",
        ),
        (
            BASE
            + "[[steps]]\naction = 'articulate'\nobject = 'cabinet'\njoint = 'drawer_joint'\nvalue = 'far'",
            "steps[0].value: expected a number, got 'far'",
        ),
        (
            BASE.replace('"drawer_cabinet"', '"wardrobe"') + "[[steps]]\naction = 'release'",
            "unknown model 'wardrobe'; built-in models are: ceiling_socket, door_cabinet, drawer_cabinet",
        ),
        (
            BASE.replace('model = "drawer_cabinet"', 'urdf = "missing.urdf"')
            + "[[steps]]\naction = 'release'",
            "objects[0].urdf: file not found",
        ),
        (
            BASE + "colour = 'red'\n[[steps]]\naction = 'release'",
            "objects[0].colour: unknown key; valid keys are",
        ),
        (BASE + "[[steps]]\naction = 'release'", "release, but the gripper holds nothing"),
        (
            BASE + "[planner]\nmax_tilt_rad = 4.0\n[[steps]]\naction = 'release'",
            "planner.max_tilt_rad: must be a number in (0, 3.142) rad (0: no limit), got 4.0",
        ),
        (
            BASE + "[planner]\nmax_generator_twist_rad = 2\n[[steps]]\naction = 'release'",
            "planner.max_generator_twist_rad: must be a number in (0, 1.571) rad (0: no limit), got 2",
        ),
        (
            BASE + "[planner]\nmax_generator_tilting_rad = 1.0\n[[steps]]\naction = 'release'",
            "planner.max_generator_tilting_rad: must be a number in (1.571, 3.142) rad (0: no limit)",
        ),
        (
            BASE
            + "[[steps]]\naction = 'articulate'\nobject = 'cabinet'\njoint = 'drawer_joint'\nvalue = 0.1",
            "needs a grasp of its handle first",
        ),
        (
            BASE + "[sim]\ndelay_s = 0.0205\n[[steps]]\naction = 'release'",
            "sim.delay_s: got 0.0205, expected a whole number of physics ticks",
        ),
        (
            BASE + "[sim]\nmocap_hz = 300\n[[steps]]\naction = 'release'",
            "sim.mocap_hz: got 300, expected a rate that divides physics_hz = 1000",
        ),
        (
            BASE + "[sim]\nimu_noise = 0.1\n[[steps]]\naction = 'release'",
            "sim.imu_noise: unknown key; valid keys are: allocator, arm_hz",
        ),
        (
            BASE
            + "[[steps]]\naction = 'grasp'\nobject = 'cabinet'\nlink = 'handle_grasp'\nhalf_turn = 'yes'",
            "steps[0].half_turn: expected true or false, got 'yes'",
        ),
        (
            BASE + "[[steps]]\naction = 'release'\nplanner = { max_tilt_rad = -1 }",
            "steps[0].planner.max_tilt_rad: must be a number in (0, 3.142) rad (0: no limit), got -1",
        ),
        (
            BASE + "[[steps]]\naction = 'release'\nplanner = { tilt = 0.5 }",
            "steps[0].planner.tilt: unknown key; valid keys are",
        ),
        (
            BASE + "[robot]\nstart = { base_q = 1.0 }\n[[steps]]\naction = 'release'",
            "robot.start.base_q: unknown joint; robot joints are: base_x",
        ),
        (
            BASE
            + "[robot]\nstart = { base_x = 1.1, base_z = 0.7 }\n[[steps]]\naction = 'goto'\nbase = { position = [0, 0, 1] }",
            "the robot starts in collision",
        ),
    ],
)
def test_malformed_scenarios_are_refused_clearly(tmp_path, capsys, body, message):
    """Each kind of bad input names the file and field, says what is valid, and exits 2."""
    path = _scenario(tmp_path, body)
    out = tmp_path / "out"
    assert main(["plan", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err
    assert str(path) in err
    assert not (out / "summary.json").exists()  # nothing written before validation passes


def test_unreachable_target_fails_the_step_and_says_so(tmp_path, capsys):
    """A goto far beyond the virtual base limits fails: exit 1, summary success false, no plan.json."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "plan.json").write_text("{}")  # a stale plan from an earlier run
    path = _scenario(
        tmp_path,
        BASE
        + """
[robot]
start = { base_x = 0.0, base_z = 1.0 }
[[steps]]
name = "fly too far"
action = "goto"
tcp = { position = [30.0, 0.0, 1.0] }
""",
    )
    assert main(["plan", str(path), "--out", str(out)]) == 1
    summary = json.loads((out / "summary.json").read_text())
    assert summary["success"] is False and summary["plan"]["success"] is False
    assert summary["plan"]["failed_step"]["name"] == "fly too far"
    assert "goal" in summary["plan"]["failed_step"]["error"]
    assert not (out / "plan.json").exists()
    assert "failed at step 1" in capsys.readouterr().err


def test_an_out_that_is_a_file_is_refused_before_planning(tmp_path, capsys):
    """`--out` naming a file: exit 2, one line naming the problem, the file untouched."""
    target = tmp_path / "results"
    target.write_text("mine")
    assert main(["plan", "lightbulb", "--out", str(target)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        f"uamkit plan: error: --out {target}: is a file, not a folder; name a folder for the results"
    ]
    assert target.read_text() == "mine"


def test_a_plan_file_of_another_format_is_refused(tmp_path, capsys):
    """A plan.json of the old format, or with a malformed field, is refused naming it."""
    old = tmp_path / "old"
    old.mkdir()
    (old / "plan.json").write_text('{"format": "uamkit-plan/1", "steps": []}')
    assert main(["simulate", str(old), "--out", str(tmp_path / "o")]) == 2
    assert "unknown plan format 'uamkit-plan/1'" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_a_continuous_joint_plans_and_flies(tmp_path, capsys):
    """A knob on a continuous joint (free to spin) between the tray and the grasp: the chain
    takes it as one unlimited revolute coordinate; the tray opens in the plan and in flight."""
    urdf = USER_CABINET.replace(
        '<joint name="knob_mount" type="fixed"><parent link="tray"/><child link="knob"/><origin xyz="0.06 0 0"/></joint>',
        '<joint name="knob_spin" type="continuous"><parent link="tray"/><child link="knob"/><origin xyz="0.06 0 0"/>'
        '<axis xyz="1 0 0"/><dynamics damping="0.01"/></joint>',
    )
    assert 'type="continuous"' in urdf
    (tmp_path / "chest.urdf").write_text(urdf)
    path = _scenario(tmp_path, CHEST_SCENARIO)
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out)]) == 0, capsys.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    checks = {c["name"].split(" ")[0]: c for c in summary["sim"]["task_checks"]}
    assert checks["chest/slide"]["passed"]
    plan = json.loads((out / "plan.json").read_text())
    names = plan["steps"][1]["segments"][0]["joint_names"]
    assert "chest__knob_spin" in names and "chest__slide" in names


def test_a_floating_joint_is_refused_with_the_joint_named(tmp_path, capsys):
    urdf = USER_CABINET.replace('type="prismatic"', 'type="floating"')
    (tmp_path / "chest.urdf").write_text(urdf)
    path = _scenario(tmp_path, CHEST_SCENARIO)
    assert main(["plan", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "joint 'slide': unsupported type 'floating'" in err, err
    assert "valid: fixed, revolute, continuous, prismatic" in err


def _mesh_chest(folder: Path) -> str:
    """The user's chest with every box a mesh file (STL and OBJ, some scaled, one through
    package://), and the knob on a continuous joint."""
    import re

    import trimesh

    (folder / "chest_pkg" / "meshes").mkdir(parents=True)
    urdf = USER_CABINET.replace(
        '<joint name="knob_mount" type="fixed"><parent link="tray"/><child link="knob"/><origin xyz="0.06 0 0"/></joint>',
        '<joint name="knob_spin" type="continuous"><parent link="tray"/><child link="knob"/><origin xyz="0.06 0 0"/>'
        '<axis xyz="1 0 0"/></joint>',
    )
    k = 0

    def mesh(match: re.Match[str]) -> str:
        nonlocal k
        size = [float(v) for v in match.group(1).split()]
        k += 1
        if k % 3 == 0:  # through package://, an OBJ at half scale
            trimesh.creation.box(extents=[2 * s for s in size]).export(
                folder / "chest_pkg" / "meshes" / f"panel_{k}.obj"
            )
            name, scale = f"package://chest_pkg/meshes/panel_{k}.obj", "0.5 0.5 0.5"
        else:
            trimesh.creation.box(extents=size).export(folder / f"panel_{k}.stl")
            name, scale = f"panel_{k}.stl", "1 1 1"
        return f'<mesh filename="{name}" scale="{scale}"/>'

    urdf = re.sub(r'<box size="([^"]+)"/>', mesh, urdf)
    assert "<box" not in urdf and k >= 6
    return urdf


def test_a_chest_of_mesh_files_with_a_continuous_knob_plans_and_flies(
    tmp_path, capsys, monkeypatch
):
    """Meshes (STL, OBJ, scaled, relative and package:// paths) become convex parts that the
    planner, its certified verifier and MuJoCo take exactly; the tray opens in flight."""
    monkeypatch.setenv("UAMKIT_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("UAMKIT_PACKAGE_PATH", str(tmp_path))
    (tmp_path / "chest.urdf").write_text(_mesh_chest(tmp_path))
    path = _scenario(tmp_path, CHEST_SCENARIO)
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out)]) == 0, capsys.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    assert all(c["passed"] for c in summary["sim"]["task_checks"])
    assert all(s["min_clearance_m"] >= 0.0 for s in summary["plan"]["steps"] if s["segments"])
    assert list((tmp_path / "cache" / "meshes").rglob("part_*.stl"))
    from uamkit.models import meshes

    ours = [d for (p, _s, _b), d in meshes.DECOMPOSED.items() if p.startswith(str(tmp_path))]
    assert ours and all(d.error_m <= d.bound_m for d in ours)  # every mesh within its bound


def test_a_missing_mesh_is_refused_with_the_link_named(tmp_path, capsys):
    urdf = USER_CABINET.replace(
        '<box size="0.5 0.7 0.02"/>', '<mesh filename="package://nowhere/plate.stl"/>', 1
    )
    (tmp_path / "chest.urdf").write_text(urdf)
    path = _scenario(tmp_path, CHEST_SCENARIO)
    assert main(["plan", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "link 'frame': mesh 'package://nowhere/plate.stl' not found" in err, err


def test_the_physics_alone_replays_a_run_exactly(plans):
    """The recorded actuator inputs and gripper events, stepped without the controllers,
    reproduce the run's final state to the bit (what `uamkit bench sim` times as physics)."""
    from uamkit.sim.loop import Simulator, physics_only
    from uamkit.tasks.runner import robot_platform

    scenario = load_scenario(SCENARIOS["lightbulb"])
    plan = plans["lightbulb"].plan
    platform = robot_platform(scenario.task)
    result = Simulator(platform, scenario.world, plan).run(record_inputs=True)
    assert result.stable and result.inputs is not None
    assert [e.action for _, e in result.inputs.events] == ["close", "open"]
    seconds, qpos = physics_only(Simulator(platform, scenario.world, plan), result.inputs)
    np.testing.assert_array_equal(qpos, result.final_qpos)
    assert seconds > 0


def test_a_segment_starts_with_its_attitude_away_from_the_gimbal_lock(rng):
    """A start whose virtual-base pitch is beyond +-pi/2 is written as the equivalent angles
    with the pitch inside: every frame of the robot is where it was (the same rotation), and
    a start already inside is left alone."""
    from uamkit.models.platform import default_platform
    from uamkit.tasks.actions.base import away_from_gimbal_lock
    from uamkit.vkc.chain import build_vkc

    vkc = build_vkc(default_platform())
    pitch = vkc.index("base_pitch")
    for b in (2.52, -2.52, -1.7, 3.0):
        q = vkc.state({"base_z": 1.0, "gripper": 0.00975})
        q[3:6] = [rng.uniform(-3, 3), b, rng.uniform(-6, 6)]
        q[6:9] = rng.uniform(-1, 1, 3)
        out = away_from_gimbal_lock(vkc, q)
        assert abs(out[pitch]) <= np.pi / 2
        for frame in ("base_link", "gripper_tcp", "generator_2_gimbal"):
            a, c = vkc.frame_pose(q, frame), vkc.frame_pose(out, frame)
            np.testing.assert_allclose(c.homogeneous, a.homogeneous, atol=1e-12)
    inside = vkc.state({"base_pitch": 1.2, "base_roll": 2.0})
    np.testing.assert_array_equal(away_from_gimbal_lock(vkc, inside), inside)


def _two_gotos() -> Any:
    return parse_scenario(
        {
            "name": "two moves",
            "robot": {"start": {"base_x": 0.0, "base_z": 1.0}},
            "steps": [
                {"name": "first", "action": "goto", "base": {"position": [0.5, 0.0, 1.2]}},
                {"name": "second", "action": "goto", "base": {"position": [1.0, 0.0, 1.2]}},
            ],
        }
    ).task


def test_a_step_that_fails_from_where_the_last_one_ended_backtracks(monkeypatch):
    """The second step fails (a collision) from the first step's own end state and plans from
    any other: the first step is planned again toward another end state (away from the one
    it had), the second then plans from there, and the plan holds the new first step, with a
    note on the second; a failure no other start can cure (goal blocked) does not backtrack."""
    from uamkit.errors import PlanningError
    from uamkit.tasks import runner

    real = runner.ACTIONS["goto"]
    calls: list[tuple[str, dict, bool]] = []
    first_end: list[np.ndarray] = []

    def goto(ctx, scene, step, category="collision"):
        calls.append((step.name, dict(ctx.avoid), ctx.reach))
        if step.name == "second" and first_end and np.allclose(scene.q, first_end[0]):
            raise PlanningError("blocked from there", category=category)
        out = real(ctx, scene, step)
        if step.name == "first" and not first_end:
            first_end.append(out.scene.q.copy())
        return out

    monkeypatch.setitem(runner.ACTIONS, "goto", goto)
    result = runner.plan_steps(_two_gotos())
    assert result.success, result.failed_step
    assert [c[0] for c in calls] == ["first", "second", "first", "second"]
    avoided = calls[2][1]["first"]
    np.testing.assert_array_equal(avoided[0][: len(first_end[0])], first_end[0])
    assert not np.allclose(result.scenes[1].q, first_end[0])
    np.testing.assert_allclose(result.steps[0].segments[-1].robot_waypoints[-1], result.scenes[1].q)
    np.testing.assert_allclose(result.steps[1].segments[0].robot_waypoints[0], result.scenes[1].q)
    assert any("planned again" in n for n in result.steps[1].notes)
    assert result.steps[1].backtracks == 1 and result.backtracks == 1
    # which strategy planned each step, in the result, the plan contract and the summary
    assert [s.strategy for s in result.steps] == [
        runner.Strategy.AS_GIVEN,
        runner.Strategy.BACKTRACK,
    ]
    from uamkit.pipeline import summary_document

    steps = summary_document(result.plan)["plan"]["steps"]
    assert [s["strategy"] for s in steps] == ["as given", "the step before planned again"]
    # the first step planned again toward another end state: the planner's round that did it
    assert steps[0]["rounds"] == ["another end state"] and steps[1]["rounds"] == ["seeds"]

    calls.clear(), first_end.clear()
    monkeypatch.setitem(
        runner.ACTIONS, "goto", lambda c, s, st: goto(c, s, st, category="goal blocked")
    )
    blocked = runner.plan_steps(_two_gotos())
    assert not blocked.success and blocked.failed_step.failure == "goal blocked"
    # no backtrack: the second step alone, then once more as the last cure, with the reach search
    assert [(c[0], c[2]) for c in calls] == [("first", False), ("second", False), ("second", True)]


CARRY = {"name": "carry", "action": "goto", "base": {"position": [0.6, 0.0, 1.4]}}


def _pick_then_goto(half_turn: bool = True, then: dict | None = None, exact: bool = True) -> Any:
    """Pick the toy from the table (from above; ``exact``: at its grasp frame, not anywhere in
    its grasp region), then ``then`` (default: fly with it)."""
    return parse_scenario(
        {
            "name": "pick and carry",
            "robot": {"start": {"base_x": 0.3, "base_z": 1.2}},
            "objects": [
                {"name": "table", "model": "table", "position": [1.0, 0.0, 0.0]},
                {"name": "toy", "model": "toy", "position": [1.0, 0.0, 0.70]},
            ],
            "steps": [
                {
                    "name": "pick",
                    "action": "grasp",
                    "object": "toy",
                    "link": "grasp",
                    "half_turn": half_turn,
                }
                | ({"region": False} if exact else {}),
                then or CARRY,
            ],
        }
    ).task


def _toy_grasp_frame():
    """The toy's grasp frame in its own frame."""
    from uamkit.assets import ASSET_ROOT
    from uamkit.models.urdf import load_urdf

    return load_urdf(ASSET_ROOT / "objects" / "toy" / "model.urdf").link_poses({})["grasp"]


def _blocked_unless(monkeypatch, held_ok) -> list[tuple[str, int | None]]:
    """Record every grasp and goto the sequence planner makes (step, way), the goto failing as
    "goal blocked" unless ``held_ok(X_toy_tcp)`` (the TCP in the held toy's frame)."""
    from uamkit.errors import PlanningError
    from uamkit.tasks import runner

    real_goto, real_grasp = runner.ACTIONS["goto"], runner.ACTIONS["grasp"]
    calls: list[tuple[str, int | None]] = []

    def grasp(ctx, scene, step):
        calls.append((step.name, ctx.way))
        return real_grasp(ctx, scene, step)

    def goto(ctx, scene, step):
        calls.append((step.name, ctx.way))
        if not held_ok(scene.held.X_tcp_root.inverse()):
            raise PlanningError("held that way the goal is blocked", category="goal blocked")
        return real_goto(ctx, scene, step)

    monkeypatch.setitem(runner.ACTIONS, "grasp", grasp)
    monkeypatch.setitem(runner.ACTIONS, "goto", goto)
    return calls


def test_a_grasp_turned_half_a_turn_cures_a_later_step_blocked_by_how_it_holds(monkeypatch):
    """The next step's goal is blocked while the toy is held as its grasp frame says: the pick
    is planned again with the gripper turned half a turn about its approach axis (TCP z), the
    TCP ends on that turned frame (same approach axis, fingers swapped), the toy is held that
    way, and the next step plans; with ``half_turn = false`` nothing is tried again."""
    from uamkit.tasks import runner
    from uamkit.tasks.actions.grasp import HALF_TURN

    def held_ok(X_toy_tcp):
        as_given = _toy_grasp_frame()
        return not np.allclose(X_toy_tcp.rotation, as_given.rotation, atol=0.1)

    calls = _blocked_unless(monkeypatch, held_ok)
    result = runner.plan_steps(_pick_then_goto())
    assert result.success, result.failed_step
    assert calls == [("pick", 0), ("carry", 0), ("pick", 1), ("carry", 0)]
    pick = result.steps[0]
    assert pick.way == 1 and result.steps[1].backtracks == 1
    assert any("another way" in n for n in result.steps[1].notes)
    toy = result.scenes[0].objects["toy"]
    X_goal = toy.link_poses()["grasp"] * HALF_TURN
    X_tcp = result.scenes[1].held.X_tcp_root.inverse()
    X_tcp = toy.X_W_root * X_tcp  # where the TCP closed, in the world
    np.testing.assert_allclose(X_tcp.translation, X_goal.translation, atol=0.004)
    np.testing.assert_allclose(X_tcp.rotation[:, 2], X_goal.rotation[:, 2], atol=0.04)
    np.testing.assert_allclose(X_tcp.rotation[:, 0], X_goal.rotation[:, 0], atol=0.04)
    np.testing.assert_allclose(
        X_tcp.rotation[:, 0], -toy.link_poses()["grasp"].rotation[:, 0], atol=0.04
    )

    calls.clear()
    fixed = runner.plan_steps(_pick_then_goto(half_turn=False))
    assert not fixed.success and fixed.failed_step.failure == "goal blocked"
    # no pick again: the carry alone, then once more with the reach search (the last cure)
    assert calls == [("pick", 0), ("carry", 0), ("carry", 0)] and fixed.steps[0].way == 0


def test_a_grasp_that_fails_as_given_plans_turned(monkeypatch):
    """A grasp whose frame as given cannot be reached is planned turned half a turn from the
    same scene, with a note; one that fails both ways reports the first failure and the other."""
    from uamkit.errors import PlanningError
    from uamkit.tasks import runner

    real_grasp = runner.ACTIONS["grasp"]
    calls: list[int] = []

    def grasp(ctx, scene, step, fail_turned=False):
        calls.append(ctx.way)
        if ctx.way == 0 or fail_turned:
            raise PlanningError(
                "cannot reach it", category="goal unreachable" if ctx.way else "collision"
            )
        return real_grasp(ctx, scene, step)

    monkeypatch.setitem(runner.ACTIONS, "grasp", grasp)
    task = _pick_then_goto()
    one = dataclasses.replace(task, steps=task.steps[:1])
    result = runner.plan_steps(one)
    assert result.success and calls == [0, 1] and result.steps[0].way == 1
    assert any("as given it failed: collision" in n for n in result.steps[0].notes)
    assert result.steps[0].strategy == runner.Strategy.OTHER_WAY
    assert result.plan.steps[0].strategy == "another way"
    calls.clear()
    monkeypatch.setitem(runner.ACTIONS, "grasp", lambda c, s, st: grasp(c, s, st, True))
    both = runner.plan_steps(one)
    assert not both.success and calls == [0, 1, 0, 1]  # then each way with the reach search
    assert both.failed_step.failure == "collision"
    assert "planned another way too: goal unreachable" in both.failed_step.error


def test_a_retreat_straight_back_out_of_reach_backs_off_turned(monkeypatch):
    """Where the straight retreat fails from every start the sequence planner tries and the
    reach search finds no goal state for it, the retreat is planned again with the TCP free to
    turn RETREAT_TURNED_RAD (noted); where the search does find one, the failure stands (it is
    the planner's, not the geometry's)."""
    from uamkit.errors import PlanningError
    from uamkit.planning.reach import GoalReach
    from uamkit.tasks import runner

    release = importlib.import_module("uamkit.tasks.actions.release")  # the module
    real = release.plan_segment
    posed: list[float] = []

    def plan_segment(ctx, scene, goals, **kw):
        posed.append(goals[0].rotation_tolerance_rad)
        if goals[0].rotation_tolerance_rad == release.RETREAT_ROTATION_RAD:
            raise PlanningError(
                "straight back is blocked", problem=object(), category="goal blocked"
            )
        return real(ctx, scene, goals, **kw)

    monkeypatch.setattr(release, "plan_segment", plan_segment)
    task = _pick_then_goto(then={"name": "let go", "action": "release"})
    for reachable, planned in ((False, True), (True, False)):
        posed.clear()
        monkeypatch.setattr(release, "goal_reach", lambda p, r=reachable: GoalReach("x", r))
        result = runner.plan_steps(task)
        assert result.success is planned
        if planned:  # turned only as the last cure, after the straight retreat from each start
            assert posed[-1] == release.RETREAT_TURNED_RAD and len(posed) > 1
            assert set(posed[:-1]) == {release.RETREAT_ROTATION_RAD}
            assert any(
                "backed off turned up to 0.2 rad, back, up or sideways" in n
                for n in result.steps[1].notes
            )
            assert any("planned with the reach search" in n for n in result.steps[1].notes)
        else:
            assert posed and release.RETREAT_TURNED_RAD not in posed  # (tried from each start)
            assert "straight back is blocked" in result.failed_step.error


def test_the_last_cure_backtracks_with_the_reach_search(monkeypatch):
    """A step that plans only with the toy held turned and with the reach search: as given it
    fails, the backtrack (pick turned) and the last cure from where it began (held as given)
    fail too, and the last cure's backtrack plans it, the pick turned."""
    from uamkit.errors import PlanningError
    from uamkit.tasks import runner

    real_goto = runner.ACTIONS["goto"]
    calls: list[tuple[str, bool]] = []

    def goto(ctx, scene, step):
        calls.append((step.name, ctx.reach))
        X_toy_tcp = scene.held.X_tcp_root.inverse()
        as_given = scene.held.obj.tree.link_poses({})["grasp"]
        turned = not np.allclose(X_toy_tcp.rotation, as_given.rotation, atol=0.1)
        if not (turned and ctx.reach):
            raise PlanningError("blocked", category="goal blocked")
        return real_goto(ctx, scene, step)

    monkeypatch.setitem(runner.ACTIONS, "goto", goto)
    result = runner.plan_steps(_pick_then_goto())
    assert result.success, result.failed_step
    assert calls == [("carry", False), ("carry", False), ("carry", True), ("carry", True)]
    assert result.steps[0].way == 1
    assert any("with the reach search" in n for n in result.steps[1].notes)


def test_a_later_step_blocked_by_the_side_held_is_cured_by_another_copy_of_the_region(
    monkeypatch,
):
    """The toy's grasp from above is a region with two copies (the fingers across either pair
    of faces), each a way of the pick as given and turned. The carry is blocked unless the
    fingers close across the second pair: the pick is planned again each other way in turn
    until the carry plans, and the TCP ends inside that copy's region."""
    from uamkit.tasks import runner
    from uamkit.tasks.actions.grasp import grasp_goal, grasp_ways

    # the TCP's x along the toy's y: across the other pair of faces
    calls = _blocked_unless(monkeypatch, lambda X: abs(X.rotation[1, 0]) >= 0.9)
    task = _pick_then_goto(exact=False)
    pick_step = task.steps[0]
    assert grasp_ways(pick_step, task.object("toy")) == 4
    result = runner.plan_steps(task)
    assert result.success, result.failed_step
    assert calls == [
        ("pick", 0),
        ("carry", 0),
        ("pick", 1),
        ("carry", 0),
        ("pick", 2),
        ("carry", 0),
    ]
    assert result.steps[0].way == 2
    toy = result.scenes[0].objects["toy"]
    X_tcp = toy.X_W_root * result.scenes[1].held.X_tcp_root.inverse()
    goal = grasp_goal(toy, pick_step, 2)
    (region,) = goal.regions
    d = region.offsets(X_tcp)
    assert np.all(np.abs(d) <= np.maximum(region.half_width, goal.point_tolerance()) + 1e-9)


def test_the_task_benchmark_gives_each_time_over_the_drawer_tasks():
    """``uamkit bench task`` plans the shipped drawer task as the reference where it is not
    asked for, and gives each scenario's median over the drawer's."""
    from uamkit.bench.task import OUT_OF_REACH, format_task_benchmark, run_task_benchmark

    report = run_task_benchmark(["lightbulb", OUT_OF_REACH], repeats=1)
    row, no = report["scenarios"]
    assert row["scenario"] == "lightbulb" and row["success"] and row["outcome"] == "planned"
    assert row["over_drawer"] == pytest.approx(row["median_s"] / report["drawer_median_s"])
    # the out-of-reach cabinet is as expected when it is answered so
    assert no["outcome"] == no["expected"] == "out of reach" and no["success"]
    text = format_task_benchmark(report)
    assert "x drawer" in text and f"{row['over_drawer']:.2f}" in text
    assert "out of reach" in text and "(!)" not in text.splitlines()[3]


@pytest.mark.parametrize(
    "command", ["plan", "run", "simulate", "campaign", "fly", "twin", "bench", "demo", "model"]
)
def test_every_command_prints_its_help(command, capsys):
    """``uamkit COMMAND --help`` prints its usage and exits 0 (a '%' in a help text, the
    worlds' descriptions say "+-10 %", would make argparse fail instead)."""
    with pytest.raises(SystemExit) as info:
        main([command, "--help"])
    assert info.value.code == 0
    assert "usage: uamkit" in capsys.readouterr().out


def test_a_closing_door_keeps_the_placement_clearance_from_what_was_put_inside():
    """The cabinet family's instance with the toy put 4 cm in from the carcass's front: the
    closing door passes nearer the toy than the safety distance (the placement clearance,
    2 mm, as the placement kept it from every link of the cabinet, the door included), and the
    plan's closing is verified with that pair at 2 mm and every other at its own."""
    from uamkit.campaign.families import family
    from uamkit.tasks.actions.articulate import _resting_pairs
    from uamkit.tasks.actions.place import PLACE_CLEARANCE_M

    inst = family("cabinet_points").sample(np.random.default_rng([0, 34]), 0)
    assert 0.20 - inst.params["shelf_x_m"] < 0.05  # within 5 cm of the front (at x = 0.20)
    plan = plan_task(parse_scenario(inst.raw))
    assert plan.success, plan.failed_step and plan.failed_step.error
    before = plan.scenes[5]  # before the closing: the handle grasped again
    pairs = _resting_pairs(before, before.grasp.obj)
    assert pairs[frozenset(("cabinet__door", "toy__body_0"))] == PLACE_CLEARANCE_M
    (closing,) = plan.steps[5].segments
    assert closing.problem.pair_safety[frozenset(("cabinet__door", "toy__body_0"))] <= 0.002
    o = closing.problem.options
    report = verify_trajectory(
        closing.problem.vkc,
        closing.waypoints,
        closing.problem.goals,
        o.safety_distance_m,
        pair_safety=closing.problem.pair_safety,
    )
    assert report.ok
    assert closing.result.min_clearance_m < o.safety_distance_m  # the door passes the toy near


def test_an_articulation_keeps_the_generators_wider_of_the_object_it_moves():
    """Closing the shipped cabinet's door: every generator keeps the safety distance and the
    articulation margin from every link of the cabinet (where it does not start nearer), and
    the closing is verified with them (a door closed with the plain safety distance was struck
    by a generator in still air: the platform tracks an articulation worse)."""
    scenario = load_scenario("cabinet")
    plan = plan_task(scenario)
    assert plan.success
    closing = next(s for st in plan.steps for s in st.segments if s.name == "close the door")
    o = closing.problem.options
    keep = o.safety_distance_m + o.articulation_margin_m
    assert o.articulation_margin_m > 0
    pairs = closing.problem.pair_safety
    for i in range(4):
        for link in ("cabinet__door", "cabinet__carcass", "cabinet__handle"):
            d = pairs[frozenset((f"generator_{i}", link))]
            assert o.safety_distance_m <= d <= keep + 1e-12, (i, link, d)
    assert sum(d == keep for k, d in pairs.items() if any("generator" in x for x in k)) >= 10
    report = verify_trajectory(
        closing.problem.vkc, closing.waypoints, closing.problem.goals, o.safety_distance_m,
        pair_safety=pairs,
    )  # fmt: skip
    assert report.ok


def test_the_world_margin_widens_free_flights_where_their_ends_allow(monkeypatch):
    """The drawer planned with ``world_margin_m`` = 10 mm: each free flight and carry is
    re-optimized with every pair 10 mm wider where its ends allow and verified at those
    distances; the approach to the toy, which passes 24 mm over the table's edge midway, keeps
    10 mm more there. The ends stay where they were (what comes next plans from there, the same
    as without the margin), the articulations are not touched. Where no wider motion is had,
    the plan stands as made."""
    from uamkit.errors import PlanningError
    from uamkit.planning import margins
    from uamkit.planning.solver import verify_problem

    scenario = load_scenario("drawer")
    steps = tuple(
        dataclasses.replace(s, planner=dataclasses.replace(s.planner, world_margin_m=0.01))
        for s in scenario.task.steps
    )
    wide_scenario = dataclasses.replace(
        scenario, task=dataclasses.replace(scenario.task, steps=steps)
    )
    plain, wide = plan_task(scenario), plan_task(wide_scenario)
    assert plain.success and wide.success
    pairs = [
        (a, b)
        for sa, sb in zip(plain.steps, wide.steps, strict=True)
        for a, b in zip(sa.segments, sb.segments, strict=True)
    ]
    widened = 0
    for a, b in pairs:
        np.testing.assert_allclose(b.waypoints[[0, -1]], a.waypoints[[0, -1]], atol=1e-9)
        if a.problem.vkc.grasp is not None:  # an articulation
            np.testing.assert_array_equal(b.waypoints, a.waypoints)
            continue
        if b.result.round == "widened":
            widened += 1
            assert b.problem.options.safety_distance_m == pytest.approx(0.03)
            assert verify_problem(b.problem, b.waypoints).ok
            assert verify_problem(a.problem, b.waypoints).ok  # and at the plain distances
    assert widened >= 4
    plain_toy, wide_toy = next((a, b) for a, b in pairs if a.name.endswith("toy: approach"))
    assert 0.02 < plain_toy.result.min_clearance_m < 0.03
    assert wide_toy.result.min_clearance_m > plain_toy.result.min_clearance_m + 0.009

    def refuse(problem, warm):
        raise PlanningError("refused")

    monkeypatch.setattr(margins, "replan", refuse)
    kept = plan_task(wide_scenario)
    for st_a, st_k in zip(plain.steps, kept.steps, strict=True):
        for a, k in zip(st_a.segments, st_k.segments, strict=True):
            assert k.result.round != "widened"
            np.testing.assert_array_equal(k.waypoints, a.waypoints)


def test_a_new_action_is_one_module_and_one_registration(monkeypatch):
    """An action of one's own (here: rise by a height from where the body is, planned as a
    goto) is one step type, one reader, one check and one planning function in an Action, and
    one register(); the scenario file, the sequence checker and the planner then know it."""
    from uamkit.tasks import actions
    from uamkit.tasks.actions import goto as goto_action
    from uamkit.tasks.actions.spec import Action
    from uamkit.tasks.steps import GotoStep, PoseTarget, Step

    @dataclasses.dataclass(frozen=True, eq=False)
    class RiseStep(Step):
        action: ClassVar[str] = "rise"
        height_m: float = 0.1

    def read(r, k, name, planner):
        return RiseStep(k, name, r.number("height_m", 0.1), planner=planner)

    def check(holding, task, step, where):
        if step.height_m <= 0:
            raise ScenarioError(f"{where}: rise needs a height above 0")

    def plan(ctx, scene, step):
        x, y, z = (scene.q[scene.joint_names.index(j)] for j in ("base_x", "base_y", "base_z"))
        target = PoseTarget(np.array([x, y, z + step.height_m]))
        return goto_action.goto(ctx, scene, GotoStep(step.index, step.name, "base", target))

    monkeypatch.setattr(actions, "REGISTRY", dict(actions.REGISTRY))
    monkeypatch.setattr(actions, "ACTIONS", dict(actions.ACTIONS))
    from uamkit.scenario import parse as parse_module
    from uamkit.tasks import runner

    monkeypatch.setattr(parse_module, "REGISTRY", actions.REGISTRY)
    monkeypatch.setattr(runner, "REGISTRY", actions.REGISTRY)
    monkeypatch.setattr(runner, "ACTIONS", actions.ACTIONS)
    keys = Keys("rise", "", (Key("height_m", "a number (m)", "how far up"),), listed=False)
    actions.register(Action("rise", RiseStep, keys, read, check, plan))
    doc = {
        "name": "rise",
        "robot": {"start": {"base_x": 0.0, "base_z": 1.0}},
        "steps": [{"action": "rise", "height_m": 0.2}],
    }
    scenario = parse_scenario(doc)
    assert isinstance(scenario.task.steps[0], RiseStep)
    result = plan_task(scenario)
    assert result.success, result.failed_step
    end = result.steps[0].segments[-1].robot_waypoints[-1]
    assert end[2] == pytest.approx(1.2, abs=0.01)
    with pytest.raises(ScenarioError, match="rise needs a height above 0"):
        plan_task(parse_scenario({**doc, "steps": [{"action": "rise", "height_m": -0.1}]}))
    with pytest.raises(ScenarioError, match="an action 'rise' is registered already"):
        actions.register(Action("rise", RiseStep, keys, read, check, plan))
