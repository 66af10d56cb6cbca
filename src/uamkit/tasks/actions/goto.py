"""goto: bring the TCP, the body frame, or a frame of the carried object to a pose."""

from __future__ import annotations

import numpy as np

from uamkit.errors import ScenarioError
from uamkit.models.platform import BASE_LINK, TCP_FRAME
from uamkit.planning.goals import Goal, PoseGoal, PositionGoal
from uamkit.tasks.actions.base import ActionContext, StepOutcome, held_frame, plan_segment
from uamkit.tasks.scene import Scene
from uamkit.tasks.steps import GotoStep


def goto(ctx: ActionContext, scene: Scene, step: GotoStep) -> StepOutcome:
    """Plan to ``step.target`` (world, or relative to ``step.relative_to``)."""
    if scene.grasp is not None:
        raise ScenarioError(
            f"step '{step.name}': goto while holding '{scene.grasp.obj.name}' at a joint; "
            "use articulate, or release first"
        )
    if step.frame == "held":
        if scene.held is None:
            raise ScenarioError(f"step '{step.name}': goto with 'held' needs a carried object")
        frame = held_frame(scene, step.link or "", step.name)
    else:
        frame = TCP_FRAME if step.frame == "tcp" else BASE_LINK
    X_ref = None
    if step.relative_to is not None:
        o, link = step.relative_to
        X_ref = scene.objects[o].link_poses()[link]
    goal: Goal
    if step.target.rpy is None:
        p = step.target.position if X_ref is None else X_ref.act(np.asarray(step.target.position))
        goal = PositionGoal(
            frame, np.asarray(p), 0.005, name=f"{step.frame} at {np.round(p, 3).tolist()}"
        )
    else:
        X = step.target.se3() if X_ref is None else X_ref * step.target.se3()
        goal = PoseGoal(
            frame, X, 0.005, 0.03, name=f"{step.frame} at {np.round(X.translation, 3).tolist()}"
        )
    segment, scene = plan_segment(ctx, scene, [goal], name=step.name)
    return StepOutcome((segment,), scene)
