"""articulate: drive a joint of the grasped object (open or close a drawer or door)."""

from __future__ import annotations

import dataclasses

from uamkit.errors import ScenarioError
from uamkit.models.platform import generator_link
from uamkit.models.scene import SceneObject, object_link
from uamkit.models.tree import Joint
from uamkit.planning.goals import JointGoal
from uamkit.planning.problem import PlannerOptions
from uamkit.tasks.actions.base import ActionContext, StepOutcome, plan_segment
from uamkit.tasks.actions.place import PLACE_CLEARANCE_M
from uamkit.tasks.actions.spec import Action, Holding, StepReader
from uamkit.tasks.scene import Scene
from uamkit.tasks.steps import ArticulateStep, TaskSpec
from uamkit.typed_config import Key, Keys

JOINT_TOLERANCE = 0.01  # m or rad
# to a joint limit (closing a drawer or a door), it ends this close to it: closed means closed
AT_LIMIT_TOLERANCE = {"prismatic": 0.001, "revolute": 0.005}


def joint_tolerance(joint: Joint, value: float) -> float:
    """How close the joint must end to ``value``: tighter at one of its limits."""
    at_limit = (
        joint.type in AT_LIMIT_TOLERANCE
        and min(abs(value - joint.lower), abs(value - joint.upper)) < 1e-9
    )
    return AT_LIMIT_TOLERANCE[joint.type] if at_limit else JOINT_TOLERANCE


def _generator_pairs(ctx: ActionContext, obj: SceneObject) -> dict[frozenset[str], float]:
    """The generators keep the safety distance and the articulation margin from every link of
    the object being moved: the object drags on the hand, and the platform tracks an
    articulation two to three times worse than a free flight (a door closed with 25 mm planned
    between a generator and it was struck in still air)."""
    o = ctx.options
    keep = o.safety_distance_m + o.articulation_margin_m
    return {
        frozenset((generator_link(i), object_link(obj.name, link.name))): keep
        for i in range(ctx.platform.params.n_generators)
        for link in obj.tree.links
        if link.collisions
    }


def _resting_pairs(scene: Scene, obj: SceneObject) -> dict[frozenset[str], float]:
    """The links of ``obj`` (the grasped object) keep the placement clearance (not the safety
    distance) from what was put on or into it (a toy on the shelf of the cabinet whose door is
    closing): the placement brought those within it of every link of the object, the door
    included."""
    out: dict[frozenset[str], float] = {}
    for name, (support, _link, _X) in scene.supports.items():
        if support != obj.name or name not in scene.objects:
            continue
        for rl in scene.objects[name].tree.links:
            for k in range(len(rl.collisions)):
                shape = f"{object_link(name, rl.name)}_{k}"
                for l in obj.tree.links:
                    out[frozenset((object_link(obj.name, l.name), shape))] = PLACE_CLEARANCE_M
    return out


def articulate(ctx: ActionContext, scene: Scene, step: ArticulateStep) -> StepOutcome:
    """Move the grasped object's joint to ``step.value`` on the inverted VKC."""
    if scene.grasp is None or scene.grasp.obj.name != step.object:
        raise ScenarioError(
            f"step '{step.name}': articulating '{step.object}' needs it grasped first (a grasp step)"
        )
    path = {j.name for j in scene.grasp.obj.tree.path_from_root(scene.grasp.link) if j.is_moving}
    if step.joint not in path:
        raise ScenarioError(
            f"step '{step.name}': joint '{step.joint}' does not move the grasped link '{scene.grasp.link}'; "
            f"joints that do: {', '.join(sorted(path))}"
        )
    goal = JointGoal(
        {object_link(step.object, step.joint): step.value},
        joint_tolerance(scene.grasp.obj.tree.joint(step.joint), step.value),
        name=f"{step.object}/{step.joint} = {step.value:g}",
    )
    segment, scene = plan_segment(
        ctx,
        scene,
        [goal],
        name=step.name,
        pair_safety=_generator_pairs(ctx, scene.grasp.obj) | _resting_pairs(scene, scene.grasp.obj),
    )
    segment = dataclasses.replace(segment, targets={(step.object, step.joint): step.value})
    return StepOutcome((segment,), scene, (f"{step.object}/{step.joint} -> {step.value:g}",))


def read(r: StepReader, k: int, name: str, planner: PlannerOptions) -> ArticulateStep:
    ctx, where = r.ctx, r.where
    o = r.object("object")
    jn = ctx.string(r.t["joint"], f"{where}.joint")
    moving = {j.name: j for j in o.tree.moving_joints}
    if jn not in moving:
        raise ctx.fail(
            f"{where}.joint",
            f"unknown joint '{jn}'; joints of '{o.name}' are: {', '.join(moving) or '(none)'}",
        )
    v = ctx.number(r.t["value"], f"{where}.value")
    j = moving[jn]
    if j.type != "continuous" and not j.lower - 1e-9 <= v <= j.upper + 1e-9:
        raise ctx.fail(
            f"{where}.value", f"{v} is outside the limits of '{jn}': [{j.lower}, {j.upper}]"
        )
    return ArticulateStep(k, name, o.name, jn, v, planner=planner)


def check(holding: Holding, task: TaskSpec, step: ArticulateStep, where: str) -> None:
    """The object's handle must be what is held."""
    if holding.name != step.object or not holding.articulated:
        raise ScenarioError(
            f"{where}: articulate '{step.object}' needs a grasp of its handle first "
            f"(the gripper holds {holding.name or 'nothing'})"
        )


ACTION = Action(
    "articulate",
    ArticulateStep,
    keys=Keys(
        '[[steps]] action = "articulate"',
        "Move a joint of the object whose handle is held (open a drawer, swing a door) on the "
        "inverted chain (Sec. IV-A).",
        (
            Key("object", "an object's name", "the object whose handle is held", required=True),
            Key("joint", "a joint of it", "the joint to move", required=True),
            Key(
                "value",
                "a number (m or rad)",
                "the joint's goal value, within its limits",
                required=True,
            ),
        ),
    ),
    read=read,
    check=check,
    plan=articulate,
)
