"""The exception hierarchy of uamkit: every error we raise derives from :class:`UamkitError`.

Messages name the bad value, where it came from (file, field) and what would be valid.
"""

from __future__ import annotations

from typing import Any


class UamkitError(Exception):
    """Base class of every error raised by uamkit."""


class ParameterError(UamkitError, ValueError):
    """A physical parameter is invalid (negative mass, non-positive-definite inertia, ...)."""

    def __init__(self, field: str, value: Any, expected: str, source: str | None = None):
        where = f" in {source}" if source else ""
        super().__init__(f"invalid parameter '{field}'{where}: got {value!r}, expected {expected}")
        self.field = field
        self.value = value
        self.expected = expected
        self.source = source


class ModelError(UamkitError, ValueError):
    """A kinematic model (URDF, tree, chain) is malformed or a name in it is unknown."""


class ScenarioError(UamkitError, ValueError):
    """A scenario file is malformed, or names something that does not exist."""


class PlanningError(UamkitError):
    """A planning problem could not be solved; carries the problem, the last result and a
    ``category`` of the failure (what campaigns count): ``goal unreachable`` (no configuration
    meets it), ``goal blocked`` (configurations meet it, none clear of obstacles), ``goal
    beyond attitude limits`` (one is clear, outside the attitude limits the plan keeps),
    ``goal in collision``, ``start in collision``, or the kind of constraint left violated (``goal``,
    ``collision``, ``chain``, ``limit``, ``step``, ``attitude``), else ``planning``."""

    def __init__(
        self, message: str, problem: Any = None, result: Any = None, category: str = "planning"
    ):
        super().__init__(message)
        self.problem = problem
        self.result = result
        self.category = category


def unknown_name(kind: str, name: str, owner: str, choices: list[str] | tuple[str, ...]) -> str:
    """Message for an unknown name, listing the valid ones."""
    listed = ", ".join(sorted(choices)) if choices else "(none)"
    return f"unknown {kind} '{name}'; {kind}s of '{owner}' are: {listed}"
