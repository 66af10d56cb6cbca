"""Edits of a scenario as data (the parsed TOML table): find an object or a step by name, move
the whole scene rigidly, and make its file paths absolute so that the scenario can be written
anywhere (a failed trial's reproduction file)."""

from __future__ import annotations

import copy
import math
from pathlib import Path
from typing import Any

import numpy as np

from uamkit.errors import ScenarioError

Raw = dict[str, Any]


def named(items: list[Raw], name: str, kind: str, where: str) -> Raw:
    """The table in ``items`` called ``name`` (steps without a name are '<action> <k>')."""
    for k, item in enumerate(items):
        if item.get("name", f"{item.get('action')} {k + 1}") == name:
            return item
    names = [str(i.get("name", f"{i.get('action')} {k + 1}")) for k, i in enumerate(items)]
    raise ScenarioError(f"{where}: unknown {kind} '{name}'; {kind}s are: {', '.join(names)}")


def absolute_paths(raw: Raw, base: Path) -> Raw:
    """A copy of ``raw`` whose object URDFs and robot parameter file are absolute paths."""
    out = copy.deepcopy(raw)
    for obj in out.get("objects", []):
        if isinstance(obj, dict) and isinstance(obj.get("urdf"), str):
            obj["urdf"] = str((base / obj["urdf"]).resolve())
    robot = out.get("robot")
    if isinstance(robot, dict) and isinstance(robot.get("params"), str):
        robot["params"] = str((base / robot["params"]).resolve())
    return out


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


def _move_pose(table: Raw, R: np.ndarray, t: np.ndarray, yaw: float, oriented: bool) -> None:
    """``table``'s ``position`` moved by (R, t) and its ``rpy`` turned by ``yaw``; a table with
    no ``rpy`` gets one if it is ``oriented`` (an object), else its orientation stays free."""
    table["position"] = (R @ np.asarray(table["position"], dtype=float) + t).tolist()
    if "rpy" in table or oriented:
        rpy = [float(a) for a in table.get("rpy", [0.0, 0.0, 0.0])]
        rpy[2] = _wrap(rpy[2] + yaw)
        table["rpy"] = rpy


def move_scene(raw: Raw, yaw: float, shift: tuple[float, float]) -> Raw:
    """The scenario turned by ``yaw`` about the world z axis and shifted by ``shift`` (x, y):
    objects, obstacles, the robot's start and every target given in the world move together,
    so the task is the same task elsewhere (targets given relative to an object follow it)."""
    out = copy.deepcopy(raw)
    c, s = math.cos(yaw), math.sin(yaw)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    t = np.array([shift[0], shift[1], 0.0])
    for table in [*out.get("objects", []), *out.get("obstacles", [])]:
        _move_pose(table, R, t, yaw, oriented=True)
    start = out.setdefault("robot", {}).setdefault("start", {})
    p = R @ np.array([start.get("base_x", 0.0), start.get("base_y", 0.0), 0.0]) + t
    start["base_x"], start["base_y"] = float(p[0]), float(p[1])
    if "base_yaw" in start or yaw:
        start["base_yaw"] = _wrap(start.get("base_yaw", 0.0) + yaw)
    for step in out.get("steps", []):
        if "relative_to" in step:
            continue
        if step.get("action") == "goto":
            for frame in ("tcp", "base", "held"):
                if frame in step:
                    _move_pose(step[frame], R, t, yaw, oriented=False)
        elif step.get("action") == "place" and "into" not in step and "on" not in step:
            if "region" in step and yaw:
                raise ScenarioError(
                    f"step '{step.get('name', '?')}': a placement region in the world frame "
                    "cannot be turned with the scene (it is a box along the world's axes); "
                    "give it in a link of an object ('into' and 'link') to vary the scene"
                )
            if "region" in step:
                for key in ("lower", "upper"):
                    step["region"][key] = [
                        a + b for a, b in zip(step["region"][key], t, strict=False)
                    ]
            else:
                _move_pose(step, R, t, yaw, oriented=False)
    return out
