"""What a task is made of: the objects and obstacles, the robot's start, and the steps, one
dataclass per action. Each default is stated here, once; the scenario parser
(``uamkit.scenario``) fills these from a file, and a script may build them directly.

Every step carries its planner options (``PlannerOptions``; the task planner sets each step's
seed from the task's).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, ClassVar

import numpy as np
import pinocchio as pin

from uamkit.errors import ScenarioError
from uamkit.models.scene import Obstacle, SceneObject, SceneSpec
from uamkit.planning.problem import PlannerOptions
from uamkit.spatial import se3

if TYPE_CHECKING:
    from uamkit.tasks.goals import GoalSet

RETREAT_M = 0.06  # after letting go, the TCP backs off this far along its axis
INSERT_DEPTH_M = 0.015  # insert: how far past the receptacle's opening the tip goes
INSERT_OFFSET_M = 0.0  # insert: start this far before the opening


@dataclass(frozen=True, eq=False)
class PoseTarget:
    """A world pose (position m, roll-pitch-yaw rad); orientation may be left free."""

    position: np.ndarray
    rpy: np.ndarray | None = None

    def se3(self) -> pin.SE3:
        """The pose (identity rotation when the orientation is free)."""
        return se3(self.position, self.rpy if self.rpy is not None else (0.0, 0.0, 0.0))


@dataclass(frozen=True, eq=False)
class Step:
    """What every step has: its place in the sequence, a name and its planner options."""

    action: ClassVar[str] = ""
    index: int
    name: str
    planner: PlannerOptions = field(default_factory=PlannerOptions, kw_only=True)


@dataclass(frozen=True, eq=False)
class GotoStep(Step):
    """Bring the TCP, the body frame or a frame (``link``) of the carried object to a pose,
    in the world or in ``relative_to`` = (object, link)."""

    action: ClassVar[str] = "goto"
    frame: str  # "tcp", "base" or "held"
    target: PoseTarget
    link: str | None = None  # frame "held": the link of the carried object
    relative_to: tuple[str, str] | None = None


@dataclass(frozen=True, eq=False)
class GraspStep(Step):
    """Fly to ``link`` of ``object`` and close the gripper on it."""

    action: ClassVar[str] = "grasp"
    object: str
    link: str
    # the gripper may close on the frame turned half a turn about its approach axis (the
    # two-finger parallel gripper is symmetric under it): the first way that plans is kept
    half_turn: bool = True
    # the object's grasp region for the frame narrowed to these bounds (lower, upper: x, y, z,
    # roll, pitch, yaw in the region's frame; None: as declared)
    region: tuple[tuple[float, ...], tuple[float, ...]] | None = None
    exact: bool = False  # the frame itself, not its grasp region


@dataclass(frozen=True, eq=False)
class ReleaseStep(Step):
    """Open the gripper and back off ``retreat_m`` along the TCP axis."""

    action: ClassVar[str] = "release"
    retreat_m: float = RETREAT_M


@dataclass(frozen=True, eq=False)
class ArticulateStep(Step):
    """Drive ``joint`` of the grasped ``object`` to ``value`` (m or rad)."""

    action: ClassVar[str] = "articulate"
    object: str
    joint: str
    value: float


@dataclass(frozen=True, eq=False)
class PlaceRegion:
    """Where a placed object's root may end: within ``lower`` .. ``upper`` (x, y, z m), upright,
    its yaw within ``yaw`` (rad; None: any)."""

    lower: tuple[float, float, float]
    upper: tuple[float, float, float]
    yaw: tuple[float, float] | None = None
    label: str = ""  # what it is, for messages (e.g. "on cabinet/shelf")

    def __post_init__(self) -> None:
        for k in range(3):
            if self.upper[k] < self.lower[k]:
                raise ScenarioError(
                    f"a placement region's upper bound is below its lower one in "
                    f"{'xyz'[k]}: {self.upper[k]:g} < {self.lower[k]:g}"
                )
        if self.yaw is not None and not self.yaw[0] <= self.yaw[1]:
            raise ScenarioError(f"a placement region's yaw interval is empty: {list(self.yaw)}")


@dataclass(frozen=True, eq=False)
class PlaceStep(Step):
    """Put the carried ``object`` at ``target`` (its root; in ``into``'s ``into_link`` if
    given), or anywhere in ``region`` (in the same frame), let go and back off."""

    action: ClassVar[str] = "place"
    object: str
    target: PoseTarget | None
    into: str | None = None
    into_link: str | None = None
    retreat_m: float = RETREAT_M
    region: PlaceRegion | None = None

    def __post_init__(self) -> None:
        if (self.target is None) == (self.region is None):
            raise ScenarioError(
                f"step '{self.name}': a placement takes exactly one of a target pose or a region"
            )


@dataclass(frozen=True, eq=False)
class InsertStep(Step):
    """Feed ``link`` of the carried ``object`` ``depth_m`` into ``into``'s ``receptacle``,
    let go and back off."""

    action: ClassVar[str] = "insert"
    object: str
    link: str
    into: str
    receptacle: str
    depth_m: float = INSERT_DEPTH_M
    offset_m: float = INSERT_OFFSET_M
    retreat_m: float = RETREAT_M


@dataclass(frozen=True, eq=False)
class TaskSpec:
    """A whole task: the world, the robot's start, the steps (or the goals, for the task
    planner to find the steps: :mod:`uamkit.tasks.goals`) and the seed."""

    name: str
    objects: tuple[SceneObject, ...]
    obstacles: tuple[Obstacle, ...]
    steps: tuple[Step, ...]
    start: dict[str, float] = field(default_factory=dict)
    robot_params: Path | None = None
    seed: int = 0
    source: str = ""  # where the task came from (a file), for messages
    goals: GoalSet | None = None  # a goal-level task's goals (its steps: none given)

    def object(self, name: str) -> SceneObject:
        """The object called ``name``."""
        for o in self.objects:
            if o.name == name:
                return o
        raise ScenarioError(
            f"unknown object '{name}'; objects are: {', '.join(o.name for o in self.objects)}"
        )

    @property
    def world(self) -> SceneSpec:
        """The world description the simulator builds."""
        return SceneSpec(self.objects, self.obstacles, self.name)
