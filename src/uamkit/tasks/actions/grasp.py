"""grasp: fly to a grasp frame and close the gripper on it.

Where the object declares a grasp region for the frame (:mod:`uamkit.models.affordances`: a
bar handle anywhere along it, a block from any of its sides), the TCP may end anywhere in it,
and the optimizer chooses where, with the path; the step may narrow the region (``region``) or
ask for the frame itself (``exact``). On a free object (``movable``) the gripper then carries it; on an articulated object (a drawer
or door handle) the next steps plan on the VKC with the object inverted at that link. If the
gripper holds something, it first releases it and backs off.

The two-finger parallel gripper is symmetric under a half turn about its approach axis (the
TCP's z; the fingers swap), so it holds a grasp frame as well turned that way: the platform and
arm then stand elsewhere, which can decide whether a later step (a placement deep in a shelf, a
door's closing) plans. The action plans the way :attr:`ActionContext.way` says (0: as given);
the sequence planner tries the other way when the step fails, or when the next one fails from
where it left the robot (``half_turn = false``: only as given).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pinocchio as pin

from uamkit.errors import ScenarioError
from uamkit.models.affordances import GraspRegion
from uamkit.models.platform import TCP_FRAME
from uamkit.models.scene import SceneObject
from uamkit.plan import GripperEvent
from uamkit.planning.goals import Goal, PoseGoal, Region, RegionGoal
from uamkit.planning.problem import PlannerOptions
from uamkit.spatial import se3
from uamkit.tasks.actions.base import (
    ActionContext,
    PlannedSegment,
    StepOutcome,
    plan_segment,
    tcp_pose,
)
from uamkit.tasks.actions.release import release_segment
from uamkit.tasks.actions.spec import Action, Holding, StepReader
from uamkit.tasks.scene import Scene
from uamkit.tasks.steps import RETREAT_M, GraspStep, TaskSpec
from uamkit.typed_config import Key, Keys
from uamkit.vkc.chain import Grasp, Held

GRASP_POSITION_TOLERANCE_M = 0.003
GRASP_ROTATION_TOLERANCE_RAD = 0.03
HALF_TURN = pin.SE3(pin.utils.rpyToMatrix(0.0, 0.0, math.pi), np.zeros(3))  # about the TCP's z


def _declared(obj: SceneObject, step: GraspStep) -> GraspRegion | None:
    """The grasp region the step uses (None: the frame itself)."""
    return None if step.exact else obj.affordances.grasps.get(step.link)


def grasp_ways(step: GraspStep, obj: SceneObject) -> int:
    """How many ways the gripper may close on the step's frame: each copy of its grasp region
    (a block's sides), each as given and, unless ``half_turn`` is false, turned half a turn
    (see the module); a way that comes to the same as one before it (a copy about the
    approach axis a half turn away) counted once."""
    return len(_ways(step, obj))


def _ways(step: GraspStep, obj: SceneObject) -> list[tuple[int, bool]]:
    """(copy, turned) of each distinct way, in order."""
    declared = _declared(obj, step)
    copies = declared.copies if declared else 1
    X_goal = obj.link_poses()[step.link]
    X_about = obj.link_poses()[declared.about] if declared and declared.about else X_goal
    out: list[tuple[int, bool]] = []
    seen: list[pin.SE3] = []
    for copy in range(copies):
        for turned in (False, True) if step.half_turn else (False,):
            X = _copy_frame(X_about, copy, copies) * X_about.actInv(X_goal) * _turn(turned)
            if any(X.isApprox(Y, 1e-9) for Y in seen):
                continue
            seen.append(X)
            out.append((copy, turned))
    return out


def _copy_frame(X_about: pin.SE3, copy: int, copies: int) -> pin.SE3:
    return X_about * se3(rpy=(0.0, 0.0, 2 * math.pi * copy / copies))


def _turn(turned: bool) -> pin.SE3:
    return HALF_TURN if turned else pin.SE3.Identity()


def way_name(step: GraspStep, obj: SceneObject, way: int) -> str:
    """The way ``way`` in words ('' for the first: as given)."""
    copy, turned = _ways(step, obj)[way]
    declared = _declared(obj, step)
    out = []
    if copy and declared is not None:
        out.append(f"from the side turned {360 * copy / declared.copies:g} deg")
    if turned:
        out.append("turned half a turn about the approach axis")
    return ", ".join(out)


def grasp_goal(obj: SceneObject, step: GraspStep, way: int) -> PoseGoal | RegionGoal:
    """Where the TCP must end to close on ``step.link`` of ``obj`` the way ``way`` says (see
    :func:`grasp_ways`): anywhere in that copy of the frame's grasp region where the object
    declares one (:mod:`uamkit.models.affordances`; the step may narrow it, or ask for the
    exact frame), else the frame itself."""
    poses = obj.link_poses()
    X_goal = poses[step.link]
    copy, turned = _ways(step, obj)[way]
    turn = _turn(turned)
    name = f"TCP on {obj.name}/{step.link}" + (f" ({way_name(step, obj, way)})" if way else "")
    declared = _declared(obj, step)
    if declared is None:
        return PoseGoal(
            TCP_FRAME,
            X_goal * turn,
            GRASP_POSITION_TOLERANCE_M,
            GRASP_ROTATION_TOLERANCE_RAD,
            name=name,
        )
    X_about = poses[declared.about] if declared.about else X_goal
    X_side = _copy_frame(X_about, copy, declared.copies)
    lower, upper = step.region or (declared.lower, declared.upper)
    region = Region(X_side, np.array(lower), np.array(upper), X_about.actInv(X_goal) * turn)
    return RegionGoal(
        TCP_FRAME,
        (region,),
        GRASP_POSITION_TOLERANCE_M,
        GRASP_ROTATION_TOLERANCE_RAD,
        name=name + " (in its grasp region)",
    )


def grasp(ctx: ActionContext, scene: Scene, step: GraspStep) -> StepOutcome:
    """Approach ``step.link`` of ``step.object`` with the TCP and close the gripper."""
    segments: list[PlannedSegment] = []
    notes: list[str] = []
    opening: GripperEvent | None = None  # let go of what it held, with no retreat
    if scene.holding is not None:
        seg, scene, note, event = release_segment(ctx, scene, RETREAT_M, step.name)
        notes.append(note)
        if seg is not None:
            segments.append(seg)
        else:
            opening = dataclasses.replace(event, at="start")
    obj = scene.objects[step.object]
    X_goal = obj.link_poses()[step.link]
    goal: Goal = grasp_goal(obj, step, ctx.way)
    if ctx.hold is not None:  # where the next step needs it (within the grasp region)
        goal = PoseGoal(
            TCP_FRAME,
            ctx.hold,
            GRASP_POSITION_TOLERANCE_M,
            GRASP_ROTATION_TOLERANCE_RAD,
            name=f"TCP on {obj.name}/{step.link} (held as the next step needs)",
        )
    segment, scene = plan_segment(
        ctx,
        scene,
        [goal],
        name=f"{step.name}: approach",
        touch=[(obj.name, step.link)],
        step_goal=True,
    )
    if ctx.way:
        notes.append(f"gripper {way_name(step, obj, ctx.way)}")
    closing = GripperEvent("close", "end", obj.name, step.link)
    segments.append(segment.with_events(*(() if opening is None else (opening,)), closing))
    X_tcp = tcp_pose(ctx, scene)
    if obj.name in scene.movable:
        scene = dataclasses.replace(scene, held=Held(obj, X_tcp.actInv(obj.X_W_root)))
    else:
        path = obj.tree.path_from_root(step.link)
        if not any(j.is_moving for j in path):
            raise ScenarioError(
                f"step '{step.name}': '{obj.name}/{step.link}' is fixed to the world (no joint between "
                f"it and the object's root) and the object is not movable; set movable = true to carry it"
            )
        scene = dataclasses.replace(scene, grasp=Grasp(obj, step.link, X_tcp.actInv(X_goal)))
    notes.append(f"gripper closed on {obj.name}/{step.link}")
    return StepOutcome(tuple(segments), scene, tuple(notes))


def read(r: StepReader, k: int, name: str, planner: PlannerOptions) -> GraspStep:
    o = r.object("object")
    half_turn = r.ctx.boolean(r.t.get("half_turn", True), f"{r.where}.half_turn")
    link = r.link(o, "link")
    region, exact = grasp_region(r, o, link)
    return GraspStep(k, name, o.name, link, half_turn, region, exact, planner=planner)


GRASP_REGION_KEYS = Keys(
    '[[steps]] action = "grasp": region',
    "Bounds within the grasp region the object declares for the link (each within the "
    "declared bounds, lower <= upper).",
    (
        Key(
            "lower",
            "6 numbers (m, rad)",
            "lower bounds of x, y, z, roll, pitch, yaw",
            required=True,
        ),
        Key("upper", "6 numbers (m, rad)", "upper bounds of the same", required=True),
    ),
)


def grasp_region(
    r: StepReader, o: SceneObject, link: str
) -> tuple[tuple[tuple[float, ...], tuple[float, ...]] | None, bool]:
    """A grasp's ``region``: false (the frame itself), or bounds within the object's
    grasp region for the frame (narrowing it)."""
    ctx, at = r.ctx, f"{r.where}.region"
    if "region" not in r.t:
        return None, False
    raw = r.t["region"]
    if raw is False:
        return None, True
    declared = o.affordances.grasps.get(link)
    if declared is None:
        raise ctx.fail(
            at,
            f"'{o.name}' declares no grasp region for '{link}' to narrow (its grasp "
            f"regions: {', '.join(o.affordances.grasps) or 'none'}); give region = false "
            "for the frame itself, or declare one (see uamkit.models.affordances)",
        )
    t = ctx.table(raw, at)
    ctx.keys(t, at, GRASP_REGION_KEYS)
    lower = ctx.vector(t["lower"], f"{at}.lower", 6)
    upper = ctx.vector(t["upper"], f"{at}.upper", 6)
    for i in range(6):
        lo, hi = declared.lower[i], declared.upper[i]
        if not lo - 1e-9 <= lower[i] <= upper[i] <= hi + 1e-9:
            raise ctx.fail(
                at,
                f"coordinate {i} ({['x', 'y', 'z', 'roll', 'pitch', 'yaw'][i]}) must narrow the "
                f"declared [{lo:g}, {hi:g}] (lower <= upper within it), got "
                f"[{lower[i]:g}, {upper[i]:g}]",
            )
    return (tuple(lower.tolist()), tuple(upper.tolist())), False


def check(holding: Holding, task: TaskSpec, step: GraspStep, where: str) -> None:
    """The grasped link must move (an articulated object's) or the object be movable."""
    obj = task.object(step.object)
    if not obj.movable and not any(j.is_moving for j in obj.tree.path_from_root(step.link)):
        raise ScenarioError(
            f"{where}: '{obj.name}/{step.link}' is fixed to the world and "
            f"'{obj.name}' is not movable (set movable = true to carry it)"
        )
    holding.name, holding.articulated = obj.name, not obj.movable


ACTION = Action(
    "grasp",
    GraspStep,
    keys=Keys(
        '[[steps]] action = "grasp"',
        "Fly to a grasp frame of an object and close the gripper on it: a free object is then "
        "carried, an articulated one's handle held for an `articulate`.",
        (
            Key("object", "an object's name", "what to grasp", required=True),
            Key("link", "a link of it", "the grasp frame (e.g. `handle_grasp`)", required=True),
            Key(
                "half_turn",
                "true or false",
                "the frame turned half a turn about its approach axis may be used too",
                "true",
            ),
            Key(
                "region",
                "false, or { lower, upper } (6 numbers each: m, rad)",
                "false: the frame itself, not the grasp region the object declares; a table "
                "narrows the declared region (x, y, z, roll, pitch, yaw in its frame)",
                "the declared region",
            ),
        ),
    ),
    read=read,
    check=check,
    plan=grasp,
    tables=(GRASP_REGION_KEYS,),
)
