"""The exception hierarchy of uamkit: every error we raise derives from :class:`UamkitError`.

Messages name the bad value, where it came from (file, field) and what would be valid.
"""

from __future__ import annotations

import enum
import warnings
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


class Failure(enum.StrEnum):
    """Why a step did not plan: what step results, summaries, campaign records and reports
    name (each member is its text, so that it reads and serializes as one)."""

    GOAL_UNREACHABLE = "goal unreachable"  # no configuration within the limits meets the goal
    GOAL_BLOCKED = "goal blocked"  # configurations meet it, none clear of obstacles
    GOAL_BEYOND_ATTITUDE = "goal beyond attitude limits"  # one is clear, past the attitude limits
    GOAL_IN_COLLISION = "goal in collision"  # every configuration found for it collides
    START_IN_COLLISION = "start in collision"
    OUT_OF_REACH = "out of reach"  # no way of the steps before lets any goal state be reached
    STEP_PRECONDITION = "step precondition"  # the step cannot apply here (nothing held, ...)
    # the kind of constraint a failed plan leaves violated, the most telling first
    GOAL = "goal"
    COLLISION = "collision"
    CHAIN = "chain"
    LIMIT = "limit"
    STEP = "step"
    ATTITUDE = "attitude"
    PLANNING = "planning"  # none of the above


class PlanningError(UamkitError):
    """A planning problem could not be solved; carries the problem, the last result and the
    :class:`Failure` it is (what campaigns count)."""

    def __init__(
        self,
        message: str,
        problem: Any = None,
        result: Any = None,
        category: Failure = Failure.PLANNING,
    ):
        super().__init__(message)
        self.problem = problem
        self.result = result
        self.category = category


def renamed(old: str, new: str, value: Any) -> Any:
    """``value``, the object once named ``old`` and now ``new`` (dotted paths), with a
    :class:`DeprecationWarning` to the caller's caller (a module's ``__getattr__``)."""
    warnings.warn(f"{old} is now {new}; the old name goes in 0.3", DeprecationWarning, stacklevel=3)
    return value


def unknown_name(kind: str, name: str, owner: str, choices: list[str] | tuple[str, ...]) -> str:
    """Message for an unknown name, listing the valid ones."""
    listed = ", ".join(sorted(choices)) if choices else "(none)"
    return f"unknown {kind} '{name}'; {kind}s of '{owner}' are: {listed}"
