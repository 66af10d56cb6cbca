"""The plan on disk: ``plan.json`` (every step's segments with joint names, waypoints, nominal
timing and attachments, loadable by the simulator) and ``summary.json``.

``plan.json`` format (``"format": "uamkit-plan/1"``)::

    {"scenario": str, "scenario_file": str | null, "success": true,
     "robot_joints": [10 names: virtual base x, y, z, roll, pitch, yaw, then q_M],
     "objects_initial": {name: {"position": [3], "quat_wxyz": [4], "joints": {...}}},
     "steps": [{"name", "action", "events": [str],
                "segments": [{"name", "joint_names": [n], "waypoints": [[n] * T], "time_s": [T],
                              "attachment": {"kind": "articulated" | "carried", "object", ...} | {}}]}],
     "objects_final": {...}}

A failed plan writes ``summary.json`` with ``"success": false`` and the failing step, and no
``plan.json`` (a stale one from an earlier run is removed).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from uamkit.errors import ScenarioError
from uamkit.io import write_json_atomic
from uamkit.spatial import quat_wxyz
from uamkit.tasks.runner import TaskPlan
from uamkit.tasks.scene import Scene
from uamkit.trajectory import time_path

PLAN_FORMAT = "uamkit-plan/1"


def _objects(scene: Scene) -> dict[str, Any]:
    return {
        name: {
            "position": o.X_W_root.translation.tolist(),
            "quat_wxyz": quat_wxyz(o.X_W_root.rotation).tolist(),
            "joints": dict(o.q),
        }
        for name, o in scene.objects.items()
    }


def _times(X: np.ndarray, names: tuple[str, ...]) -> np.ndarray:
    """When the minimum-jerk reference that the simulator flies passes each waypoint (s)."""
    return time_path(X[:, :10], names[:10]).waypoint_times(len(X))


def plan_document(plan: TaskPlan) -> dict[str, Any]:
    """``plan.json`` contents."""
    steps = []
    for s in plan.steps:
        segs = []
        for seg in s.segments:
            segs.append(
                {
                    "name": seg.name,
                    "joint_names": list(seg.joint_names),
                    "waypoints": seg.waypoints.tolist(),
                    "time_s": _times(seg.waypoints, seg.joint_names).tolist(),
                    "attachment": seg.attachment,
                }
            )
        steps.append(
            {"name": s.name, "action": s.action, "events": list(s.events), "segments": segs}
        )
    return {
        "format": PLAN_FORMAT,
        "scenario": plan.scenario.name,
        "scenario_file": str(plan.scenario.path) if plan.scenario.path else None,
        "success": plan.success,
        "robot_joints": list(plan.scenes[0].joint_names),
        "objects_initial": _objects(plan.scenes[0]),
        "steps": steps,
        "objects_final": _objects(plan.scenes[-1]),
    }


def summary_document(plan: TaskPlan) -> dict[str, Any]:
    """``summary.json`` contents (the ``plan`` part)."""
    failed = plan.failed_step
    doc: dict[str, Any] = {
        "scenario": plan.scenario.name,
        "success": plan.success,
        "plan": {
            "success": plan.success,
            "planning_time_s": plan.planning_time_s,
            "steps": [s.summary() for s in plan.steps],
        },
    }
    if failed is not None:
        doc["plan"]["failed_step"] = {
            "index": failed.index,
            "name": failed.name,
            "error": failed.error,
        }
    elif not plan.success:
        doc["plan"]["failed_step"] = {
            "index": len(plan.steps),
            "name": None,
            "error": "not all steps planned",
        }
    return doc


def write_plan(plan: TaskPlan, out: Path) -> Path:
    """Write ``plan.json`` (on success only) and ``summary.json`` into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    plan_file = out / "plan.json"
    if plan.success:
        write_json_atomic(plan_file, plan_document(plan))
    else:
        plan_file.unlink(missing_ok=True)
    return write_json_atomic(out / "summary.json", summary_document(plan))


def load_plan(path: str | Path) -> dict[str, Any]:
    """Read a ``plan.json`` (or the folder holding it), checking its format."""
    p = Path(path)
    if p.is_dir():
        p = p / "plan.json"
    if not p.is_file():
        raise ScenarioError(f"no plan found at {p} (run `uamkit plan SCENARIO --out DIR` first)")
    try:
        doc = json.loads(p.read_text())
    except json.JSONDecodeError as exc:
        raise ScenarioError(f"{p}: not valid JSON: {exc}") from None
    if doc.get("format") != PLAN_FORMAT:
        raise ScenarioError(
            f"{p}: unknown plan format {doc.get('format')!r}; expected {PLAN_FORMAT!r}"
        )
    if not doc.get("success"):
        raise ScenarioError(f"{p}: this plan did not succeed; it cannot be flown")
    for s in doc["steps"]:
        for seg in s["segments"]:
            seg["waypoints"] = np.asarray(seg["waypoints"], dtype=float)
            seg["time_s"] = np.asarray(seg["time_s"], dtype=float)
    return doc
