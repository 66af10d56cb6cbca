"""One module per action, each defining its ``ACTION`` (:class:`~uamkit.tasks.actions.spec.
Action`: its step type, scenario keys and reader, precondition and planning); :data:`REGISTRY`
lists them, and is all the scenario parser, the sequence checker and the planner know of the
actions. Adding one is a new module (its step type, reader, check and planning in one
``Action``) and one :func:`register` (here for the shipped ones; anywhere for one's own)."""

from collections.abc import Callable
from typing import Any

from uamkit.errors import ScenarioError
from uamkit.tasks.actions import articulate, goto, grasp, insert, place, release
from uamkit.tasks.actions.base import ActionContext, PlannedSegment, StepOutcome
from uamkit.tasks.actions.grasp import grasp_ways
from uamkit.tasks.actions.spec import Action, Holding, StepReader, TableReader
from uamkit.tasks.scene import Scene
from uamkit.tasks.steps import TaskSpec

REGISTRY: dict[str, Action] = {}
# each action's planning, as the sequence planner calls it (a test may stand one in)
ACTIONS: dict[str, Callable[[ActionContext, Scene, Any], StepOutcome]] = {}


def register(action: Action) -> Action:
    """Make ``action`` known to the scenario parser, the sequence checker and the planner
    (a new action's one registration; its name must be new)."""
    if action.name in REGISTRY:
        raise ScenarioError(f"an action '{action.name}' is registered already")
    REGISTRY[action.name] = action
    ACTIONS[action.name] = action.plan
    return action


for _action in (goto, grasp, release, articulate, place, insert):
    register(_action.ACTION)


def ways(step: Any, task: TaskSpec) -> int:
    """How many ways a step of ``task`` can be done (:attr:`ActionContext.way`): a grasp's,
    each copy of its grasp region (a block's sides) as given and turned half a turn (unless
    ``half_turn = false``); one for every other action."""
    return grasp_ways(step, task.object(step.object)) if step.action == "grasp" else 1


__all__ = [
    "ACTIONS",
    "REGISTRY",
    "Action",
    "ActionContext",
    "Holding",
    "PlannedSegment",
    "StepOutcome",
    "StepReader",
    "TableReader",
    "register",
    "ways",
]
