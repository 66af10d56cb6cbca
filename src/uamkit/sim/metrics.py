"""Tracking metrics and physical task checks of a closed-loop run."""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from uamkit.models.platform import VIRTUAL_BASE_JOINTS
from uamkit.models.scene import SceneSpec, object_link
from uamkit.plan import Plan
from uamkit.sim.clearance import Clearance, flight_clearance
from uamkit.sim.events import CAPTURE_RADIUS_M, object_pose
from uamkit.sim.loop import SimResult

JOINT_TOLERANCE = 0.02  # m or rad: an articulated joint at its planned final value
OBJECT_TOLERANCE_M = 0.03  # a carried object within this of where the plan put it
SOCKET_TOLERANCE_M = 0.005  # the bulb's tip within this of its seat in the socket


class CheckKind(enum.StrEnum):
    """What a task check measures."""

    JOINT = "joint"  # an articulated joint at its planned final value
    PLACEMENT = "placement"  # a free object where the plan put it
    SEAT = "seat"  # a bulb in its socket
    CLEARANCE = "clearance"  # the flight kept clear of everything


@dataclass(frozen=True)
class TaskCheck:
    """One physical outcome measured in the simulator."""

    name: str
    passed: bool
    value: float
    tolerance: float
    kind: CheckKind | None = None

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {
            "name": self.name,
            "kind": self.kind or "",
            "passed": self.passed,
            "value": self.value,
            "tolerance": self.tolerance,
        }


def tracking_errors(
    position_error: np.ndarray,
    attitude_error: np.ndarray,
    reference: np.ndarray,
    state: np.ndarray,
) -> dict[str, float]:
    """RMSE of position (m), attitude (deg) and arm joints (rad) and the largest position error,
    from each row's position error (m), attitude error (the angle of R_ref^T R, rad) and the
    reference and measured planning joints (K x n, the virtual base first, the gripper last):
    the simulator's summary and the real flight's report alike."""
    if not len(position_error):
        nan = float("nan")
        return dict.fromkeys(
            ("position_rmse_m", "attitude_rmse_deg", "arm_rmse_rad", "max_position_error_m"), nan
        )
    arm = slice(len(VIRTUAL_BASE_JOINTS), -1)  # q_M without the gripper
    arm_err = reference[:, arm] - state[:, arm]
    return {
        "position_rmse_m": float(np.sqrt(np.mean(position_error**2))),
        "attitude_rmse_deg": float(np.degrees(np.sqrt(np.mean(attitude_error**2)))),
        "arm_rmse_rad": float(np.sqrt(np.mean(arm_err**2))),
        "max_position_error_m": float(np.max(position_error)),
    }


def tracking_metrics(result: SimResult) -> dict[str, float]:
    """:func:`tracking_errors` of a run's log, and its share of rotor commands saturated."""
    L = result.log
    errors = tracking_errors(L.position_error, L.attitude_error, L.reference, L.state)
    saturation = float(result.saturation_fraction) if len(L.t) else float("nan")
    return {**errors, "saturation_fraction": saturation}


def _joint_checks(result: SimResult, spec: SceneSpec, plan: Plan) -> list[TaskCheck]:
    """Each joint the plan drives (an articulation's goal) at its planned final value; joints
    that only follow (a knob spinning freely) are not the task."""
    d = result.world.data
    checks = []
    for (obj, jn), _ in plan.joint_targets().items():
        spec.object(obj)  # an object of this world
        v = plan.objects_final[obj].joints[jn]
        q = float(d.joint(object_link(obj, jn)).qpos[0])
        ok = abs(q - v) <= JOINT_TOLERANCE
        checks.append(
            TaskCheck(f"{obj}/{jn} at {v:.3g}", ok, abs(q - v), JOINT_TOLERANCE, CheckKind.JOINT)
        )
    return checks


def _object_checks(result: SimResult, spec: SceneSpec, plan: Plan) -> list[TaskCheck]:
    """Each free object where the plan put it."""
    checks = []
    for obj in spec.objects:
        if obj.movable:
            p, _ = object_pose(result.world, spec, obj.name)
            err = float(np.linalg.norm(p - plan.objects_final[obj.name].position))
            ok = err <= OBJECT_TOLERANCE_M
            checks.append(
                TaskCheck(f"{obj.name} in place", ok, err, OBJECT_TOLERANCE_M, CheckKind.PLACEMENT)
            )
    return checks


