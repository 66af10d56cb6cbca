"""The fixed planning problems of ``uamkit bench planning`` (and of the planner tests).

(a) ``drawer``: holding the handle of a closed drawer, pull it 0.3 m open (inverted prismatic
joint, 11-DoF chain); (b) ``door``: holding a cabinet door's handle, swing it 90 degrees open
(inverted revolute joint, 11 DoF); (c) ``reach_over_wall``: fly from behind a 1.2 m wall
over it and reach into an open cabinet with the end-effector (10 DoF).

Each start state is computed once, deterministically: the grasping states by inverse
kinematics onto the handle's grasp frame, the virtual joint then taking the exact TCP-to-handle
transform of that state so that the chain starts closed.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable

import numpy as np
import pinocchio as pin

from uamkit.assets import asset_path
from uamkit.errors import PlanningError
from uamkit.models.platform import TCP_FRAME, PlatformModel, default_platform
from uamkit.models.scene import Obstacle, SceneObject, object_link
from uamkit.models.tree import Geometry
from uamkit.models.urdf import load_urdf
from uamkit.planning.evaluate import ChainEvaluator
from uamkit.planning.goals import JointGoal, PoseGoal
from uamkit.planning.ik import IKSettings, solve_ik
from uamkit.planning.problem import PlannerOptions, TrajOptProblem
from uamkit.spatial import se3
from uamkit.tasks.actions.base import GRASP_NEIGHBOUR_SAFETY_M
from uamkit.vkc.chain import Grasp, build_vkc, touch_neighbour_pairs

GRIPPER_HALF_OPEN = 0.00975


def object_model(name: str):
    """A shipped object model (``assets/objects/<name>/model.urdf``)."""
    return load_urdf(asset_path("objects", name, "model.urdf"))


def grasp_state(
    platform: PlatformModel,
    obj: SceneObject,
    link: str,
    guess: dict[str, float],
    obstacles: tuple[Obstacle, ...] = (),
) -> tuple[np.ndarray, Grasp]:
    """A collision-free state of the free-flying chain with the TCP on ``link``'s frame, and
    the :class:`Grasp` whose virtual joint is exactly that state's TCP-to-link transform."""
    free = build_vkc(platform, objects=[obj], obstacles=obstacles, touch=[(obj.name, link)])
    X_goal = obj.link_poses()[link]
    start = free.state(guess)
    near = {
        pair: GRASP_NEIGHBOUR_SAFETY_M for pair in touch_neighbour_pairs(obj.name, obj.tree, link)
    }
    problem = TrajOptProblem(
        free,
        start,
        (PoseGoal(TCP_FRAME, X_goal, 1e-3, 1e-3),),
        fixed_joints=("gripper",),
        pair_safety=near,
    )
    ik = solve_ik(ChainEvaluator(problem), start, settings=IKSettings(max_iterations=400))
    if not ik.converged or ik.min_distance_margin < 0:
        raise PlanningError(
            f"no collision-free grasp of '{obj.name}/{link}' from {guess} (goal error "
            f"{ik.goal_error:.3g} x tolerance, clearance margin {ik.min_distance_margin:.3g} m)"
        )
    X_tcp = free.frame_pose(ik.q, TCP_FRAME)
    return ik.q, Grasp(obj, link, X_tcp.actInv(X_goal))


def _articulation(
    obj: SceneObject,
    guess: dict[str, float],
    joint: str,
    target: float,
    options: PlannerOptions,
    platform: PlatformModel,
    name: str,
) -> TrajOptProblem:
    q_free, grasp = _cached_grasp(obj.name, tuple(sorted(guess.items())))
    vkc = build_vkc(platform, grasp=grasp, name=name)
    n_robot = len(platform.robot_joint_names)
    start = vkc.state({n: q_free[k] for k, n in enumerate(vkc.joint_names[:n_robot])})
    start[vkc.index(object_link(obj.name, joint))] = obj.q.get(joint, 0.0)
    goal = JointGoal({object_link(obj.name, joint): target}, 0.01, name=f"{joint} = {target:g}")
    return TrajOptProblem(vkc, start, (goal,), options, fixed_joints=("gripper",), name=name)


