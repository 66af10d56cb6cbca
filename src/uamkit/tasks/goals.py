"""Goal-level tasks: what should be true at the end, not the steps that make it so.

A scenario gives ``[[goals]]`` instead of ``[[steps]]``; the task planner
(:mod:`uamkit.tasks.task_planner`) finds the steps. Each goal is one of::

    [[goals]]                                  # an object inside a container of another
    object = "toy"
    inside = "cabinet"                         # or "cabinet/drawer": a container by name

    [[goals]]                                  # an object on a surface of another
    object = "toy"
    on = "table/top"

    [[goals]]                                  # a joint closed, open or at a value
    object = "cabinet"
    joint = "drawer_joint"
    state = "closed"                           # or "open"; or value = 0.15 (m or rad)

    [[goals]]                                  # a plug of an object fed into a receptacle
    object = "bulb"
    installed = "socket/receptacle"

    [[goals]]                                  # where the robot hovers at the end (optional)
    robot = { position = [2.0, 0.0, 1.1] }     # the body frame's origin, in the world

What the words mean comes from the objects' models (:mod:`uamkit.models.affordances`): a
container's surfaces and the joint that gives access to them, a surface's extent, a joint's
handle and its open and closed values (the joint's limits unless the model says otherwise),
a receptacle's kind and the plugs that fit it. A ``[task_planner]`` table sets
:class:`TaskPlannerOptions`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from uamkit.models.scene import SceneObject
from uamkit.planning.problem import PlannerOptions
from uamkit.tasks.actions import TableReader
from uamkit.typed_config import check_settings, setting

GOAL_KEYS = frozenset({"object", "inside", "on", "installed", "joint", "state", "value", "robot"})


@dataclass(frozen=True)
class Inside:
    """``object`` rests on one of the surfaces of ``holder``'s container ``container``."""

    index: int
    object: str
    holder: str
    container: str

    def __str__(self) -> str:
        return f"{self.object} inside {self.holder}/{self.container}"


@dataclass(frozen=True)
class On:
    """``object`` rests on ``holder``'s surface ``surface``."""

    index: int
    object: str
    holder: str
    surface: str

    def __str__(self) -> str:
        return f"{self.object} on {self.holder}/{self.surface}"


@dataclass(frozen=True)
class Installed:
    """A plug of ``object`` fed into ``holder``'s receptacle ``receptacle``."""

    index: int
    object: str
    holder: str
    receptacle: str

    def __str__(self) -> str:
        return f"{self.object} installed in {self.holder}/{self.receptacle}"


@dataclass(frozen=True)
class JointAt:
    """``object``'s ``joint`` at ``value`` (its ``state``: "open", "closed" or "at")."""

    index: int
    object: str
    joint: str
    state: str
    value: float

    def __str__(self) -> str:
        what = self.state if self.state != "at" else f"at {self.value:g}"
        return f"{self.object}/{self.joint} {what}"


@dataclass(frozen=True, eq=False)
class Hover:
    """The robot's body at ``position`` (world) when everything else is done."""

    index: int
    position: np.ndarray

    def __str__(self) -> str:
        return f"the robot hovering at {np.round(self.position, 3).tolist()}"


Goal = Inside | On | Installed | JointAt | Hover


@dataclass(frozen=True)
class TaskPlannerOptions:
    """How the task planner searches (a scenario's ``[task_planner]`` table)."""

    rounds: int = setting(
        5, "motion feedback rounds: symbolic plans tried before the goals are given up", low=1
    )
    search: str = setting(
        "optimal",
        "Fast Downward's search: the fewest steps (optimal, A* with LM-cut) or the first "
        "plan found (satisficing)",
        choices=("optimal", "satisficing"),
    )

    def __post_init__(self) -> None:
        check_settings(self)


@dataclass(frozen=True, eq=False)
class GoalSet:
    """A goal-level task's goals and the task planner's options."""

    goals: tuple[Goal, ...]
    options: TaskPlannerOptions = field(default_factory=TaskPlannerOptions)
    planner: PlannerOptions = field(default_factory=PlannerOptions)  # every step's

    @property
    def hover(self) -> Hover | None:
        """The final hover, if one is asked."""
        return next((g for g in self.goals if isinstance(g, Hover)), None)


def joint_values(obj: SceneObject, joint: str) -> tuple[float, float, float]:
    """``obj``'s ``joint``'s closed, open and access values: the model's where it declares
    them (:class:`uamkit.models.affordances.Articulation`), else closed at the limit nearer
    zero, open at the other, access at open."""
    j = {m.name: m for m in obj.tree.moving_joints}[joint]
    a = obj.affordances.joints.get(joint)
    near, far = (j.lower, j.upper) if abs(j.lower) <= abs(j.upper) else (j.upper, j.lower)
    closed = near if a is None or a.closed is None else a.closed
    opened = far if a is None or a.open is None else a.open
    access = opened if a is None or a.access is None else a.access
    return closed, opened, access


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
    ctx.keys(t, where, set(GOAL_KEYS))
    if "robot" in t:
        if len(t) != 1:
            raise ctx.fail(where, "a robot goal has 'robot' only")
        r = ctx.table(t["robot"], f"{where}.robot")
        ctx.keys(r, f"{where}.robot", {"position"}, {"position"})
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


__all__ = [
    "Goal",
    "GoalSet",
    "Hover",
    "Inside",
    "Installed",
    "JointAt",
    "On",
    "TaskPlannerOptions",
    "joint_values",
    "read_goal",
    "read_goals",
]
