"""Tracking metrics and physical task checks of a closed-loop run."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from uamkit.sim.loop import CAPTURE_RADIUS_M, SimResult, object_pose
from uamkit.tasks.scenario import Scenario
from uamkit.vkc.chain import object_link

JOINT_TOLERANCE = 0.02  # m or rad: an articulated joint at its planned final value
OBJECT_TOLERANCE_M = 0.03  # a carried object within this of where the plan put it
SOCKET_TOLERANCE_M = 0.005  # the bulb's tip within this of its seat in the socket


@dataclass(frozen=True)
class TaskCheck:
    """One physical outcome measured in the simulator."""

    name: str
    passed: bool
    value: float
    tolerance: float

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {
            "name": self.name,
            "passed": self.passed,
            "value": self.value,
            "tolerance": self.tolerance,
        }


def tracking_metrics(result: SimResult) -> dict[str, float]:
    """RMSE of position (m), attitude (deg) and arm joints (rad), max position error, saturation."""
    L = result.log
    if not len(L.t):
        return {
            "position_rmse_m": float("nan"),
            "attitude_rmse_deg": float("nan"),
            "arm_rmse_rad": float("nan"),
            "max_position_error_m": float("nan"),
            "saturation_fraction": float("nan"),
        }
    arm_err = L.reference[:, 6:9] - L.state[:, 6:9]
    return {
        "position_rmse_m": float(np.sqrt(np.mean(L.position_error**2))),
        "attitude_rmse_deg": float(np.degrees(np.sqrt(np.mean(L.attitude_error**2)))),
        "arm_rmse_rad": float(np.sqrt(np.mean(arm_err**2))),
        "max_position_error_m": float(np.max(L.position_error)),
        "saturation_fraction": float(result.saturation_fraction),
    }


def task_checks(result: SimResult, scenario: Scenario, plan: dict[str, Any]) -> list[TaskCheck]:
    """Did the world end as planned? Articulated joints, carried objects, bulbs in sockets."""
    final = plan["objects_final"]
    initial = plan["objects_initial"]
    checks: list[TaskCheck] = []
    d = result.world.data
    for obj in scenario.objects:
        target = final[obj.name]
        for jn, v in target["joints"].items():
            if abs(v - initial[obj.name]["joints"].get(jn, v)) < 1e-9 and not any(
                s.action == "articulate" and s.object == obj.name for s in scenario.steps
            ):
                continue
            q = float(d.joint(object_link(obj.name, jn)).qpos[0])
            checks.append(
                TaskCheck(
                    f"{obj.name}/{jn} at {v:.3g}",
                    abs(q - v) <= JOINT_TOLERANCE,
                    abs(q - v),
                    JOINT_TOLERANCE,
                )
            )
        if obj.movable:
            p, _ = object_pose(result.world, scenario, obj.name)
            err = float(np.linalg.norm(p - np.asarray(target["position"])))
            where = "in place"
            checks.append(
                TaskCheck(f"{obj.name} {where}", err <= OBJECT_TOLERANCE_M, err, OBJECT_TOLERANCE_M)
            )
    for step in scenario.steps:
        if step.action == "insert" and step.object and step.into and step.into_link and step.link:
            bulb, socket = scenario.object(step.object), scenario.object(step.into)
            tip = _link_world(result, scenario, bulb.name, step.link)
            seat = _link_world(result, scenario, socket.name, step.into_link)
            goal = seat[0] + seat[1] @ np.array([0.0, 0.0, step.depth])
            err = float(np.linalg.norm(tip[0] - goal))
            cap = result.socket_capture
            if cap is not None:
                checks.append(
                    TaskCheck(
                        f"{bulb.name} let go within {socket.name}'s funnel (off its axis)",
                        cap.captured,
                        cap.lateral_m,
                        CAPTURE_RADIUS_M,
                    )
                )
            checks.append(
                TaskCheck(
                    f"{bulb.name} seated in {socket.name}",
                    err <= SOCKET_TOLERANCE_M,
                    err,
                    SOCKET_TOLERANCE_M,
                )
            )
    return checks


def _link_world(
    result: SimResult, scenario: Scenario, obj_name: str, link: str
) -> tuple[np.ndarray, np.ndarray]:
    """World pose of an object's link in the simulation (from its body and the tree)."""
    obj = scenario.object(obj_name)
    p_root, R_root = object_pose(result.world, scenario, obj_name)
    import pinocchio as pin

    X_root = pin.SE3(R_root, p_root)
    X = X_root * obj.tree.link_poses({})[link] if not obj.tree.moving_joints else None
    if X is None:
        q = {
            j.name: float(result.world.data.joint(object_link(obj_name, j.name)).qpos[0])
            for j in obj.tree.moving_joints
        }
        X = X_root * obj.tree.link_poses(q)[link]
    return np.array(X.translation), np.array(X.rotation)
