"""Scenario files (TOML): robot, objects, obstacles, steps, planner options and seed.

Everything is validated before any planning starts. Errors name the file, the field and what
would be valid; unknown objects, links or joints list the available names.

Example (see ``scenarios/drawer.toml`` for a whole task)::

    name = "drawer"
    seed = 0
    [robot]
    start = { base_x = 0.0, base_z = 1.0 }
    [[objects]]
    name = "cabinet"
    model = "drawer_cabinet"            # or: urdf = "my_model.urdf" (relative to this file)
    position = [1.2, 0.0, 0.6]
    rpy = [0.0, 0.0, 0.0]
    joints = { drawer_joint = 0.0 }
    [[steps]]
    action = "grasp"
    object = "cabinet"
    link = "handle_grasp"
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from uamkit.assets import ASSET_ROOT
from uamkit.errors import ModelError, ParameterError, ScenarioError
from uamkit.models.tree import Geometry, KinematicTree
from uamkit.models.urdf import load_urdf
from uamkit.sim.config import SimConfig
from uamkit.spatial import se3

ACTIONS = ("goto", "grasp", "release", "articulate", "place", "insert")
FREE_MODELS = ("toy", "light_bulb")  # built-in models that are free objects by default


def builtin_models() -> list[str]:
    """Names of the shipped object models."""
    return sorted(
        p.name for p in (ASSET_ROOT / "objects").iterdir() if (p / "model.urdf").is_file()
    )


@dataclass(frozen=True, eq=False)
class ObjectSpec:
    """An object of the scene: its model, world pose, joint values, and whether it is free."""

    name: str
    tree: KinematicTree
    X_W: pin.SE3
    joints: dict[str, float]
    movable: bool
    source: str  # the model's name or URDF path


@dataclass(frozen=True, eq=False)
class ObstacleSpec:
    """A static primitive."""

    name: str
    geometry: Geometry
    X_W: pin.SE3


@dataclass(frozen=True, eq=False)
class PoseTarget:
    """A world pose (position m, roll-pitch-yaw rad); orientation may be left free."""

    position: np.ndarray
    rpy: np.ndarray | None

    def se3(self) -> pin.SE3:
        """The pose (identity rotation when the orientation is free)."""
        return se3(self.position, self.rpy if self.rpy is not None else (0.0, 0.0, 0.0))


@dataclass(frozen=True, eq=False)
class StepSpec:
    """One step of the sequence; which fields matter depends on the action."""

    index: int
    name: str
    action: str
    object: str | None = None
    link: str | None = None
    joint: str | None = None
    value: float | None = None
    target: PoseTarget | None = (
        None  # goto: tcp, base or held-object frame; place: the object's pose
    )
    frame: str = "tcp"  # goto: "tcp", "base" or "held" (with ``link``: a frame of the held object)
    relative_to: tuple[str, str] | None = None  # goto: the target is given in (object, link)
    into: str | None = None  # place / insert: the receiving object
    into_link: str | None = None  # place: the receiving object's link the pose is given in
    depth: float = 0.0  # insert: how far past the receptacle opening (m)
    offset: float = 0.0  # insert: start this far before the opening (m)
    retreat: float = 0.06  # release: back off along the TCP axis (m)
    # the planner options of this step: the scenario's [planner], with the step's own
    # ``planner = { ... }`` keys over them
    planner: PlannerSpec | None = None


@dataclass(frozen=True)
class PlannerSpec:
    """Planner options a scenario may set."""

    waypoints: int = 30
    safety_distance_m: float = 0.02
    restarts: int = 3
    # no generator needs more gimbal twist than this to hold the platform up (0: no limit)
    max_generator_twist_rad: float = 0.0
    # the body tilts at most this far from upright at a waypoint (0: no limit)
    max_tilt_rad: float = 0.0
    # no generator needs a tilting angle beyond this to hold the platform up (0: no limit)
    max_generator_tilting_rad: float = 0.0


@dataclass(frozen=True, eq=False)
class Scenario:
    """A validated scenario."""

    name: str
    path: Path | None
    seed: int
    robot_params: Path | None
    start: dict[str, float]
    objects: tuple[ObjectSpec, ...]
    obstacles: tuple[ObstacleSpec, ...]
    steps: tuple[StepSpec, ...]
    planner: PlannerSpec = field(default_factory=PlannerSpec)
    description: str = ""
    sim: SimConfig = field(default_factory=SimConfig)  # the closed loop's settings ([sim])

    def object(self, name: str) -> ObjectSpec:
        """The object called ``name``."""
        for o in self.objects:
            if o.name == name:
                return o
        raise ScenarioError(
            f"unknown object '{name}'; objects are: {', '.join(o.name for o in self.objects)}"
        )


# --- parsing helpers ----------------------------------------------------------------------


class _Ctx:
    def __init__(self, source: str):
        self.source = source

    def fail(self, where: str, message: str) -> ScenarioError:
        return ScenarioError(f"{self.source}: {where}: {message}")

    def table(self, value: Any, where: str) -> dict[str, Any]:
        if not isinstance(value, dict):
            raise self.fail(where, f"expected a table, got {type(value).__name__} {value!r}")
        return value

    def keys(
        self,
        table: dict[str, Any],
        where: str,
        allowed: set[str],
        required: frozenset[str] | set[str] = frozenset(),
    ) -> None:
        unknown = sorted(set(table) - allowed)
        if unknown:
            raise self.fail(
                f"{where}.{unknown[0]}",
                f"unknown key; valid keys are: {', '.join(sorted(allowed))}",
            )
        missing = sorted(required - set(table))
        if missing:
            raise self.fail(where, f"missing '{missing[0]}'")

    def number(self, value: Any, where: str) -> float:
        if (
            isinstance(value, bool)
            or not isinstance(value, int | float)
            or not math.isfinite(value)
        ):
            raise self.fail(where, f"expected a number, got {value!r}")
        return float(value)

    def integer(self, value: Any, where: str, low: int | None = None) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(where, f"expected an integer, got {value!r}")
        if low is not None and value < low:
            raise self.fail(where, f"expected an integer >= {low}, got {value}")
        return value

    def string(self, value: Any, where: str) -> str:
        if not isinstance(value, str) or not value:
            raise self.fail(where, f"expected a non-empty string, got {value!r}")
        return value

    def vector(self, value: Any, where: str, n: int = 3) -> np.ndarray:
        if not isinstance(value, list) or len(value) != n:
            raise self.fail(where, f"expected a list of {n} numbers, got {value!r}")
        return np.array([self.number(v, f"{where}[{i}]") for i, v in enumerate(value)])

    def values(self, value: Any, where: str) -> dict[str, float]:
        t = self.table(value, where)
        return {k: self.number(v, f"{where}.{k}") for k, v in t.items()}


def _object(ctx: _Ctx, raw: Any, k: int, base: Path | None) -> ObjectSpec:
    where = f"objects[{k}]"
    t = ctx.table(raw, where)
    ctx.keys(
        t,
        where,
        {"name", "model", "urdf", "position", "rpy", "joints", "movable"},
        {"name", "position"},
    )
    name = ctx.string(t["name"], f"{where}.name")
    if not name.isidentifier():
        raise ctx.fail(f"{where}.name", f"'{name}' must be letters, digits and underscores")
    if ("model" in t) == ("urdf" in t):
        raise ctx.fail(where, "give exactly one of 'model' (a built-in model) or 'urdf' (a file)")
    if "model" in t:
        model = ctx.string(t["model"], f"{where}.model")
        if model not in builtin_models():
            raise ctx.fail(
                f"{where}.model",
                f"unknown model '{model}'; built-in models are: {', '.join(builtin_models())}",
            )
        path = ASSET_ROOT / "objects" / model / "model.urdf"
        source = model
    else:
        rel = Path(ctx.string(t["urdf"], f"{where}.urdf"))
        path = rel if rel.is_absolute() or base is None else base / rel
        if not path.is_file():
            raise ctx.fail(f"{where}.urdf", f"file not found: {path}")
        source = str(path)
    try:
        tree = load_urdf(path)
    except ModelError as exc:
        raise ctx.fail(f"{where}.urdf", str(exc)) from None
    X_W = se3(
        ctx.vector(t["position"], f"{where}.position"),
        ctx.vector(t.get("rpy", [0, 0, 0]), f"{where}.rpy"),
    )
    joints = ctx.values(t.get("joints", {}), f"{where}.joints")
    moving = {j.name: j for j in tree.moving_joints}
    for jn, v in joints.items():
        if jn not in moving:
            raise ctx.fail(
                f"{where}.joints.{jn}",
                f"unknown joint '{jn}'; joints of '{name}' are: {', '.join(moving) or '(none)'}",
            )
        j = moving[jn]
        if j.type != "continuous" and not j.lower - 1e-9 <= v <= j.upper + 1e-9:
            raise ctx.fail(
                f"{where}.joints.{jn}", f"{v} is outside the joint's limits [{j.lower}, {j.upper}]"
            )
    movable_default = source in FREE_MODELS
    movable = t.get("movable", movable_default)
    if not isinstance(movable, bool):
        raise ctx.fail(f"{where}.movable", f"expected true or false, got {movable!r}")
    return ObjectSpec(name, tree, X_W, joints, movable, source)


def _obstacle(ctx: _Ctx, raw: Any, k: int) -> ObstacleSpec:
    where = f"obstacles[{k}]"
    t = ctx.table(raw, where)
    ctx.keys(
        t,
        where,
        {"name", "box", "sphere", "cylinder", "position", "rpy", "color"},
        {"name", "position"},
    )
    shapes = [s for s in ("box", "sphere", "cylinder") if s in t]
    if len(shapes) != 1:
        raise ctx.fail(
            where,
            "give exactly one shape: box = [x, y, z], sphere = radius or cylinder = [radius, length]",
        )
    kind = shapes[0]
    if kind == "box":
        size = tuple(ctx.vector(t["box"], f"{where}.box"))
    elif kind == "sphere":
        size = (ctx.number(t["sphere"], f"{where}.sphere"),)
    else:
        size = tuple(ctx.vector(t["cylinder"], f"{where}.cylinder", 2))
    if min(size) <= 0:
        raise ctx.fail(f"{where}.{kind}", f"sizes must be positive, got {list(size)}")
    rgba = (
        tuple(ctx.vector(t["color"], f"{where}.color", 4))
        if "color" in t
        else (0.55, 0.55, 0.6, 1.0)
    )
    X_W = se3(
        ctx.vector(t["position"], f"{where}.position"),
        ctx.vector(t.get("rpy", [0, 0, 0]), f"{where}.rpy"),
    )
    return ObstacleSpec(
        ctx.string(t["name"], f"{where}.name"), Geometry(kind, size, rgba=rgba), X_W
    )


def _pose(ctx: _Ctx, raw: Any, where: str) -> PoseTarget:
    t = ctx.table(raw, where)
    ctx.keys(t, where, {"position", "rpy"}, {"position"})
    rpy = ctx.vector(t["rpy"], f"{where}.rpy") if "rpy" in t else None
    return PoseTarget(ctx.vector(t["position"], f"{where}.position"), rpy)


_STEP_KEYS = {
    "goto": ({"tcp", "base", "held", "relative_to"}, set()),
    "grasp": ({"object", "link"}, {"object", "link"}),
    "release": ({"retreat"}, set()),
    "articulate": ({"object", "joint", "value"}, {"object", "joint", "value"}),
    "place": ({"object", "position", "rpy", "into", "link"}, {"object", "position"}),
    "insert": (
        {"object", "into", "link", "receptacle", "depth", "offset"},
        {"object", "into", "link", "receptacle"},
    ),
}


def _sim(ctx: _Ctx, raw: Any, seed: int) -> SimConfig:
    """The ``[sim]`` table: closed-loop settings (rates, delay, noise, allocator, seed), the
    paper's values (``SimConfig``'s defaults) where a key is left out; the seed defaults to the
    scenario's."""
    t = ctx.table(raw, "sim")
    ctx.keys(t, "sim", set(SimConfig.__dataclass_fields__))
    kw: dict[str, Any] = {"seed": seed}
    for name, value in t.items():
        kind, where = str(SimConfig.__dataclass_fields__[name].type), f"sim.{name}"
        if kind == "str":
            kw[name] = ctx.string(value, where)
        elif kind == "int":
            kw[name] = ctx.integer(value, where)
        else:
            kw[name] = ctx.number(value, where)
    try:
        return SimConfig(**kw)
    except ParameterError as exc:
        raise ctx.fail(f"sim.{exc.field}", f"got {exc.value!r}, expected {exc.expected}") from None


