"""place: put the carried object at a pose (on a surface or inside a container), let go, back off.

The pose is of the object's root frame (where it stands), in the world or in a link of the
receiving object (``into`` and ``link``); without ``rpy`` the object ends upright at any yaw. The object may come within 2 mm of the receiving
object, never into it.
"""

from __future__ import annotations

from uamkit.errors import ScenarioError
from uamkit.models.scene import object_link
from uamkit.planning.goals import AxisGoal, Goal, PoseGoal, PositionGoal
from uamkit.tasks.actions.base import ActionContext, StepOutcome, held_frame, plan_segment
from uamkit.tasks.actions.release import let_go
from uamkit.tasks.scene import Scene
from uamkit.tasks.steps import PlaceStep

PLACE_CLEARANCE_M = 0.002


def place(ctx: ActionContext, scene: Scene, step: PlaceStep) -> StepOutcome:
    """Carry the held object to its target, release it there and retreat."""
    if scene.held is None or scene.held.obj.name != step.object:
        raise ScenarioError(
            f"step '{step.name}': placing '{step.object}' needs it picked up first (a grasp step)"
        )
    obj = scene.held.obj
    X_ref = None
    pair_safety: dict[frozenset[str], float] = {}
    if step.into is not None:
        into = scene.objects[step.into]
        if step.into_link is not None:
            X_ref = into.link_poses()[step.into_link]
        held_links = [object_link(obj.name, l.name) for l in obj.tree.links if l.collisions]
        for l in into.tree.links:
            for k in range(len(l.collisions)):
                for h in held_links:
                    pair_safety[frozenset((h, f"{object_link(into.name, l.name)}_{k}"))] = (
                        PLACE_CLEARANCE_M
                    )
    frame = held_frame(scene, obj.tree.root, step.name)
    goals: list[Goal]
    if step.target.rpy is None:  # upright, any yaw
        p = step.target.position if X_ref is None else X_ref.act(step.target.position)
        goals = [
            PositionGoal(frame, p, 0.005, name=f"{obj.name} at {p.round(3).tolist()}"),
            AxisGoal(frame, name=f"{obj.name} upright"),
        ]
    else:
        X = step.target.se3() if X_ref is None else X_ref * step.target.se3()
        goals = [
            PoseGoal(frame, X, 0.005, 0.05, name=f"{obj.name} at {X.translation.round(3).tolist()}")
        ]
    segment, scene = plan_segment(
        ctx, scene, goals, name=f"{step.name}: carry", pair_safety=pair_safety
    )
    on = (step.into, step.into_link) if step.into and step.into_link else None
    return let_go(ctx, scene, (segment,), step.retreat_m, step.name, on)
