"""One module per action; :data:`ACTIONS` maps the action names to them (each takes the
step dataclass of its action, ``uamkit.tasks.steps``)."""

from collections.abc import Callable
from typing import Any

from uamkit.tasks.actions.articulate import articulate
from uamkit.tasks.actions.base import ActionContext, PlannedSegment, StepOutcome
from uamkit.tasks.actions.goto import goto
from uamkit.tasks.actions.grasp import grasp, grasp_ways
from uamkit.tasks.actions.insert import insert
from uamkit.tasks.actions.place import place
from uamkit.tasks.actions.release import release
from uamkit.tasks.scene import Scene
from uamkit.tasks.steps import TaskSpec

ACTIONS: dict[str, Callable[[ActionContext, Scene, Any], StepOutcome]] = {
    "goto": goto,
    "grasp": grasp,
    "release": release,
    "articulate": articulate,
    "place": place,
    "insert": insert,
}


def ways(step: Any, task: TaskSpec) -> int:
    """How many ways a step of ``task`` can be done (:attr:`ActionContext.way`): a grasp's,
    each copy of its grasp region (a block's sides) as given and turned half a turn (unless
    ``half_turn = false``); one for every other action."""
    return grasp_ways(step, task.object(step.object)) if step.action == "grasp" else 1


__all__ = ["ACTIONS", "ActionContext", "PlannedSegment", "StepOutcome", "ways"]