_PLANNER_KEYS = {
    "waypoints",
    "safety_distance_m",
    "restarts",
    "max_generator_twist_rad",
    "max_tilt_rad",
    "max_generator_tilting_rad",
}


def _planner(ctx: _Ctx, raw: Any, where: str, default: PlannerSpec) -> PlannerSpec:
    """A ``[planner]`` table (or a step's ``planner``), keys not given taken from ``default``."""
    pl = ctx.table(raw, where)
    ctx.keys(pl, where, _PLANNER_KEYS)

    def number(key: str) -> float:
        return ctx.number(pl.get(key, getattr(default, key)), f"{where}.{key}")

    planner = PlannerSpec(
        waypoints=ctx.integer(pl.get("waypoints", default.waypoints), f"{where}.waypoints", 3),
        safety_distance_m=number("safety_distance_m"),
        restarts=ctx.integer(pl.get("restarts", default.restarts), f"{where}.restarts", 0),
        max_generator_twist_rad=number("max_generator_twist_rad"),
        max_tilt_rad=number("max_tilt_rad"),
        max_generator_tilting_rad=number("max_generator_tilting_rad"),
    )
    tilting = planner.max_generator_tilting_rad
    if tilting != 0.0 and not 1.58 <= tilting < 3.14:
        raise ctx.fail(
            f"{where}.max_generator_tilting_rad",
            f"must be in [1.58, 3.14) rad (0: no limit), got {tilting}",
        )
    if not 0.0 <= planner.max_tilt_rad < 3.14:
        raise ctx.fail(
            f"{where}.max_tilt_rad",
            f"must be in [0, 3.14) rad (0: no limit), got {planner.max_tilt_rad}",
        )
    if not 0.0 <= planner.max_generator_twist_rad < 1.5:
        raise ctx.fail(
            f"{where}.max_generator_twist_rad",
            f"must be in [0, 1.5) rad (0: no limit), got {planner.max_generator_twist_rad}",
        )
    if planner.safety_distance_m < 0:
        raise ctx.fail(
            f"{where}.safety_distance_m", f"must be >= 0, got {planner.safety_distance_m}"
        )
    return planner


