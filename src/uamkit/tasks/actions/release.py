"""release: open the gripper and back off along the TCP axis."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from uamkit.errors import ScenarioError
from uamkit.models.platform import TCP_FRAME
from uamkit.planning.goals import PoseGoal
from uamkit.tasks.actions.base import ActionContext, Segment, StepOutcome, plan_segment, tcp_pose
from uamkit.tasks.scenario import StepSpec
from uamkit.tasks.scene import Scene, released


def release_segment(
    ctx: ActionContext, scene: Scene, retreat_m: float, name: str, on: tuple[str, str] | None = None
) -> tuple[Segment | None, Scene, str]:
    """Open the gripper where it is (a carried object then rests on ``on`` = (object, link)),
    then back off ``retreat_m`` along the TCP axis."""
    holding = scene.holding
    if holding is None:
        raise ScenarioError(f"step '{name}': the gripper holds nothing to release")
    X_tcp = tcp_pose(ctx, scene)
    if scene.grasp is not None:
        touch = [(holding, scene.grasp.link)]
    else:
        assert scene.held is not None
        touch = [(holding, link) for link in scene.held.obj.tree.link_names]
    scene = released(scene, X_tcp, on)
    event = f"gripper opened, released {holding}"
    if retreat_m <= 0.0:
        return None, scene, event
    X_back = X_tcp * pin.SE3(pin.SE3.Identity().rotation, np.array([0.0, 0.0, -retreat_m]))
    goal = PoseGoal(TCP_FRAME, X_back, 0.005, 0.05, name=f"back off {retreat_m * 100:.0f} cm")
    segment, scene = plan_segment(ctx, scene, [goal], name=f"{name}: retreat", touch=touch)
    return segment, scene, event


def release(ctx: ActionContext, scene: Scene, step: StepSpec) -> StepOutcome:
    """Open the gripper and retreat (``retreat`` m, default 6 cm)."""
    segment, scene, event = release_segment(ctx, scene, step.retreat, step.name)
    return StepOutcome(() if segment is None else (segment,), scene, (event,))
