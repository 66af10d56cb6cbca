"""release: open the gripper and back off along the TCP axis: anywhere at least the retreat
distance back (:func:`retreat_goal`, a region); where no goal state backs off within that
one (the reach search's verdict, in the sequence planner's last cure), as far back, up or
sideways (:func:`retreat_directions`), turned by up to :data:`RETREAT_TURNED_RAD`."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from uamkit.errors import PlanningError, ScenarioError
from uamkit.models.platform import TCP_FRAME
from uamkit.plan import GripperEvent, Seat
from uamkit.planning.goals import Region, RegionGoal
from uamkit.planning.problem import PlannerOptions
from uamkit.planning.reach import goal_reach
from uamkit.tasks.actions.base import (
    ActionContext,
    PlannedSegment,
    StepOutcome,
    plan_segment,
    tcp_pose,
)
from uamkit.tasks.actions.spec import RETREAT_KEY, Action, Holding, StepReader
from uamkit.tasks.scene import Scene, released
from uamkit.tasks.steps import ReleaseStep, TaskSpec
from uamkit.typed_config import Keys

RETREAT_ROTATION_RAD = 0.05  # the TCP's orientation as it backs off, within this
# where no goal state backs off straight (uamkit.planning.reach), the retreat may turn this much
RETREAT_TURNED_RAD = 0.2
RETREAT_FURTHER_M = 0.04  # a retreat may back off this much further than asked
RETREAT_SIDEWAYS_M = 0.02  # and this far sideways


def retreat_goal(
    X_tcp: pin.SE3, retreat_m: float, turn_rad: float, name: str, any_way: bool = False
) -> RegionGoal:
    """Where the TCP may end backing off from ``X_tcp``: at least ``retreat_m`` back along
    its axis (up to :data:`RETREAT_FURTHER_M` more), within :data:`RETREAT_SIDEWAYS_M`
    sideways, turned at most ``turn_rad`` about each axis. ``any_way``: as far up (the world's
    vertical) or sideways (along the TCP's x or y, either way) instead, each a region of the
    same size (:func:`retreat_directions`)."""
    s = RETREAT_SIDEWAYS_M
    lower = np.array([-s, -s, -retreat_m - RETREAT_FURTHER_M, -turn_rad, -turn_rad, -turn_rad])
    upper = np.array([s, s, -retreat_m, turn_rad, turn_rad, turn_rad])
    regions = []
    for d in retreat_directions(X_tcp) if any_way else [np.array([0.0, 0.0, -1.0])]:
        R = _with_z(-d)  # the region's -z along d: backing off along d
        X = pin.SE3(R, np.zeros(3))
        regions.append(Region(X_tcp * X, lower, upper, X.inverse()))
    return RegionGoal(TCP_FRAME, tuple(regions), 0.005, turn_rad, name=name)


def retreat_directions(X_tcp: pin.SE3) -> list[np.ndarray]:
    """Unit directions (in the TCP's frame) a retreat may back off along: back along its axis,
    up, and along its x and y either way; those within 25 deg of one before them (up when the
    gripper points down) and those ahead of the TCP left out."""
    up = X_tcp.rotation.T @ np.array([0.0, 0.0, 1.0])
    out: list[np.ndarray] = []
    for d in [np.array([0.0, 0.0, -1.0]), up, *np.eye(3)[:2], *-np.eye(3)[:2]]:
        if d[2] > 0.5 or any(float(d @ e) > math.cos(math.radians(25)) for e in out):
            continue
        out.append(np.asarray(d, dtype=float))
    return out


def _with_z(z: np.ndarray) -> np.ndarray:
    """A rotation whose z axis is ``z`` (a unit vector): the identity for the z axis itself."""
    z = z / np.linalg.norm(z)
    if np.allclose(z, [0.0, 0.0, 1.0]):
        return np.eye(3)
    if np.allclose(z, [0.0, 0.0, -1.0]):
        return np.diag([1.0, -1.0, -1.0])
    x = np.cross([0.0, 0.0, 1.0], z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def release_touch(scene: Scene) -> list[tuple[str, str]]:
    """What the gripper may touch as it lets go of what it holds: the handle of an articulated
    object, every link of a carried one."""
    if scene.grasp is not None:
        return [(scene.grasp.obj.name, scene.grasp.link)]
    if scene.held is not None:
        return [(scene.held.obj.name, link) for link in scene.held.obj.tree.link_names]
    return []


def release_segment(
    ctx: ActionContext,
    scene: Scene,
    retreat_m: float,
    name: str,
    on: tuple[str, str] | None = None,
    seat: Seat | None = None,
) -> tuple[PlannedSegment | None, Scene, str, GripperEvent]:
    """Open the gripper where it is (a carried object then rests on ``on`` = (object, link),
    or is let go into ``seat``), then back off ``retreat_m`` along the TCP axis. Returns the
    retreat (None when ``retreat_m`` is 0; its start carries the opening), the scene after it,
    what happened in words and the opening event."""
    holding = scene.holding
    if holding is None:
        raise ScenarioError(f"step '{name}': the gripper holds nothing to release")
    X_tcp = tcp_pose(ctx, scene)
    touch = release_touch(scene)
    scene = released(scene, X_tcp, on)
    note = f"gripper opened, released {holding}"
    if retreat_m <= 0.0:
        return None, scene, note, GripperEvent("open", "end", holding, seat=seat)
    event = GripperEvent("open", "start", holding, seat=seat)
    label = f"back off at least {retreat_m * 100:.0f} cm"
    before = scene
    try:
        goal = retreat_goal(X_tcp, retreat_m, RETREAT_ROTATION_RAD, label)
        segment, scene = plan_segment(
            ctx, scene, [goal], name=f"{name}: retreat", touch=touch, goals_from_start=True
        )
    except PlanningError as exc:
        # straight back out of reach from where the gripper let go (deep in a shelf, the
        # platform at the safety distance of the door): back off turned a little more
        if not ctx.reach or exc.problem is None or goal_reach(exc.problem).reachable is not False:
            raise
        goal = retreat_goal(
            X_tcp, retreat_m, RETREAT_TURNED_RAD, f"{label}, turned, any way", any_way=True
        )
        segment, scene = plan_segment(
            ctx, before, [goal], name=f"{name}: retreat", touch=touch, goals_from_start=True
        )
        note += (
            f" (backed off turned up to {RETREAT_TURNED_RAD} rad, back, up or sideways: straight "
            "back was out of reach)"
        )
    return segment.with_events(event), scene, note, event


def let_go(
    ctx: ActionContext,
    scene: Scene,
    before: tuple[PlannedSegment, ...],
    retreat_m: float,
    name: str,
    on: tuple[str, str] | None = None,
    seat: Seat | None = None,
    notes: tuple[str, ...] = (),
) -> StepOutcome:
    """The outcome of a step that ends by letting go: its motions ``before``, then the
    retreat; without a retreat the opening comes at the end of the last motion."""
    back, scene, note, event = release_segment(ctx, scene, retreat_m, name, on, seat)
    if back is not None:
        return StepOutcome((*before, back), scene, (*notes, note))
    if before:
        return StepOutcome((*before[:-1], before[-1].with_events(event)), scene, (*notes, note))
    return StepOutcome((), scene, (*notes, note), (event,))


def release(ctx: ActionContext, scene: Scene, step: ReleaseStep) -> StepOutcome:
    """Open the gripper and retreat (``retreat_m``, default 6 cm)."""
    return let_go(ctx, scene, (), step.retreat_m, step.name)


def read(r: StepReader, k: int, name: str, planner: PlannerOptions) -> ReleaseStep:
    return ReleaseStep(k, name, r.retreat(), planner=planner)


def check(holding: Holding, task: TaskSpec, step: ReleaseStep, where: str) -> None:
    """Something must be held to be let go."""
    if holding.name is None:
        raise ScenarioError(f"{where}: release, but the gripper holds nothing")
    holding.name = None


ACTION = Action(
    "release",
    ReleaseStep,
    keys=Keys(
        '[[steps]] action = "release"',
        "Open the gripper where it is (a carried object falls or rests where it is; a handle is "
        "let go) and back off.",
        (RETREAT_KEY,),
    ),
    read=read,
    check=check,
    plan=release,
)
