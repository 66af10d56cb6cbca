"""The flown clearance: how close the simulated platform came to the scene, and the flight
check it makes (a flight whose shapes overlapped the scene's does not count as flown)."""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from uamkit.assets import asset_path
from uamkit.models.platform import default_platform
from uamkit.models.scene import Obstacle, SceneObject, SceneSpec
from uamkit.models.tree import Geometry
from uamkit.models.urdf import load_urdf
from uamkit.plan import GripperEvent, ObjectState, Plan, PlanStep, Segment
from uamkit.sim.clearance import REPORT_WITHIN_M, checked_pairs, flight_clearance
from uamkit.sim.config import SimConfig
from uamkit.sim.loop import Simulator, _set_robot_state
from uamkit.sim.run import fly_plan

PLATFORM = default_platform()
JOINTS = PLATFORM.robot_joint_names
HOVER = np.r_[0, 0, 1.0, 0, 0, 0, 0, 0, 0, 0.00975]


def _plan(move_x: float = 0.0, events=(), objects=None) -> Plan:
    X = np.tile(HOVER, (11, 1))
    X[:, 0] = np.linspace(0.0, move_x, 11)
    seg = Segment("move", JOINTS, X, np.linspace(0.0, 2.0, 11), events=tuple(events))
    objects = objects or {}
    return Plan("t", JOINTS, (PlanStep(0, "move", "goto", True, (seg,)),), objects, objects, True)


def _world(spec: SceneSpec, plan: Plan | None = None):
    return Simulator(PLATFORM, spec, plan or _plan(), SimConfig()).world


def _hover_qpos(world) -> np.ndarray:
    _set_robot_state(world, PLATFORM, HOVER)
    mujoco.mj_kinematics(world.model, world.data)
    return world.data.qpos.copy()


def _wall(x: float) -> Obstacle:
    """A 0.1 m box whose face toward the platform is at world x (at generator 0's height)."""
    return Obstacle(
        "wall", Geometry("box", (0.1, 0.1, 0.1)), pin.SE3(np.eye(3), np.r_[x + 0.05, 0, 0.985])
    )


@pytest.mark.parametrize("gap", [0.03, -0.01])
def test_flown_clearance_is_the_signed_distance_to_the_scene(gap):
    """Generator 0's sphere (the authors' 0.12 m) against a box set ``gap`` from it: the
    measured clearance is that signed distance, between those two shapes."""
    world = _world(SceneSpec())
    g = mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_GEOM, "generator_0_collision_0")
    _hover_qpos(world)
    centre, radius = world.data.geom_xpos[g].copy(), float(world.model.geom_size[g][0])
    assert radius == pytest.approx(0.12)
    assert abs(centre[1]) < 1e-9 and centre[2] == pytest.approx(0.985)
    world = _world(SceneSpec(obstacles=(_wall(centre[0] + radius + gap),)))
    c = flight_clearance(world, np.zeros(1), _hover_qpos(world)[None])
    assert c.min_m == pytest.approx(gap, abs=1e-6)
    assert (c.robot, c.scene, c.samples) == ("generator_0_collision_0", "wall", 1)


def test_a_flight_into_an_obstacle_fails_its_clearance_check():
    """The robot's shapes make no contacts in the simulator, so a flight through a wall would
    otherwise count as flown; its clearance check fails it. Far from the wall it passes."""
    plan = _plan(move_x=0.4)
    runs = {}
    for face in (0.5, 2.0):  # generator 0's sphere reaches x = 0.73 at the end of the move
        _, summary = fly_plan(PLATFORM, SceneSpec(obstacles=(_wall(face),)), plan, SimConfig())
        check = next(c for c in summary["task_checks"] if c["kind"] == "clearance")
        runs[face] = (summary, check)
    summary, check = runs[0.5]
    assert summary["clearance"]["min_m"] < -0.15 and summary["clearance"]["scene"] == "wall"
    assert not check["passed"] and not summary["success"]
    summary, check = runs[2.0]
    assert summary["clearance"]["min_m"] == REPORT_WITHIN_M  # nothing that near
    assert summary["clearance"]["robot"] == ""
    assert check["passed"] and summary["success"]


def test_the_fingers_are_not_checked_against_what_they_close_on():
    """As in planning: the gripper's links against the handle the plan closes on are left out;
    against the drawer's front behind it, and the rest of the platform against the handle,
    they are checked."""
    X = pin.SE3(np.eye(3), np.r_[1.0, 0, 0.5])
    spec = SceneSpec(
        objects=(
            SceneObject("cab", load_urdf(asset_path("objects", "drawer_cabinet", "model.urdf")), X),
        )
    )
    close = GripperEvent("close", "end", "cab", "handle_grasp")
    world = _world(
        spec, _plan(events=[close], objects={"cab": ObjectState(X, {"drawer_joint": 0.0})})
    )
    m = world.model
    ra, sb = checked_pairs(world)
    pairs = {(m.geom(a).name, m.geom(b).name) for a, b in zip(ra, sb, strict=True)}
    handle = [
        m.geom(g).name for g in range(m.ngeom) if m.geom(g).name.startswith("cab__handle_collision")
    ]
    assert len(handle) == 3
    for finger in ("gripper_finger_left_collision_0", "arm_link_3_collision_0"):
        assert not any((finger, h) in pairs for h in handle)
        assert (finger, "cab__drawer_collision_0") in pairs
    assert all(("generator_0_collision_0", h) in pairs for h in handle)
