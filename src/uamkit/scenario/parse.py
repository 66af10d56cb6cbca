"""Scenario files (TOML): robot, objects, obstacles, steps, planner options, closed-loop
settings and seed.

Everything is validated before any planning starts. Errors name the file, the field and what
would be valid; unknown objects, links or joints list the available names. A scenario is a
task (``uamkit.tasks.steps.TaskSpec``: what the planner needs) and the closed loop's settings
(``uamkit.sim.config.SimConfig``, its ``[sim]`` table): the two meet only here and in the plan.

Example (see ``uamkit/assets/scenarios/drawer.toml`` for a whole task)::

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
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

from uamkit.assets import ASSET_ROOT
from uamkit.errors import ModelError, ParameterError, ScenarioError
from uamkit.models.affordances import load_object
from uamkit.models.scene import Obstacle, SceneObject, SceneSpec
from uamkit.models.tree import Geometry
from uamkit.planning.problem import PlannerOptions
from uamkit.scenario.goals import read_goals
from uamkit.sim.config import SimConfig
from uamkit.sim.disturbances import PRESETS, Faults, Interaction, Mismatch, Wind
from uamkit.spatial import se3
from uamkit.tasks.actions import REGISTRY, StepReader, TableReader
from uamkit.tasks.goals import TaskPlannerOptions
from uamkit.tasks.steps import (
    Step,
    TaskSpec,
)
from uamkit.typed_config import Key, Keys, from_table, read_setting, setting_keys

T = TypeVar("T")
FREE_MODELS = ("toy", "light_bulb")  # built-in models that are free objects by default
SCENARIO_ROOT = ASSET_ROOT / "scenarios"


def builtin_models() -> list[str]:
    """Names of the shipped object models."""
    return sorted(
        p.name for p in (ASSET_ROOT / "objects").iterdir() if (p / "model.urdf").is_file()
    )


def shipped_scenarios() -> list[str]:
    """Names of the scenarios shipped with the package (the paper's tasks)."""
    return sorted(p.stem for p in SCENARIO_ROOT.glob("*.toml"))


def scenario_path(name_or_path: str | Path) -> Path:
    """A scenario file: a path to one, or the name of a shipped scenario (``drawer``)."""
    p = Path(name_or_path)
    if p.is_file():
        return p
    if p.suffix == "" and len(p.parts) == 1 and (SCENARIO_ROOT / f"{p}.toml").is_file():
        return SCENARIO_ROOT / f"{p}.toml"
    raise ScenarioError(
        f"scenario file not found: {p} (give a path, or one of the shipped scenarios: "
        f"{', '.join(shipped_scenarios())})"
    )


@dataclass(frozen=True, eq=False)
class Scenario:
    """A validated scenario: the task and the closed loop's settings."""

    task: TaskSpec
    sim: SimConfig = field(default_factory=SimConfig)
    description: str = ""
    path: Path | None = None

    @property
    def name(self) -> str:
        """The scenario's name."""
        return self.task.name

    @property
    def steps(self) -> tuple[Step, ...]:
        """The task's steps."""
        return self.task.steps

    @property
    def objects(self) -> tuple[SceneObject, ...]:
        """The task's objects."""
        return self.task.objects

    @property
    def seed(self) -> int:
        """The task's seed (planning; the simulation's noise seed defaults to it)."""
        return self.task.seed

    @property
    def world(self) -> SceneSpec:
        """What the simulator builds besides the robot."""
        return self.task.world

    def object(self, name: str) -> SceneObject:
        """The object called ``name``."""
        return self.task.object(name)


# --- the keys of each table (the file reference is made from them) ------------------------

TOP_KEYS = Keys(
    "(top level)",
    "A scenario file's top level: its name and seed, and its tables. Give either `[[steps]]` "
    "(what to do, step by step) or `[[goals]]` (what should be true at the end; the task "
    "planner finds the steps).",
    (
        Key("name", "a string", "the scenario's name (results and reports use it)", required=True),
        Key("description", "a string", "one line on what the task is", '""'),
        Key("seed", "an integer >= 0", "planning's seed; the simulation's noise seed too", "0"),
        Key("robot", "a table", "the platform and where it starts (`[robot]`)", "Table I's"),
        Key("planner", "a table", "settings of every step's planning (`[planner]`)", "defaults"),
        Key("sim", "a table", "the closed loop's settings (`[sim]`)", 'preset "paper"'),
        Key("objects", "an array of tables", "the objects (`[[objects]]`)", "none"),
        Key("obstacles", "an array of tables", "fixed shapes (`[[obstacles]]`)", "none"),
        Key("steps", "an array of tables", "the steps, in order (`[[steps]]`)"),
        Key("goals", "an array of tables", "what should be true at the end (`[[goals]]`)"),
        Key("task_planner", "a table", "the task planner's settings, with `[[goals]]`", "defaults"),
        Key(
            "vary",
            "a table",
            "a campaign's distributions over this scenario's fields (read by `uamkit campaign`)",
            "none",
        ),
    ),
)
ROBOT_KEYS = Keys(
    "[robot]",
    "The platform and its start.",
    (
        Key(
            "params",
            "a file path",
            "a platform parameter file (TOML, relative to the scenario) instead of Table I's",
            "Table I's platform",
        ),
        Key(
            "start",
            "a table { joint = value }",
            "the planning joints' start values (`base_x`, `base_z`, `arm_joint_1`, ...)",
            "0 for each joint not given",
        ),
    ),
)
_POSE = (
    Key("position", "[x, y, z] (m)", "where its frame's origin is, in the world", required=True),
    Key(
        "rpy",
        "[roll, pitch, yaw] (rad)",
        "its orientation (fixed-axis roll, pitch, yaw)",
        "[0, 0, 0]",
    ),
)
OBJECT_KEYS = Keys(
    "[[objects]]",
    "An object: a shipped model or a URDF (with its sidecar `<stem>.uamkit.toml` of grasps, "
    "surfaces, joints, containers and receptacles, where there is one), where it stands, its "
    "joints' values.",
    (
        Key(
            "name",
            "letters, digits, underscores",
            "the object's name in steps and goals",
            required=True,
        ),
        Key(
            "model", "a shipped model's name", "one of the shipped objects (one of `model`, `urdf`)"
        ),
        Key("urdf", "a file path", "a URDF, relative to the scenario (one of `model`, `urdf`)"),
        *_POSE,
        Key(
            "joints",
            "a table { joint = value }",
            "its joints' values (within their limits)",
            "all 0",
        ),
        Key(
            "movable",
            "true or false",
            "a free object the gripper can carry (false: fixed to the world)",
            "true for the toy and the bulb, else false",
        ),
    ),
)
OBSTACLE_KEYS = Keys(
    "[[obstacles]]",
    "A fixed shape the planner keeps clear of and the simulator collides with (exactly one of "
    "`box`, `sphere`, `cylinder`).",
    (
        Key("name", "a string", "its name (unique among objects and obstacles)", required=True),
        Key("box", "[x, y, z] (m)", "a box of these full sizes"),
        Key("sphere", "a number (m)", "a sphere of this radius"),
        Key("cylinder", "[radius, length] (m)", "a cylinder along its z axis"),
        *_POSE,
        Key("color", "[r, g, b, a] in [0, 1]", "how it is drawn", "[0.55, 0.55, 0.6, 1]"),
    ),
)
SIM_KEYS = Keys(
    "[sim]",
    "The closed loop's settings over a disturbance `preset`; each disturbance table over the "
    "preset's.",
    (
        Key("preset", ", ".join(PRESETS), "the world it is flown in", '"paper"'),
        Key(
            "interaction",
            "a table",
            "the generators' jets on each other and the frame (`[sim.interaction]`)",
            "preset's",
        ),
        Key("mismatch", "a table", "model error (`[sim.mismatch]`)", "preset's"),
        Key("wind", "a table", "wind and turbulence (`[sim.wind]`)", "preset's"),
        Key("faults", "a table", "rotor faults (`[sim.faults]`)", "preset's"),
    ),
    settings=SimConfig,
)
STEP_KEYS = Keys(
    "[[steps]]",
    "Every step: its action and, optionally, a name and its own planner settings; the "
    "action's own keys follow below.",
    (
        Key("action", ", ".join(f"`{a}`" for a in REGISTRY), "what the step does", required=True),
        Key("name", "a string", "the step's name in messages, plans and reports", '"ACTION K"'),
        Key(
            "planner",
            "a table",
            "this step's `[planner]` settings over the scenario's",
            "the scenario's",
        ),
    ),
)


# --- parsing helpers ----------------------------------------------------------------------


_Ctx = TableReader  # the parser's name for it


def _object(ctx: _Ctx, raw: Any, k: int, base: Path | None) -> SceneObject:
    where = f"objects[{k}]"
    t = ctx.table(raw, where)
    ctx.keys(t, where, OBJECT_KEYS)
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
        tree, affordances, notes = load_object(path)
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
    movable = ctx.boolean(t.get("movable", source in FREE_MODELS), f"{where}.movable")
    return SceneObject(name, tree, X_W, joints, movable, source, affordances, notes)


def _obstacle(ctx: _Ctx, raw: Any, k: int) -> Obstacle:
    where = f"obstacles[{k}]"
    t = ctx.table(raw, where)
    ctx.keys(t, where, OBSTACLE_KEYS)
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
    return Obstacle(ctx.string(t["name"], f"{where}.name"), Geometry(kind, size, rgba=rgba), X_W)


_SIM_TABLES = {"interaction": Interaction, "mismatch": Mismatch, "wind": Wind, "faults": Faults}


def _sim(ctx: _Ctx, raw: Any, seed: int) -> SimConfig:
    """The ``[sim]`` table: closed-loop settings (rates, delay, noise, allocator, seed) over the
    named world ``preset`` (default ``paper``: Table I's noise and delay, downwash on), and the
    disturbance tables ``[sim.interaction]``, ``[sim.mismatch]``, ``[sim.wind]`` and
    ``[sim.faults]``, each over the preset's; the seed defaults to the scenario's."""
    t = ctx.table(raw, "sim")
    keys = setting_keys(SimConfig)
    ctx.keys(t, "sim", SIM_KEYS)
    preset = ctx.string(t.get("preset", "paper"), "sim.preset")
    if preset not in PRESETS:
        raise ctx.fail("sim.preset", f"got {preset!r}, expected one of {', '.join(PRESETS)}")
    base = SimConfig.preset(preset)
    kw: dict[str, Any] = {"seed": seed}
    try:
        for name, value in t.items():
            where = f"sim.{name}"
            if name == "preset":
                continue
            if name in _SIM_TABLES:
                table = ctx.table(value, where)
                current = dataclasses.asdict(getattr(base, name))
                kw[name] = from_table(_SIM_TABLES[name], {**current, **table}, where)
                continue
            kw[keys[name]] = read_setting(SimConfig, name, value, where)
        return dataclasses.replace(base, **kw)
    except ParameterError as exc:
        field_name = exc.field if exc.field.startswith("sim.") else f"sim.{exc.field}"
        raise ctx.fail(field_name, f"got {exc.value!r}, expected {exc.expected}") from None


def _settings(ctx: _Ctx, raw: Any, where: str, default: T) -> T:
    """A table of the settings of ``default``'s class (:mod:`uamkit.typed_config`), keys not
    given taken from ``default``, each checked as its setting defines."""
    cls = type(default)
    t = ctx.table(raw, where)
    keys = setting_keys(cls)
    ctx.keys(t, where, Keys(where, "", (), settings=cls, listed=False))
    kw: dict[str, Any] = {}
    for key, value in t.items():
        at = f"{where}.{key}"
        try:
            kw[keys[key]] = read_setting(cls, key, value, at)
        except ParameterError as exc:
            raise ctx.fail(at, f"must be {exc.expected}, got {value!r}") from None
    return dataclasses.replace(default, **kw)  # type: ignore[type-var]


def _planner(ctx: _Ctx, raw: Any, where: str, default: PlannerOptions) -> PlannerOptions:
    """A ``[planner]`` table (or a step's ``planner``), keys not given taken from ``default``:
    every setting of :class:`~uamkit.planning.problem.PlannerOptions` (0 turns a limit off)."""
    return _settings(ctx, raw, where, default)


def _task_planner(ctx: _Ctx, raw: Any) -> TaskPlannerOptions:
    """The ``[task_planner]`` table: every setting of :class:`~uamkit.tasks.goals.
    TaskPlannerOptions`."""
    return _settings(ctx, raw, "task_planner", TaskPlannerOptions())


def _step(
    ctx: _Ctx, raw: Any, k: int, objects: dict[str, SceneObject], planner: PlannerOptions
) -> Step:
    where = f"steps[{k}]"
    t = ctx.table(raw, where)
    action = t.get("action")
    if action not in REGISTRY:
        raise ctx.fail(
            f"{where}.action", f"unknown action {action!r}; actions are: {', '.join(REGISTRY)}"
        )
    spec = REGISTRY[action]
    ctx.keys(t, where, STEP_KEYS + spec.keys)
    name = ctx.string(t.get("name", f"{action} {k + 1}"), f"{where}.name")
    if "planner" in t:
        planner = _planner(ctx, t["planner"], f"{where}.planner", planner)
    return spec.read(StepReader(ctx, objects, k, t), k, name, planner)


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file (a path, or a shipped scenario's name)."""
    p = scenario_path(path)
    try:
        raw = tomllib.loads(p.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{p}: not valid TOML: {exc}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{p}: cannot be read: {exc}") from None
    return parse_scenario(raw, source=str(p), base=p.parent, path=p)


def _robot(
    ctx: _Ctx, raw: dict[str, Any], base: Path | None
) -> tuple[Path | None, dict[str, float]]:
    robot = ctx.table(raw.get("robot", {}), "robot")
    ctx.keys(robot, "robot", ROBOT_KEYS)
    params = None
    if "params" in robot:
        params = Path(ctx.string(robot["params"], "robot.params"))
        params = params if params.is_absolute() or base is None else base / params
        if not params.is_file():
            raise ctx.fail("robot.params", f"file not found: {params}")
    return params, ctx.values(robot.get("start", {}), "robot.start")


def _array(ctx: _Ctx, raw: dict[str, Any], key: str) -> list[Any]:
    value = raw.get(key, [])
    if not isinstance(value, list):
        raise ctx.fail(key, f"expected an array of tables ([[{key}]])")
    return value


def _world(
    ctx: _Ctx, raw: dict[str, Any], base: Path | None
) -> tuple[dict[str, SceneObject], tuple[Obstacle, ...]]:
    objects: dict[str, SceneObject] = {}
    for k, o in enumerate(_array(ctx, raw, "objects")):
        spec = _object(ctx, o, k, base)
        if spec.name in objects:
            raise ctx.fail(f"objects[{k}].name", f"duplicate object name '{spec.name}'")
        objects[spec.name] = spec
    obstacles = tuple(_obstacle(ctx, o, k) for k, o in enumerate(_array(ctx, raw, "obstacles")))
    names = [o.name for o in obstacles]
    dup = sorted({n for n in names if names.count(n) > 1 or n in objects})
    if dup:
        raise ctx.fail(
            "obstacles", f"duplicate name '{dup[0]}' (obstacle and object names must be unique)"
        )
    return objects, obstacles


def parse_scenario(
    raw: dict[str, Any],
    source: str = "<scenario>",
    base: Path | None = None,
    path: Path | None = None,
) -> Scenario:
    """Validate a scenario given as a parsed TOML table."""
    ctx = _Ctx(source)
    ctx.table(raw, "(top level)")
    ctx.keys(raw, "(top level)", TOP_KEYS)
    if ("steps" in raw) == ("goals" in raw):
        raise ctx.fail(
            "(top level)",
            "give either [[steps]] (what to do, step by step) or [[goals]] (what should be true "
            "at the end, for the task planner to find the steps), not "
            + ("both" if "steps" in raw else "neither"),
        )
    if "task_planner" in raw and "goals" not in raw:
        raise ctx.fail("task_planner", "goes with [[goals]] (the task planner finds the steps)")
    name = ctx.string(raw["name"], "name")
    seed = ctx.integer(raw.get("seed", 0), "seed", 0)
    params, start = _robot(ctx, raw, base)
    planner = _planner(ctx, raw.get("planner", {}), "planner", PlannerOptions())
    sim = _sim(ctx, raw.get("sim", {}), seed)
    objects, obstacles = _world(ctx, raw, base)
    goals = None
    steps: tuple[Step, ...] = ()
    if "goals" in raw:
        options = _task_planner(ctx, raw.get("task_planner", {}))
        goals = read_goals(ctx, raw["goals"], objects, options, planner)
    else:
        steps_raw = raw["steps"]
        if not isinstance(steps_raw, list) or not steps_raw:
            raise ctx.fail("steps", "expected at least one [[steps]] table")
        steps = tuple(_step(ctx, s, k, objects, planner) for k, s in enumerate(steps_raw))
    description = raw.get("description", "")
    if not isinstance(description, str):
        raise ctx.fail("description", f"expected a string, got {description!r}")
    task = TaskSpec(
        name,
        tuple(objects.values()),
        obstacles,
        steps,
        start,
        params,
        seed,
        str(path.resolve()) if path else "",  # so that a saved plan finds it from anywhere
        goals,
    )
    return Scenario(task, sim, description, path)