def _drawer_object() -> SceneObject:
    return SceneObject(
        "drawer_cabinet",
        object_model("drawer_cabinet"),
        se3((1.0, 0.0, 0.8)),
        {"drawer_joint": 0.0},
    )


def _door_object() -> SceneObject:
    return SceneObject(
        "door_cabinet", object_model("door_cabinet"), se3((1.0, 0.0, 0.6)), {"door_joint": 0.0}
    )


_GUESS = {"base_x": 1.6, "base_z": 1.2, "gripper": GRIPPER_HALF_OPEN}


@functools.cache
def _cached_grasp(obj_name: str, guess: tuple[tuple[str, float], ...]) -> tuple[np.ndarray, Grasp]:
    obj = {"drawer_cabinet": _drawer_object, "door_cabinet": _door_object}[obj_name]()
    return grasp_state(default_platform(), obj, "handle_grasp", dict(guess))


def drawer_problem(options: PlannerOptions | None = None) -> TrajOptProblem:
    """(a) Pull the drawer 0.3 m open while holding its handle."""
    return _articulation(
        _drawer_object(),
        _GUESS,
        "drawer_joint",
        0.3,
        options or PlannerOptions(),
        default_platform(),
        "drawer",
    )


def door_problem(options: PlannerOptions | None = None) -> TrajOptProblem:
    """(b) Swing the cabinet door 90 degrees open while holding its handle."""
    return _articulation(
        _door_object(),
        {**_GUESS, "base_z": 0.9},
        "door_joint",
        -1.57,
        options or PlannerOptions(),
        default_platform(),
        "door",
    )


def reach_problem(options: PlannerOptions | None = None) -> TrajOptProblem:
    """(c) Fly over a wall and reach into an open cabinet, TCP pointing in."""
    platform = default_platform()
    cabinet = SceneObject(
        "door_cabinet", object_model("door_cabinet"), se3((1.6, 0.0, 0.3)), {"door_joint": -1.57}
    )
    wall = Obstacle(
        "wall", Geometry("box", (0.1, 2.0, 1.2), rgba=(0.6, 0.6, 0.6, 1.0)), se3((0.5, 0.0, 0.6))
    )
    vkc = build_vkc(platform, objects=[cabinet], obstacles=[wall], name="reach_over_wall")
    start = vkc.state({"base_x": -0.4, "base_z": 0.9, "gripper": GRIPPER_HALF_OPEN})
    # upper compartment: between the shelf (z 0.26) and the top (z 0.48) of the carcass
    X_goal = pin.SE3(pin.rpy.rpyToMatrix(0.0, -np.pi / 2, 0.0), np.array([1.75, 0.0, 0.3 + 0.37]))
    goal = PoseGoal(TCP_FRAME, X_goal, 0.005, 0.03, name="tcp in cabinet")
    return TrajOptProblem(
        vkc,
        start,
        (goal,),
        options or PlannerOptions(),
        fixed_joints=("gripper",),
        name="reach_over_wall",
    )


PROBLEMS: dict[str, Callable[[PlannerOptions | None], TrajOptProblem]] = {
    "drawer": drawer_problem,
    "door": door_problem,
    "reach_over_wall": reach_problem,
}


def with_waypoints(options: PlannerOptions, n: int, reference: int = 30) -> PlannerOptions:
    """The same problem resolved at ``n`` waypoints: eq. (8)'s per-step limits scale so that
    the whole action may cover the same distance as with ``reference`` waypoints."""
    k = (reference - 1) / (n - 1)
    return dataclasses.replace(
        options,
        n_waypoints=n,
        max_step_m=options.max_step_m * k,
        max_step_rad=options.max_step_rad * k,
    )
