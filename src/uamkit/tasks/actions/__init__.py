"""One module per action; :data:`ACTIONS` maps the action names to them (each takes the
step dataclass of its action, ``uamkit.tasks.steps``)."""

from collections.abc import Callable
from typing import Any

from uamkit.tasks.actions.articulate import articulate
from uamkit.tasks.actions.base import ActionContext, PlannedSegment, StepOutcome
from uamkit.tasks.actions.goto import goto
from uamkit.tasks.actions.grasp import grasp
from uamkit.tasks.actions.insert import insert
from uamkit.tasks.actions.place import place
from uamkit.tasks.actions.release import release
from uamkit.tasks.scene import Scene

ACTIONS: dict[str, Callable[[ActionContext, Scene, Any], StepOutcome]] = {
    "goto": goto,
    "grasp": grasp,
    "release": release,
    "articulate": articulate,
    "place": place,
    "insert": insert,
}

__all__ = ["ACTIONS", "ActionContext", "PlannedSegment", "StepOutcome"]
