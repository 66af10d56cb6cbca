"""One action on a virtual kinematic chain, below the task layer: fly the free-flying UAM
from behind a wall to a point beyond it, with the trajectory optimizer and its independent
verifier.

    python examples/one_action.py
"""

from __future__ import annotations

import sys

import numpy as np
import pinocchio as pin

import uamkit
from uamkit.models.platform import TCP_FRAME
from uamkit.models.tree import Geometry
from uamkit.planning.goals import PoseGoal
from uamkit.spatial import se3


def main() -> int:
    platform = uamkit.default_platform()
    wall = uamkit.Obstacle("wall", Geometry("box", (0.1, 3.0, 1.4)), se3((1.0, 0.0, 0.7)))
    vkc = uamkit.build_vkc(platform, obstacles=[wall], name="over the wall")
    start = vkc.state({"base_z": 1.0, "gripper": platform.neutral_arm()[-1]})
    # the TCP as it is at the start, carried 2.4 m forward, to the other side of the wall
    X_start = vkc.frame_pose(start, TCP_FRAME)
    X_goal = pin.SE3(X_start.rotation, X_start.translation + np.array([2.4, 0.0, 0.0]))
    goal = PoseGoal(TCP_FRAME, X_goal, 0.005, 0.03, name="TCP beyond the wall")
    options = uamkit.PlannerOptions(n_waypoints=30, safety_distance_m=0.05)
    problem = uamkit.TrajOptProblem(
        vkc, start, (goal,), options, fixed_joints=("gripper",), name="over the wall"
    )
    result = uamkit.plan_problem(problem)  # raises PlanningError when nothing verifies
    top = float(np.max(result.trajectory[:, 2]))
    print(
        f"{result.name}: {result.iterations} iterations in {result.solve_time_s:.2f} s, "
        f"verified {result.verification.ok}, clearance {1000 * result.min_clearance_m:.0f} mm "
        f"({result.verification.min_clearance_pair}), highest base {top:.2f} m"
    )
    return 0 if result.success else 1


if __name__ == "__main__":
    sys.exit(main())