def _step(ctx: _Ctx, raw: Any, k: int, objects: dict[str, ObjectSpec]) -> StepSpec:
    where = f"steps[{k}]"
    t = ctx.table(raw, where)
    action = t.get("action")
    if action not in ACTIONS:
        raise ctx.fail(
            f"{where}.action", f"unknown action {action!r}; actions are: {', '.join(ACTIONS)}"
        )
    allowed, required = _STEP_KEYS[action]
    ctx.keys(t, where, allowed | {"action", "name", "planner"}, required)
    name = ctx.string(t.get("name", f"{action} {k + 1}"), f"{where}.name")

    def obj_named(n: str, at: str) -> ObjectSpec:
        if n not in objects:
            raise ctx.fail(
                at, f"unknown object '{n}'; objects are: {', '.join(objects) or '(none)'}"
            )
        return objects[n]

    def obj(key: str) -> ObjectSpec:
        return obj_named(ctx.string(t[key], f"{where}.{key}"), f"{where}.{key}")

    def link_of(o: ObjectSpec, key: str) -> str:
        ln = ctx.string(t[key], f"{where}.{key}")
        if ln not in o.tree.link_names:
            raise ctx.fail(
                f"{where}.{key}",
                f"unknown link '{ln}'; links of '{o.name}' are: {', '.join(o.tree.link_names)}",
            )
        return ln

    if action == "goto":
        frames = [f for f in ("tcp", "base", "held") if f in t]
        if len(frames) != 1:
            raise ctx.fail(
                where,
                "goto needs exactly one of 'tcp', 'base' or 'held' = { position = [...], rpy = [...] }",
            )
        frame = frames[0]
        raw_target = dict(ctx.table(t[frame], f"{where}.{frame}"))
        link = None
        if frame == "held":
            if "link" not in raw_target:
                raise ctx.fail(
                    f"{where}.held", "missing 'link' (the frame of the held object to move)"
                )
            link = ctx.string(raw_target.pop("link"), f"{where}.held.link")
        rel = None
        if "relative_to" in t:
            r = ctx.table(t["relative_to"], f"{where}.relative_to")
            ctx.keys(r, f"{where}.relative_to", {"object", "link"}, {"object", "link"})
            ro = obj_named(
                ctx.string(r["object"], f"{where}.relative_to.object"),
                f"{where}.relative_to.object",
            )
            rl = ctx.string(r["link"], f"{where}.relative_to.link")
            if rl not in ro.tree.link_names:
                raise ctx.fail(
                    f"{where}.relative_to.link",
                    f"unknown link '{rl}'; links of '{ro.name}' are: {', '.join(ro.tree.link_names)}",
                )
            rel = (ro.name, rl)
        target = _pose(ctx, raw_target, f"{where}.{frame}")
        return StepSpec(k, name, action, link=link, target=target, frame=frame, relative_to=rel)
    if action == "grasp":
        o = obj("object")
        return StepSpec(k, name, action, object=o.name, link=link_of(o, "link"))
    if action == "release":
        return StepSpec(
            k, name, action, retreat=ctx.number(t.get("retreat", 0.06), f"{where}.retreat")
        )
    if action == "articulate":
        o = obj("object")
        jn = ctx.string(t["joint"], f"{where}.joint")
        moving = {j.name: j for j in o.tree.moving_joints}
        if jn not in moving:
            raise ctx.fail(
                f"{where}.joint",
                f"unknown joint '{jn}'; joints of '{o.name}' are: {', '.join(moving) or '(none)'}",
            )
        v = ctx.number(t["value"], f"{where}.value")
        j = moving[jn]
        if j.type != "continuous" and not j.lower - 1e-9 <= v <= j.upper + 1e-9:
            raise ctx.fail(
                f"{where}.value", f"{v} is outside the limits of '{jn}': [{j.lower}, {j.upper}]"
            )
        return StepSpec(k, name, action, object=o.name, joint=jn, value=v)
    if action == "place":
        o = obj("object")
        target = _pose(ctx, {key: t[key] for key in ("position", "rpy") if key in t}, where)
        into = obj("into").name if "into" in t else None
        into_link = None
        if "link" in t:
            if into is None:
                raise ctx.fail(f"{where}.link", "'link' names a link of 'into'; give 'into' too")
            into_link = link_of(objects[into], "link")
        return StepSpec(
            k, name, action, object=o.name, target=target, into=into, into_link=into_link
        )
    o = obj("object")
    into_obj = obj("into")
    return StepSpec(
        k,
        name,
        action,
        object=o.name,
        link=link_of(o, "link"),
        into=into_obj.name,
        into_link=link_of(into_obj, "receptacle"),
        depth=ctx.number(t.get("depth", 0.015), f"{where}.depth"),
        offset=ctx.number(t.get("offset", 0.0), f"{where}.offset"),
    )


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file."""
    p = Path(path)
    if not p.is_file():
        raise ScenarioError(f"scenario file not found: {p}")
    try:
        raw = tomllib.loads(p.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{p}: not valid TOML: {exc}") from None
    return parse_scenario(raw, source=str(p), base=p.parent, path=p)


def parse_scenario(
    raw: dict[str, Any],
    source: str = "<scenario>",
    base: Path | None = None,
    path: Path | None = None,
) -> Scenario:
    """Validate a scenario given as a parsed TOML table."""
    ctx = _Ctx(source)
    ctx.keys(
        raw,
        "(top level)",
        {
            "name",
            "description",
            "seed",
            "robot",
            "planner",
            "sim",
            "objects",
            "obstacles",
            "steps",
        },
        {"name", "steps"},
    )
    name = ctx.string(raw["name"], "name")
    seed = ctx.integer(raw.get("seed", 0), "seed", 0)
    robot = ctx.table(raw.get("robot", {}), "robot")
    ctx.keys(robot, "robot", {"params", "start"})
    params = None
    if "params" in robot:
        params = Path(ctx.string(robot["params"], "robot.params"))
        params = params if params.is_absolute() or base is None else base / params
        if not params.is_file():
            raise ctx.fail("robot.params", f"file not found: {params}")
    start = ctx.values(robot.get("start", {}), "robot.start")
    planner = _planner(ctx, raw.get("planner", {}), "planner", PlannerSpec())
    sim = _sim(ctx, raw.get("sim", {}), seed)
    objs_raw = raw.get("objects", [])
    if not isinstance(objs_raw, list):
        raise ctx.fail("objects", "expected an array of tables ([[objects]])")
    objects: dict[str, ObjectSpec] = {}
    for k, o in enumerate(objs_raw):
        spec = _object(ctx, o, k, base)
        if spec.name in objects:
            raise ctx.fail(f"objects[{k}].name", f"duplicate object name '{spec.name}'")
        objects[spec.name] = spec
    obs_raw = raw.get("obstacles", [])
    if not isinstance(obs_raw, list):
        raise ctx.fail("obstacles", "expected an array of tables ([[obstacles]])")
    obstacles = tuple(_obstacle(ctx, o, k) for k, o in enumerate(obs_raw))
    names = [o.name for o in obstacles]
    dup = sorted({n for n in names if names.count(n) > 1 or n in objects})
    if dup:
        raise ctx.fail(
            "obstacles", f"duplicate name '{dup[0]}' (obstacle and object names must be unique)"
        )
    steps_raw = raw["steps"]
    if not isinstance(steps_raw, list) or not steps_raw:
        raise ctx.fail("steps", "expected at least one [[steps]] table")
    steps = tuple(
        dataclasses.replace(
            _step(ctx, s, k, objects),
            planner=_planner(ctx, s["planner"], f"steps[{k}].planner", planner)
            if "planner" in s
            else planner,
        )
        for k, s in enumerate(steps_raw)
    )
    return Scenario(
        name,
        path,
        seed,
        params,
        start,
        tuple(objects.values()),
        obstacles,
        steps,
        planner,
        str(raw.get("description", "")),
        sim,
    )
