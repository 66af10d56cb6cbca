"""A scenario's ``[[goals]]`` (:mod:`uamkit.tasks.goals` says what each means), read and
checked against the scenario's objects and what their models declare."""

from __future__ import annotations

from typing import Any

from uamkit.models.scene import SceneObject
from uamkit.planning.problem import PlannerOptions
from uamkit.tasks.actions import TableReader
from uamkit.tasks.goals import (
    Goal,
    GoalSet,
    Hover,
    Inside,
    Installed,
    JointAt,
    On,
    TaskPlannerOptions,
    joint_values,
)
from uamkit.typed_config import Key, Keys

GOAL_KEYS = Keys(
    "[[goals]]",
    "What should be true at the end: an object `inside` a container, `on` a surface or "
    "`installed` in a receptacle, a `joint` in a `state` or at a `value`, or where the `robot` "
    "hovers (a table of its own). The containers, surfaces, receptacles and joints are the "
    "ones the objects' sidecars declare.",
    (
        Key("object", "an object's name", "the object the goal is about"),
        Key("inside", '"object" or "object/container"', "inside this container"),
        Key("on", '"object/surface"', "on this surface"),
        Key("installed", '"object/receptacle"', "installed in this receptacle"),
        Key("joint", "a joint of `object`", "this joint, with `state` or `value`"),
        Key("state", '"open" or "closed"', "the joint's declared open or closed value"),
        Key("value", "a number (m or rad)", "the joint at this value (within its limits)"),
        Key("robot", "{ position = [x, y, z] }", "where the flying base hovers at the end (m)"),
    ),
)
HOVER_KEYS = Keys(
    "[[goals]]: robot",
    "Where the robot hovers once every other goal holds.",
    (Key("position", "[x, y, z] (m)", "the flying base's position", required=True),),
)


def _named(ctx: TableReader, objects: dict[str, SceneObject], value: Any, at: str) -> SceneObject:
    name = ctx.string(value, at)
    if name not in objects:
        raise ctx.fail(at, f"unknown object '{name}'; objects are: {', '.join(objects)}")
    return objects[name]


def _part(
    ctx: TableReader,
    objects: dict[str, SceneObject],
    value: Any,
    at: str,
    kind: str,
) -> tuple[str, str]:
    """ "object/name" (or "object" where it has one ``kind``): the object and the name,
    checked against what the object's model declares."""
    text = ctx.string(value, at)
    holder_name, _, part = text.partition("/")
    holder = _named(ctx, objects, holder_name, at)
    declared = getattr(holder.affordances, kind)
    sidecar = "declare them in the model's sidecar file (see uamkit.models.affordances)"
    if not part:
        if len(declared) != 1:
            raise ctx.fail(
                at,
                f"'{holder.name}' has {len(declared) or 'no'} {kind}"
                + (
                    f" ({', '.join(declared)}); name one: '{holder.name}/NAME'"
                    if declared
                    else f"; {sidecar}"
                ),
            )
        part = next(iter(declared))
    if part not in declared:
        raise ctx.fail(
            at,
            f"'{holder.name}' declares no {kind[:-1]} '{part}'; its {kind}: "
            f"{', '.join(declared) or f'(none: {sidecar})'}",
        )
    return holder.name, part


def _joint_goal(
    ctx: TableReader, t: dict[str, Any], where: str, obj: SceneObject, k: int
) -> JointAt:
    joint = ctx.string(t["joint"], f"{where}.joint")
    moving = {j.name: (j.lower, j.upper) for j in obj.tree.moving_joints}
    if joint not in moving:
        raise ctx.fail(
            f"{where}.joint",
            f"'{obj.name}' has no moving joint '{joint}'; its joints: {', '.join(moving) or '(none)'}",
        )
    if ("state" in t) == ("value" in t):
        raise ctx.fail(
            where, 'a joint goal takes exactly one of state = "open" | "closed" or value = a number'
        )
    closed, opened, _ = joint_values(obj, joint)
    if "state" in t:
        state = ctx.string(t["state"], f"{where}.state")
        if state not in ("open", "closed"):
            raise ctx.fail(f"{where}.state", f'expected "open" or "closed", got {state!r}')
        return JointAt(k, obj.name, joint, state, opened if state == "open" else closed)
    value = ctx.number(t["value"], f"{where}.value")
    lo, hi = moving[joint]
    if not lo - 1e-9 <= value <= hi + 1e-9:
        raise ctx.fail(f"{where}.value", f"{value} is outside the joint's limits [{lo}, {hi}]")
    return JointAt(k, obj.name, joint, "at", value)


