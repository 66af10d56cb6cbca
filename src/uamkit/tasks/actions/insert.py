"""insert: feed the carried object's frame (a bulb's base tip) along a receptacle's axis, let go
and back off. The object may touch the receptacle (0 mm clearance) and the fingers come within
3 mm of it, never into its walls. Start from below the receptacle (a goto step with the carried
object's frame relative to the receptacle) so that the last motion is along its axis."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from uamkit.errors import ScenarioError
from uamkit.models.scene import object_link
from uamkit.plan import Seat
from uamkit.planning.goals import PoseGoal
from uamkit.planning.problem import PlannerOptions
from uamkit.tasks.actions.base import ActionContext, StepOutcome, held_frame, plan_segment
from uamkit.tasks.actions.place import check as place_check
from uamkit.tasks.actions.release import let_go
from uamkit.tasks.actions.spec import RETREAT_KEY, Action, StepReader
from uamkit.tasks.scene import Scene
from uamkit.tasks.steps import INSERT_DEPTH_M, InsertStep
from uamkit.typed_config import Key, Keys
from uamkit.vkc.chain import GRIPPER_GROUP

FINGER_CLEARANCE_M = 0.003  # the gripper may come this close to the receptacle while inserting


def insert_goal(scene: Scene, step: InsertStep) -> PoseGoal:
    """The carried object's ``step.link`` ``depth`` past the receptacle's opening, along its axis."""
    if scene.held is None or scene.held.obj.name != step.object:
        raise ScenarioError(
            f"step '{step.name}': inserting '{step.object}' needs it picked up first"
        )
    obj, into = scene.held.obj, scene.objects[step.into]
    X_open = into.link_poses()[step.receptacle]
    X_goal = X_open * pin.SE3(pin.SE3.Identity().rotation, np.array([0.0, 0.0, step.depth_m]))
    return PoseGoal(
        held_frame(scene, step.link, step.name),
        X_goal,
        0.002,
        0.03,
        name=f"{obj.name}/{step.link} {step.depth_m * 1000:.0f} mm into {into.name}",
    )


def insert(ctx: ActionContext, scene: Scene, step: InsertStep) -> StepOutcome:
    """Move ``step.link`` of the carried object to ``depth`` past the receptacle's opening."""
    if scene.held is None or scene.held.obj.name != step.object:
        raise ScenarioError(
            f"step '{step.name}': inserting '{step.object}' needs it picked up first"
        )
    obj, into = scene.held.obj, scene.objects[step.into]
    goal = insert_goal(scene, step)
    pair_safety = {}
    for hl in obj.tree.links:
        if not hl.collisions:
            continue
        for l in into.tree.links:
            for k in range(len(l.collisions)):
                pair_safety[
                    frozenset(
                        (object_link(obj.name, hl.name), f"{object_link(into.name, l.name)}_{k}")
                    )
                ] = 0.0
    # the fingers around the object come close to the receptacle too
    for l in into.tree.links:
        for k in range(len(l.collisions)):
            for g in GRIPPER_GROUP:
                pair_safety[frozenset((g, f"{object_link(into.name, l.name)}_{k}"))] = (
                    FINGER_CLEARANCE_M
                )
    segment, scene = plan_segment(
        ctx, scene, [goal], name=f"{step.name}: insert", pair_safety=pair_safety, step_goal=True
    )
    seat = Seat(step.into, step.receptacle, step.link, step.depth_m)
    notes = (f"{obj.name} inserted into {into.name}",)
    on = (step.into, step.receptacle)
    return let_go(ctx, scene, (segment,), step.retreat_m, step.name, on, seat, notes)


def read(r: StepReader, k: int, name: str, planner: PlannerOptions) -> InsertStep:
    o, into = r.object("object"), r.object("into")
    return InsertStep(
        k,
        name,
        o.name,
        r.link(o, "link"),
        into.name,
        r.link(into, "receptacle"),
        r.number("depth", INSERT_DEPTH_M),
        retreat_m=r.retreat(),
        planner=planner,
    )


ACTION = Action(
    "insert",
    InsertStep,
    keys=Keys(
        '[[steps]] action = "insert"',
        "Put the carried object's plug into a receptacle along its axis (a bulb into its "
        "socket), let go and back off.",
        (
            Key("object", "an object's name", "the carried object", required=True),
            Key("link", "a link of it", "its plug frame (the tip that goes in)", required=True),
            Key("into", "an object's name", "what it goes into", required=True),
            Key("receptacle", "a link of `into`", "the receptacle's frame", required=True),
            Key(
                "depth",
                "a number (m)",
                "how far past the receptacle's opening the tip goes",
                str(INSERT_DEPTH_M),
            ),
            RETREAT_KEY,
        ),
    ),
    read=read,
    check=place_check,
    plan=insert,
)
