"""The plan contract: what planning hands to flight, as frozen, typed data.

A :class:`Plan` is the whole task: its steps, each step's motion :class:`Segment` s (joint names,
waypoints, the times at which the flown reference passes them, what the gripper holds, and the
gripper events at the segment's start or end), and the objects' states before and after. The
task planner (``uamkit.tasks``) writes it; the simulator (``uamkit.sim``), the real-time bridge
and the pictures read it. Neither side imports the other: this package is where they meet.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import pinocchio as pin

from uamkit.errors import Failure, UamkitError


class PlanContractError(UamkitError, ValueError):
    """A plan (in memory or read from plan.json) breaks the contract."""


@dataclass(frozen=True, eq=False)
class ObjectState:
    """An object's root pose in the world and its joint values (m, rad)."""

    X_W: pin.SE3
    joints: Mapping[str, float] = field(default_factory=dict)

    @property
    def position(self) -> np.ndarray:
        """World position of the root (m)."""
        return np.array(self.X_W.translation)


@dataclass(frozen=True, eq=False)
class ArticulatedAttachment:
    """The gripper holds ``link`` of an articulated object (a handle) at ``X_tcp_link``."""

    object: str
    link: str
    X_tcp_link: pin.SE3
    kind: Literal["articulated"] = "articulated"


@dataclass(frozen=True, eq=False)
class CarriedAttachment:
    """The gripper carries a free object, its root at ``X_tcp_root``."""

    object: str
    X_tcp_root: pin.SE3
    kind: Literal["carried"] = "carried"


Attachment = ArticulatedAttachment | CarriedAttachment


@dataclass(frozen=True)
class Seat:
    """Where an object let go is meant to end: its ``tip`` link ``depth_m`` along the axis of
    ``socket``'s ``receptacle`` link (a bulb in its socket)."""

    socket: str
    receptacle: str
    tip: str
    depth_m: float


@dataclass(frozen=True)
class GripperEvent:
    """The gripper closes on (``close``, on ``object``/``link``) or opens to let go of
    (``open``) an object, at the ``start`` or the ``end`` of its segment's motion."""

    action: Literal["close", "open"]
    at: Literal["start", "end"]
    object: str
    link: str | None = None  # close: the link grasped
    seat: Seat | None = None  # open: the object is let go into a receptacle

    def __post_init__(self) -> None:
        if self.action not in ("close", "open"):
            raise PlanContractError(
                f"gripper event: action {self.action!r}, expected close or open"
            )
        if self.at not in ("start", "end"):
            raise PlanContractError(f"gripper event: at {self.at!r}, expected start or end")
        if self.action == "close" and not self.link:
            raise PlanContractError(f"gripper event: closing on '{self.object}' names no link")


@dataclass(frozen=True)
class SegmentStats:
    """How the planner did on a segment (what summary.json reports)."""

    iterations: int = 0
    min_clearance_m: float = float("inf")
    max_violation: float = 0.0
    round: str = ""  # the planner's round that verified it (uamkit.planning.result.Round)