def _seat_checks(result: SimResult, spec: SceneSpec, plan: Plan) -> list[TaskCheck]:
    """Each object let go into a seat: caught by the socket's funnel, and seated."""
    checks = []
    for obj_name, seat in plan.seats():
        tip = _link_world(result, spec, obj_name, seat.tip)
        rec = _link_world(result, spec, seat.socket, seat.receptacle)
        goal = rec[0] + rec[1] @ np.array([0.0, 0.0, seat.depth_m])
        err = float(np.linalg.norm(tip[0] - goal))
        cap = result.socket_capture
        if cap is not None:
            name = f"{obj_name} let go within {seat.socket}'s funnel (off its axis)"
            checks.append(
                TaskCheck(name, cap.captured, cap.lateral_m, CAPTURE_RADIUS_M, CheckKind.SEAT)
            )
        ok = err <= SOCKET_TOLERANCE_M
        checks.append(
            TaskCheck(
                f"{obj_name} seated in {seat.socket}", ok, err, SOCKET_TOLERANCE_M, CheckKind.SEAT
            )
        )
    return checks


def clearance_check(clearance: Clearance) -> TaskCheck:
    """The platform's shapes never overlapped the scene's in flight (:mod:`uamkit.sim.clearance`)."""
    where = f" (closest: {clearance.robot} / {clearance.scene})" if clearance.robot else ""
    name = "platform clear of the scene" + where
    return TaskCheck(name, clearance.min_m >= 0.0, clearance.min_m, 0.0, CheckKind.CLEARANCE)


def task_checks(
    result: SimResult, spec: SceneSpec, plan: Plan, clearance: Clearance | None = None
) -> list[TaskCheck]:
    """Did the world end as planned? Articulated joints, carried objects, bulbs in sockets,
    and (with the flight's ``clearance``) the platform clear of the scene all the way."""
    checks = (
        _joint_checks(result, spec, plan)
        + _object_checks(result, spec, plan)
        + _seat_checks(result, spec, plan)
    )
    return checks + ([clearance_check(clearance)] if clearance is not None else [])


def measured_clearance(result: SimResult) -> Clearance:
    """The flight's closest approach of the platform to the scene, over its log rows."""
    return flight_clearance(result.world, result.log.t, result.qpos)


def _link_world(
    result: SimResult, spec: SceneSpec, obj_name: str, link: str
) -> tuple[np.ndarray, np.ndarray]:
    """World pose of an object's link in the simulation (from its body and the tree)."""
    obj = spec.object(obj_name)
    p_root, R_root = object_pose(result.world, spec, obj_name)
    d = result.world.data
    q = {
        j.name: float(d.joint(object_link(obj_name, j.name)).qpos[0])
        for j in obj.tree.moving_joints
    }
    X = pin.SE3(R_root, p_root) * obj.tree.link_poses(q)[link]
    return np.array(X.translation), np.array(X.rotation)


def _link_box(geoms: tuple[Any, ...]) -> tuple[np.ndarray, np.ndarray] | None:
    """The axis-aligned box (in the link's frame) around a link's primitive collision shapes
    (None if it has none: meshes are not boxed here)."""
    corners = []
    for g in geoms:
        if g.kind == "mesh":
            continue
        if g.kind == "box":
            half = 0.5 * np.asarray(g.size)
        elif g.kind == "sphere":
            half = np.full(3, g.size[0])
        else:  # cylinder (radius, length)
            half = np.array([g.size[0], g.size[0], 0.5 * g.size[-1]])
        for sx in (-1, 1):
            for sy in (-1, 1):
                for sz in (-1, 1):
                    corners.append(g.origin.act(half * np.array([sx, sy, sz])))
    if not corners:
        return None
    c = np.array(corners)
    return c.min(axis=0), c.max(axis=0)


def containment_checks(
    result: Any, spec: SceneSpec, placements: list[tuple[str, str, str]]
) -> list[TaskCheck]:
    """Each object placed into a link (``(object, into, into_link)``): its root inside the
    box around that link's shapes (a toy in the drawer). The value is how far inside (m; the
    distance to the box's nearest face, negative outside)."""
    checks = []
    for obj_name, into, link in placements:
        p_obj, _ = object_pose(result.world, spec, obj_name)
        p_link, R_link = _link_world(result, spec, into, link)
        local = R_link.T @ (p_obj - p_link)
        box = _link_box(spec.object(into).tree.link(link).collisions)
        if box is None:
            continue
        lo, hi = box
        margin = float(min(np.min(local - lo), np.min(hi - local)))
        name = f"{obj_name} inside {into}/{link}"
        checks.append(TaskCheck(name, margin >= 0.0, margin, 0.0, CheckKind.PLACEMENT))
    return checks
