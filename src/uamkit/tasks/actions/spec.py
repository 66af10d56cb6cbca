"""What an action is, in one place: :class:`Action` (its name, its step type, its scenario
keys and reader, its precondition on what the gripper holds, and its planning), with the
helpers its reader and its check use. An action is one module that defines its ``ACTION`` and
one entry in :data:`uamkit.tasks.actions.REGISTRY`; the scenario parser, the sequence
checker and the planner take everything else from there.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from uamkit.errors import ScenarioError
from uamkit.models.scene import SceneObject
from uamkit.planning.problem import PlannerOptions
from uamkit.tasks.steps import RETREAT_M, PoseTarget, Step, TaskSpec
from uamkit.typed_config import Key, Keys

if TYPE_CHECKING:
    from uamkit.tasks.actions.base import ActionContext, StepOutcome
    from uamkit.tasks.scene import Scene


POSE_KEYS = Keys(
    "{ position, rpy }",
    "A pose (a goto's `tcp`, `base` or `held`; a placement's own keys): a position and, where "
    "given, an orientation; in the world, or in the frame a step names (`relative_to`, `into`).",
    (
        Key("position", "[x, y, z] (m)", "where the frame's origin goes", required=True),
        Key(
            "rpy",
            "[roll, pitch, yaw] (rad)",
            "its orientation (fixed-axis roll, pitch, yaw)",
            "any orientation",
        ),
    ),
)
RETREAT_KEY = Key(
    "retreat",
    "a number >= 0 (m)",
    "after letting go, the TCP backs off at least this far (straight back along its approach; "
    "up or sideways where that is blocked)",
    str(RETREAT_M),
)


class TableReader:
    """Reads a parsed TOML document, naming the file and the key path of anything wrong."""

    def __init__(self, source: str):
        self.source = source

    def fail(self, where: str, message: str) -> ScenarioError:
        return ScenarioError(f"{self.source}: {where}: {message}")

    def table(self, value: Any, where: str) -> dict[str, Any]:
        if not isinstance(value, dict):
            raise self.fail(where, f"expected a table, got {type(value).__name__} {value!r}")
        return value

    def keys(self, table: dict[str, Any], where: str, spec: Keys) -> None:
        """Refuse a key ``spec`` does not list and a key it requires that is missing."""
        problem = spec.problem(table)
        if problem is not None:
            key, message = problem
            raise self.fail(f"{where}.{key}" if key else where, message)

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

    def boolean(self, value: Any, where: str) -> bool:
        if not isinstance(value, bool):
            raise self.fail(where, f"expected true or false, got {value!r}")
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

    def pose(self, raw: Any, where: str) -> PoseTarget:
        """A ``{ position = [...], rpy = [...] }`` table (rpy optional)."""
        t = self.table(raw, where)
        self.keys(t, where, POSE_KEYS)
        rpy = self.vector(t["rpy"], f"{where}.rpy") if "rpy" in t else None
        return PoseTarget(self.vector(t["position"], f"{where}.position"), rpy)


class StepReader:
    """One ``[[steps]]`` table (``t``, the ``k``-th) as its action's reader sees it: the
    scenario's ``objects`` by name, their links, numbers, the retreat."""

    def __init__(
        self, ctx: TableReader, objects: dict[str, SceneObject], k: int, t: dict[str, Any]
    ):
        self.ctx, self.objects, self.k, self.t = ctx, objects, k, t
        self.where = f"steps[{k}]"

    def object_named(self, n: str, at: str) -> SceneObject:
        if n not in self.objects:
            raise self.ctx.fail(
                at, f"unknown object '{n}'; objects are: {', '.join(self.objects) or '(none)'}"
            )
        return self.objects[n]

    def object(self, key: str) -> SceneObject:
        at = f"{self.where}.{key}"
        return self.object_named(self.ctx.string(self.t[key], at), at)

    def link_of(self, o: SceneObject, value: Any, at: str) -> str:
        ln = self.ctx.string(value, at)
        if ln not in o.tree.link_names:
            raise self.ctx.fail(
                at, f"unknown link '{ln}'; links of '{o.name}' are: {', '.join(o.tree.link_names)}"
            )
        return ln

    def link(self, o: SceneObject, key: str) -> str:
        return self.link_of(o, self.t[key], f"{self.where}.{key}")

    def number(self, key: str, default: float) -> float:
        return self.ctx.number(self.t.get(key, default), f"{self.where}.{key}")

    def retreat(self) -> float:
        r = self.number("retreat", RETREAT_M)
        if r < 0:
            raise self.ctx.fail(f"{self.where}.retreat", f"must be >= 0 m, got {r}")
        return r


@dataclass
class Holding:
    """What the gripper holds as the sequence goes (checked before planning): an object's
    name, and whether it is articulated (held by a handle) rather than carried."""

    name: str | None = None
    articulated: bool = False


@dataclass(frozen=True)
class Action:
    """One action: its ``name`` (the scenario's ``action = "..."``), its step type, its
    scenario keys (beyond ``action``, ``name`` and ``planner``; each documented) and those of
    the tables they take (``tables``), its
    ``read``er (a step table into its step), its ``check`` (refuse a step that cannot follow
    what is held, and update the holding) and its ``plan`` (the step's motions from a scene)."""

    name: str
    step: type[Step]
    keys: Keys
    read: Callable[[StepReader, int, str, PlannerOptions], Step]
    check: Callable[[Holding, TaskSpec, Any, str], None]
    plan: Callable[[ActionContext, Scene, Any], StepOutcome]
    tables: tuple[Keys, ...] = ()  # the keys of the tables its keys take (a region's)


__all__ = ["POSE_KEYS", "RETREAT_KEY", "Action", "Holding", "StepReader", "TableReader"]
