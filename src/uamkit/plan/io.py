"""``plan.json``: the plan contract on disk (``"format": "uamkit-plan/2"``).

::

    {"format", "scenario": str, "scenario_file": str | null, "success": bool,
     "planning_time_s": float, "robot_joints": [names: virtual base x, y, z, roll, pitch, yaw, q_M],
     "objects_initial": {name: {"position": [3], "quat_wxyz": [4], "joints": {joint: value}}},
     "steps": [{"name", "action", "success", "planning_time_s", "notes": [str], "error"?,
                "segments": [{"name", "joint_names": [n], "waypoints": [[n] * T], "time_s": [T],
                              "attachment": {"kind": "articulated", "object", "link",
                                             "X_tcp_link": 4x4}
                                          | {"kind": "carried", "object", "X_tcp_root": 4x4} | {},
                              "events": [{"action": "close" | "open", "at": "start" | "end",
                                          "object", "link"?, "seat"?: {"socket", "receptacle",
                                          "tip", "depth_m"}}],
                              "stats": {"iterations", "min_clearance_m", "max_violation"}}]}],
     "objects_final": {...}}

Reading checks the format and every field, and says which one is wrong.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from uamkit.errors import Failure
from uamkit.io import write_json_atomic
from uamkit.plan.types import (
    ArticulatedAttachment,
    Attachment,
    CarriedAttachment,
    GripperEvent,
    ObjectState,
    Plan,
    PlanContractError,
    PlanStep,
    Seat,
    Segment,
    SegmentStats,
)
from uamkit.spatial import quat_wxyz

PLAN_FORMAT = "uamkit-plan/2"


def _pose(X: pin.SE3) -> dict[str, Any]:
    return {"position": X.translation.tolist(), "quat_wxyz": quat_wxyz(X.rotation).tolist()}


def _objects(objects: dict[str, ObjectState] | Any) -> dict[str, Any]:
    return {n: {**_pose(o.X_W), "joints": dict(o.joints)} for n, o in objects.items()}


def _attachment(a: Attachment | None) -> dict[str, Any]:
    if isinstance(a, ArticulatedAttachment):
        return {
            "kind": a.kind,
            "object": a.object,
            "link": a.link,
            "X_tcp_link": a.X_tcp_link.homogeneous.tolist(),
        }
    if isinstance(a, CarriedAttachment):
        return {"kind": a.kind, "object": a.object, "X_tcp_root": a.X_tcp_root.homogeneous.tolist()}
    return {}


def _event(e: GripperEvent) -> dict[str, Any]:
    out: dict[str, Any] = {"action": e.action, "at": e.at, "object": e.object}
    if e.link is not None:
        out["link"] = e.link
    if e.seat is not None:
        s = e.seat
        out["seat"] = {
            "socket": s.socket,
            "receptacle": s.receptacle,
            "tip": s.tip,
            "depth_m": s.depth_m,
        }
    return out


def _finite_or_none(x: float) -> float | None:
    return x if math.isfinite(x) else None


def _segment(seg: Segment) -> dict[str, Any]:
    return {
        "name": seg.name,
        "joint_names": list(seg.joint_names),
        "waypoints": np.asarray(seg.waypoints).tolist(),
        "time_s": np.asarray(seg.time_s).tolist(),
        "attachment": _attachment(seg.attachment),
        "events": [_event(e) for e in seg.events],
        "targets": [{"object": o, "joint": j, "value": v} for (o, j), v in seg.targets.items()],
        "stats": {
            "iterations": seg.stats.iterations,
            "min_clearance_m": _finite_or_none(seg.stats.min_clearance_m),
            "max_violation": seg.stats.max_violation,
            "round": seg.stats.round,
        },
    }


def plan_to_dict(plan: Plan) -> dict[str, Any]:
    """The JSON document of a plan."""
    steps = []
    for s in plan.steps:
        step: dict[str, Any] = {
            "name": s.name,
            "action": s.action,
            "success": s.success,
            "planning_time_s": s.planning_time_s,
            "notes": list(s.notes),
            "segments": [_segment(seg) for seg in s.segments],
        }
        if s.error is not None:
            step["error"] = s.error
        if s.failure is not None:
            step["failure"] = s.failure
        if s.strategy:
            step["strategy"] = s.strategy
        steps.append(step)
    return {
        "format": PLAN_FORMAT,
        "scenario": plan.scenario,
        "scenario_file": plan.scenario_file,
        "success": plan.success,
        "planning_time_s": plan.planning_time_s,
        "robot_joints": list(plan.robot_joints),
        "objects_initial": _objects(plan.objects_initial),
        "steps": steps,
        "objects_final": _objects(plan.objects_final),
    }


class _Reader:
    """Reads one document, naming the field that is wrong."""

    def __init__(self, source: str):
        self.source = source

    def fail(self, where: str, message: str) -> PlanContractError:
        return PlanContractError(f"{self.source}: {where}: {message}")

    def get(self, d: Any, key: str, where: str, kind: type | tuple[type, ...]) -> Any:
        if not isinstance(d, dict) or key not in d:
            raise self.fail(where, f"missing '{key}'")
        v = d[key]
        if not isinstance(v, kind) or (isinstance(v, bool) and kind in (int, float, (int, float))):
            raise self.fail(
                f"{where}.{key}", f"expected {getattr(kind, '__name__', kind)}, got {v!r}"
            )
        return v

    def number(self, d: Any, key: str, where: str) -> float:
        return float(self.get(d, key, where, (int, float)))

    def array(self, v: Any, where: str, shape: tuple[int, ...] | None = None) -> np.ndarray:
        try:
            a = np.asarray(v, dtype=float)
        except (TypeError, ValueError):
            raise self.fail(where, "expected numbers") from None
        if (shape is not None and a.shape != shape) or not np.all(np.isfinite(a)):
            raise self.fail(where, f"expected finite numbers of shape {shape}, got {a.shape}")
        return a

    def matrix(self, v: Any, where: str) -> pin.SE3:
        H = self.array(v, where, (4, 4))
        return pin.SE3(H)

    def state(self, v: Any, where: str) -> ObjectState:
        p = self.array(self.get(v, "position", where, list), f"{where}.position", (3,))
        q = self.array(self.get(v, "quat_wxyz", where, list), f"{where}.quat_wxyz", (4,))
        if abs(np.linalg.norm(q) - 1.0) > 1e-6:
            raise self.fail(f"{where}.quat_wxyz", f"not a unit quaternion: {q.tolist()}")
        joints = self.get(v, "joints", where, dict)
        values = {k: self.number(joints, k, f"{where}.joints") for k in joints}
        return ObjectState(pin.SE3(pin.Quaternion(*q).toRotationMatrix(), p), values)

    def objects(self, d: Any, key: str) -> dict[str, ObjectState]:
        t = self.get(d, key, "(top level)", dict)
        return {n: self.state(v, f"{key}.{n}") for n, v in t.items()}

    def attachment(self, v: Any, where: str) -> Attachment | None:
        if not isinstance(v, dict):
            raise self.fail(where, f"expected a table, got {v!r}")
        if not v:
            return None
        kind = self.get(v, "kind", where, str)
        obj = self.get(v, "object", where, str)
        if kind == "articulated":
            link = self.get(v, "link", where, str)
            return ArticulatedAttachment(
                obj, link, self.matrix(v.get("X_tcp_link"), f"{where}.X_tcp_link")
            )
        if kind == "carried":
            return CarriedAttachment(obj, self.matrix(v.get("X_tcp_root"), f"{where}.X_tcp_root"))
        raise self.fail(
            f"{where}.kind", f"unknown attachment {kind!r}; expected articulated or carried"
        )

    def event(self, v: Any, where: str) -> GripperEvent:
        seat = None
        if isinstance(v, dict) and "seat" in v:
            s = v["seat"]
            w = f"{where}.seat"
            seat = Seat(
                self.get(s, "socket", w, str),
                self.get(s, "receptacle", w, str),
                self.get(s, "tip", w, str),
                self.number(s, "depth_m", w),
            )
        link = v.get("link") if isinstance(v, dict) else None
        return GripperEvent(
            self.get(v, "action", where, str),
            self.get(v, "at", where, str),
            self.get(v, "object", where, str),
            link if isinstance(link, str) else None,
            seat,
        )

    def segment(self, v: Any, where: str) -> Segment:
        names = tuple(self.get(v, "joint_names", where, list))
        X = self.array(self.get(v, "waypoints", where, list), f"{where}.waypoints")
        t = self.array(self.get(v, "time_s", where, list), f"{where}.time_s")
        stats = v.get("stats", {})
        clear = stats.get("min_clearance_m") if isinstance(stats, dict) else None
        return Segment(
            self.get(v, "name", where, str),
            names,
            X,
            t,
            self.attachment(v.get("attachment", {}), f"{where}.attachment"),
            tuple(self.event(e, f"{where}.events[{k}]") for k, e in enumerate(v.get("events", []))),
            SegmentStats(
                int(stats.get("iterations", 0)) if isinstance(stats, dict) else 0,
                float(clear) if isinstance(clear, int | float) else float("inf"),
                float(stats.get("max_violation", 0.0)) if isinstance(stats, dict) else 0.0,
                str(stats.get("round", "")) if isinstance(stats, dict) else "",
            ),
            self.targets(v.get("targets", []), f"{where}.targets"),
        )

    def targets(self, v: Any, where: str) -> dict[tuple[str, str], float]:
        if not isinstance(v, list):
            raise self.fail(where, f"expected a list, got {v!r}")
        return {
            (
                self.get(t, "object", f"{where}[{k}]", str),
                self.get(t, "joint", f"{where}[{k}]", str),
            ): self.number(t, "value", f"{where}[{k}]")
            for k, t in enumerate(v)
        }

    def step(self, k: int, v: Any) -> PlanStep:
        where = f"steps[{k}]"
        segs = self.get(v, "segments", where, list)
        notes = v.get("notes", [])
        return PlanStep(
            k,
            self.get(v, "name", where, str),
            self.get(v, "action", where, str),
            bool(v.get("success", True)),
            tuple(self.segment(s, f"{where}.segments[{i}]") for i, s in enumerate(segs)),
            float(v.get("planning_time_s", 0.0)),
            tuple(str(n) for n in notes) if isinstance(notes, list) else (),
            v.get("error"),
            self.failure(v.get("failure"), f"{where}.failure"),
            str(v.get("strategy", "")),
        )

    def failure(self, v: Any, where: str) -> Failure | None:
        if v is None:
            return None
        try:
            return Failure(v)
        except ValueError:
            known = ", ".join(repr(f.value) for f in Failure)
            raise self.fail(where, f"unknown failure {v!r}; failures are: {known}") from None


def plan_from_dict(doc: Any, source: str = "<plan>") -> Plan:
    """A plan from its JSON document; refuses another format or a malformed field."""
    r = _Reader(source)
    if not isinstance(doc, dict):
        raise r.fail("(top level)", "expected a JSON object")
    if doc.get("format") != PLAN_FORMAT:
        raise r.fail(
            "format",
            f"unknown plan format {doc.get('format')!r}; expected {PLAN_FORMAT!r} "
            "(plan the scenario again with this version of uamkit)",
        )
    steps = r.get(doc, "steps", "(top level)", list)
    scenario_file = doc.get("scenario_file")
    try:
        return Plan(
            scenario=r.get(doc, "scenario", "(top level)", str),
            robot_joints=tuple(r.get(doc, "robot_joints", "(top level)", list)),
            steps=tuple(r.step(k, s) for k, s in enumerate(steps)),
            objects_initial=r.objects(doc, "objects_initial"),
            objects_final=r.objects(doc, "objects_final"),
            success=bool(r.get(doc, "success", "(top level)", bool)),
            planning_time_s=float(doc.get("planning_time_s", 0.0)),
            scenario_file=scenario_file if isinstance(scenario_file, str) else None,
        )
    except PlanContractError as exc:
        if str(exc).startswith(source):
            raise
        raise PlanContractError(f"{source}: {exc}") from None


def write_plan_json(plan: Plan, path: str | Path) -> Path:
    """Write ``plan.json`` atomically."""
    return write_json_atomic(path, plan_to_dict(plan))


def read_plan(path: str | Path, *, flyable: bool = True) -> Plan:
    """Read a ``plan.json`` (or the folder holding it). ``flyable``: refuse a failed plan."""
    p = Path(path)
    if p.is_dir():
        p = p / "plan.json"
    if not p.is_file():
        raise PlanContractError(
            f"no plan found at {p} (run `uamkit plan SCENARIO --out DIR` first)"
        )
    try:
        doc = json.loads(p.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise PlanContractError(f"{p}: not valid JSON: {exc}") from None
    plan = plan_from_dict(doc, str(p))
    if flyable and not plan.success:
        raise PlanContractError(f"{p}: this plan did not succeed; it cannot be flown")
    return plan