def read_goal(ctx: TableReader, raw: Any, k: int, objects: dict[str, SceneObject]) -> Goal:
    """The ``k``-th ``[[goals]]`` table, its names checked against ``objects``."""
    where = f"goals[{k}]"
    t = ctx.table(raw, where)
    ctx.keys(t, where, GOAL_KEYS)
    if "robot" in t:
        if len(t) != 1:
            raise ctx.fail(where, "a robot goal has 'robot' only")
        r = ctx.table(t["robot"], f"{where}.robot")
        ctx.keys(r, f"{where}.robot", HOVER_KEYS)
        return Hover(k, ctx.vector(r["position"], f"{where}.robot.position"))
    if "object" not in t:
        raise ctx.fail(where, "missing 'object' (or 'robot' for where the robot hovers at the end)")
    obj = _named(ctx, objects, t["object"], f"{where}.object")
    kinds = [key for key in ("inside", "on", "installed", "joint") if key in t]
    if len(kinds) != 1:
        raise ctx.fail(
            where,
            'a goal takes exactly one of inside = "object[/container]", on = '
            '"object/surface", installed = "object/receptacle" or joint = "name" (with '
            f"state or value); got {', '.join(kinds) or 'none'}",
        )
    kind = kinds[0]
    extra = sorted(set(t) - {"object", kind} - ({"state", "value"} if kind == "joint" else set()))
    if extra:
        raise ctx.fail(f"{where}.{extra[0]}", f"does not go with '{kind}'")
    if kind == "joint":
        return _joint_goal(ctx, t, where, obj, k)
    if not obj.movable:
        raise ctx.fail(
            f"{where}.object",
            f"'{obj.name}' is fixed (movable = false); only free objects can be put somewhere",
        )
    table = {"inside": "containers", "on": "surfaces", "installed": "receptacles"}[kind]
    holder, part = _part(ctx, objects, t[kind], f"{where}.{kind}", table)
    if holder == obj.name:
        raise ctx.fail(f"{where}.{kind}", f"'{obj.name}' cannot be put into itself")
    if kind == "inside":
        return Inside(k, obj.name, holder, part)
    if kind == "on":
        return On(k, obj.name, holder, part)
    return Installed(k, obj.name, holder, part)


def read_goals(
    ctx: TableReader,
    raw: Any,
    objects: dict[str, SceneObject],
    options: TaskPlannerOptions,
    planner: PlannerOptions,
) -> GoalSet:
    """A scenario's ``[[goals]]`` (``raw``), with the task planner's and the motion
    planner's options."""
    if not isinstance(raw, list) or not raw:
        raise ctx.fail("goals", "expected at least one [[goals]] table")
    goals = tuple(read_goal(ctx, g, k, objects) for k, g in enumerate(raw))
    hovers = [g for g in goals if isinstance(g, Hover)]
    if len(hovers) > 1:
        raise ctx.fail(f"goals[{hovers[1].index}]", "the robot can hover at one place only")
    seen: dict[str, Goal] = {}
    for g in goals:
        key = f"{g.object}/{g.joint}" if isinstance(g, JointAt) else getattr(g, "object", "robot")
        if key in seen:
            raise ctx.fail(
                f"goals[{g.index}]",
                f"'{key}' has a goal already (goals[{seen[key].index}]: {seen[key]})",
            )
        seen[key] = g
    return GoalSet(goals, options, planner)


__all__ = ["GOAL_KEYS", "read_goal", "read_goals"]
