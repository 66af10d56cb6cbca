"""A ``[vary]`` table: distributions over fields of a scenario, which turn it into a family.

Keys are dotted paths into the scenario; at an array of tables (``objects``, ``obstacles``,
``steps``) the next part is an entry's name::

    [vary]
    "objects.cabinet.position" = { uniform = [[0.8, -0.2, 0.5], [1.2, 0.2, 0.7]] }
    "objects.cabinet.rpy" = { uniform = [[0, 0, -0.5], [0, 0, 0.5]] }
    "steps.open the drawer.value" = { uniform = [0.2, 0.3] }
    "robot.start.base_z" = { choice = [1.0, 1.2] }
    "planner.waypoints" = { choice = [20, 30] }

``uniform = [low, high]`` (numbers, or lists of one length for a vector field), ``normal =
[mean, std]`` (likewise), ``choice = [a, b, ...]`` (any values). A path must lead to an
existing field, or to a new key of an existing table; its value must have the field's shape.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any

import numpy as np

from uamkit.campaign.scene_edit import Raw, named
from uamkit.errors import ScenarioError

_ARRAYS = {"objects": "object", "obstacles": "obstacle", "steps": "step"}


@dataclass(frozen=True)
class Dist:
    """One field's distribution."""

    path: str
    kind: str  # "uniform" | "normal" | "choice"
    args: tuple[Any, ...]

    def draw(self, rng: np.random.Generator) -> Any:
        """A value: a number, a list of numbers, or one of the choices."""
        if self.kind == "choice":
            return copy.deepcopy(self.args[int(rng.integers(len(self.args)))])
        a, b = (np.asarray(x, dtype=float) for x in self.args)
        v = rng.uniform(a, b) if self.kind == "uniform" else rng.normal(a, b)
        return v.tolist() if np.ndim(v) else float(v)


def _parent(raw: Raw, path: str, where: str) -> tuple[dict[str, Any], str]:
    """The table holding the path's last key, and that key."""
    parts = path.split(".")
    node: Any = raw
    k = 0
    while k < len(parts) - 1:
        part = parts[k]
        if not isinstance(node, dict) or part not in node:
            raise ScenarioError(f"{where}: no field '{'.'.join(parts[: k + 1])}' in the scenario")
        node = node[part]
        if part in _ARRAYS and k == 0:
            if k + 1 >= len(parts) - 1:
                raise ScenarioError(f"{where}: name an entry and its field: '{part}.NAME.FIELD'")
            node = named(node, parts[k + 1], _ARRAYS[part], where)
            k += 1
        k += 1
    if not isinstance(node, dict):
        raise ScenarioError(f"{where}: '{'.'.join(parts[:-1])}' is not a table")
    return node, parts[-1]


def _shape(v: Any) -> tuple[int, ...] | None:
    """() for a number, (n,) for a list of n numbers, None otherwise."""
    if isinstance(v, bool):
        return None
    if isinstance(v, int | float):
        return ()
    if isinstance(v, list) and v and all(_shape(x) == () for x in v):
        return (len(v),)
    return None


def _dist(raw: Raw, path: str, spec: Any, where: str) -> Dist:
    if not isinstance(spec, dict) or len(spec) != 1:
        raise ScenarioError(
            f"{where}: expected one of {{ uniform = [low, high] }}, {{ normal = [mean, std] }} "
            f"or {{ choice = [...] }}, got {spec!r}"
        )
    ((kind, args),) = spec.items()
    if kind not in ("uniform", "normal", "choice"):
        raise ScenarioError(
            f"{where}: unknown distribution '{kind}'; use uniform, normal or choice"
        )
    if not isinstance(args, list) or (kind == "choice" and not args):
        raise ScenarioError(f"{where}.{kind}: expected a list, got {args!r}")
    table, key = _parent(raw, path, where)
    current = table.get(key)
    if kind == "choice":
        return Dist(path, kind, tuple(args))
    if len(args) != 2:
        raise ScenarioError(
            f"{where}.{kind}: expected [{'low, high' if kind == 'uniform' else 'mean, std'}], got {args!r}"
        )
    shapes = {_shape(a) for a in args}
    if len(shapes) != 1 or None in shapes:
        raise ScenarioError(
            f"{where}.{kind}: both bounds must be numbers or lists of one length, got {args!r}"
        )
    shape = shapes.pop()
    if current is not None and _shape(current) != shape:
        raise ScenarioError(
            f"{where}: '{path}' holds {current!r}; the distribution's values must have its shape"
        )
    a, b = (np.asarray(x, dtype=float) for x in args)
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise ScenarioError(f"{where}.{kind}: bounds must be finite, got {args!r}")
    if kind == "uniform" and np.any(a > b):
        raise ScenarioError(f"{where}.uniform: low must not exceed high, got {args!r}")
    if kind == "normal" and np.any(b < 0):
        raise ScenarioError(f"{where}.normal: std must be >= 0, got {args!r}")
    return Dist(path, kind, (args[0], args[1]))


def parse_vary(raw: Raw, table: Any, source: str) -> tuple[Dist, ...]:
    """The distributions of a ``[vary]`` table over scenario ``raw``; refuses a bad path or
    range with the key named."""
    if not isinstance(table, dict) or not table:
        raise ScenarioError(f"{source}: vary: expected a table of path = {{ distribution }}")
    return tuple(_dist(raw, path, spec, f'{source}: vary."{path}"') for path, spec in table.items())


def apply(
    raw: Raw, dists: tuple[Dist, ...], rng: np.random.Generator
) -> tuple[Raw, dict[str, Any]]:
    """A copy of ``raw`` with every distribution drawn; the drawn values by path (vectors
    flattened as ``path[i]``)."""
    out = copy.deepcopy(raw)
    params: dict[str, Any] = {}
    for d in dists:
        value = d.draw(rng)
        table, key = _parent(out, d.path, "vary")
        table[key] = value
        if isinstance(value, list) and _shape(value) is not None:
            params.update({f"{d.path}[{i}]": float(x) for i, x in enumerate(value)})
        elif isinstance(value, int | float) and not isinstance(value, bool):
            params[d.path] = float(value)
        else:
            params[d.path] = str(value)
    return out, params