@dataclass(frozen=True, eq=False)
class Segment:
    """One planned motion: waypoints of ``joint_names`` (the robot's planning joints first),
    when the reference passes each, what the gripper holds, and the gripper's events."""

    name: str
    joint_names: tuple[str, ...]
    waypoints: np.ndarray  # (T, n)
    time_s: np.ndarray  # (T,)
    attachment: Attachment | None = None
    events: tuple[GripperEvent, ...] = ()
    stats: SegmentStats = field(default_factory=SegmentStats)
    # object joints the segment drives to a value (an articulation's goal): (object, joint) -> value
    targets: Mapping[tuple[str, str], float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        X = np.asarray(self.waypoints, dtype=float)
        if X.ndim != 2 or X.shape[1] != len(self.joint_names) or len(X) < 1:
            raise PlanContractError(
                f"segment '{self.name}': waypoints of shape {X.shape} for "
                f"{len(self.joint_names)} joints"
            )
        if not np.all(np.isfinite(X)):
            raise PlanContractError(f"segment '{self.name}': waypoints are not all finite")
        t = np.asarray(self.time_s, dtype=float)
        if t.shape != (len(X),) or np.any(np.diff(t) < 0):
            raise PlanContractError(
                f"segment '{self.name}': time_s must give one non-decreasing time per waypoint"
            )

    def events_at(self, at: Literal["start", "end"]) -> tuple[GripperEvent, ...]:
        """The gripper events at the segment's start or end."""
        return tuple(e for e in self.events if e.at == at)


@dataclass(frozen=True, eq=False)
class PlanStep:
    """One step of the task: its segments, or why it failed."""

    index: int
    name: str
    action: str
    success: bool
    segments: tuple[Segment, ...] = ()
    planning_time_s: float = 0.0
    notes: tuple[str, ...] = ()  # what happened, in words ("gripper closed on cabinet/handle")
    error: str | None = None
    failure: Failure | None = None  # why it did not plan (see PlanningError.category)
    strategy: str = ""  # how it came to plan: "as given" or the cure (uamkit.tasks.runner)

    @property
    def iterations(self) -> int:
        """Solver iterations over the step's segments."""
        return sum(s.stats.iterations for s in self.segments)

    @property
    def min_clearance_m(self) -> float:
        """Smallest verified clearance over the step's segments."""
        return min((s.stats.min_clearance_m for s in self.segments), default=float("inf"))

    @property
    def max_violation(self) -> float:
        """Largest remaining constraint violation over the step's segments."""
        return max((s.stats.max_violation for s in self.segments), default=0.0)


@dataclass(frozen=True, eq=False)
class Plan:
    """A whole task's plan. ``robot_joints`` are the robot's planning joints (virtual base,
    then q_M), the first columns of every segment's waypoints."""

    scenario: str
    robot_joints: tuple[str, ...]
    steps: tuple[PlanStep, ...]
    objects_initial: Mapping[str, ObjectState]
    objects_final: Mapping[str, ObjectState]
    success: bool
    planning_time_s: float = 0.0
    scenario_file: str | None = None

    def __post_init__(self) -> None:
        n = len(self.robot_joints)
        for seg in self.segments():
            if seg.joint_names[:n] != self.robot_joints:
                raise PlanContractError(
                    f"segment '{seg.name}': its first joints {list(seg.joint_names[:n])} are not "
                    f"the robot's {list(self.robot_joints)}"
                )
        unknown = set(self.objects_final) ^ set(self.objects_initial)
        if unknown:
            raise PlanContractError(
                f"objects {sorted(unknown)} are in only one of objects_initial and objects_final"
            )

    @property
    def failed_step(self) -> PlanStep | None:
        """The step that stopped the task, if any."""
        return next((s for s in self.steps if not s.success), None)

    def segments(self) -> Iterator[Segment]:
        """Every segment, in order."""
        for step in self.steps:
            yield from step.segments

    def step_of_segments(self) -> tuple[int, ...]:
        """For each segment in order, the index of its step."""
        return tuple(k for k, step in enumerate(self.steps) for _ in step.segments)

    def joint_targets(self) -> dict[tuple[str, str], float]:
        """Every object joint the plan drives, with the value it is last driven to."""
        out: dict[tuple[str, str], float] = {}
        for s in self.segments():
            out.update(s.targets)
        return out

    def articulated_objects(self) -> frozenset[str]:
        """Objects whose joints the plan moves (held at a link during a segment)."""
        return frozenset(
            s.attachment.object
            for s in self.segments()
            if isinstance(s.attachment, ArticulatedAttachment)
        )

    def seats(self) -> tuple[tuple[str, Seat], ...]:
        """(object, seat) of every object the plan lets go into a receptacle."""
        return tuple(
            (e.object, e.seat) for s in self.segments() for e in s.events if e.seat is not None
        )
