"""One module per action; :data:`ACTIONS` maps the scenario's action names to them."""

from uamkit.tasks.actions.articulate import articulate
from uamkit.tasks.actions.base import ActionContext, Segment, StepOutcome
from uamkit.tasks.actions.goto import goto
from uamkit.tasks.actions.grasp import grasp
from uamkit.tasks.actions.insert import insert
from uamkit.tasks.actions.place import place
from uamkit.tasks.actions.release import release

ACTIONS = {
    "goto": goto,
    "grasp": grasp,
    "release": release,
    "articulate": articulate,
    "place": place,
    "insert": insert,
}

__all__ = ["ACTIONS", "ActionContext", "Segment", "StepOutcome"]
