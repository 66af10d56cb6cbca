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

import numpy as np

from uamkit.models.scene import SceneObject
from uamkit.planning.problem import PlannerOptions
from uamkit.typed_config import check_settings, setting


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
]
