"""goto: bring the TCP, the body frame, or a frame of the carried object to a pose."""

from __future__ import annotations

import numpy as np

from uamkit.errors import ScenarioError
from uamkit.models.platform import BASE_LINK, TCP_FRAME
from uamkit.planning.goals import Goal, PoseGoal, PositionGoal
from uamkit.planning.problem import PlannerOptions
from uamkit.tasks.actions.base import ActionContext, StepOutcome, held_frame, plan_segment
from uamkit.tasks.actions.spec import Action, Holding, StepReader
from uamkit.tasks.scene import Scene
from uamkit.tasks.steps import GotoStep, TaskSpec
from uamkit.typed_config import Key, Keys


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


RELATIVE_KEYS = Keys(
    '[[steps]] action = "goto": relative_to',
    "The frame a goto's pose is given in.",
    (
        Key("object", "an object's name", "the object", required=True),
        Key("link", "a link of it", "the link whose frame it is", required=True),
    ),
)


def read(r: StepReader, k: int, name: str, planner: PlannerOptions) -> GotoStep:
    ctx, t, where = r.ctx, r.t, r.where
    frames = [f for f in ("tcp", "base", "held") if f in t]
    if len(frames) != 1:
        raise ctx.fail(
            where,
            "goto needs exactly one of 'tcp', 'base' or 'held' = { position = [...], rpy = [...] }",
        )
    frame = frames[0]
    raw_target = dict(ctx.table(t[frame], f"{where}.{frame}"))
    link = None
    if frame == "held":
        if "link" not in raw_target:
            raise ctx.fail(f"{where}.held", "missing 'link' (the frame of the held object to move)")
        link = ctx.string(raw_target.pop("link"), f"{where}.held.link")
    rel = None
    if "relative_to" in t:
        at = f"{where}.relative_to"
        rt = ctx.table(t["relative_to"], at)
        ctx.keys(rt, at, RELATIVE_KEYS)
        ro = r.object_named(ctx.string(rt["object"], f"{at}.object"), f"{at}.object")
        rel = (ro.name, r.link_of(ro, rt["link"], f"{at}.link"))
    target = ctx.pose(raw_target, f"{where}.{frame}")
    return GotoStep(k, name, frame, target, link, rel, planner=planner)


def check(holding: Holding, task: TaskSpec, step: GotoStep, where: str) -> None:
    """A goto drags no articulated object along; moving a held frame needs something held."""
    if holding.name is not None and holding.articulated:
        raise ScenarioError(
            f"{where}: goto while holding the articulated '{holding.name}'; release it first"
        )
    if step.frame == "held" and holding.name is None:
        raise ScenarioError(f"{where}: goto with 'held' needs a carried object")


ACTION = Action(
    "goto",
    GotoStep,
    keys=Keys(
        '[[steps]] action = "goto"',
        "Fly a frame to a pose: the TCP, the flying base or a frame of the carried object "
        "(exactly one of `tcp`, `base`, `held`).",
        (
            Key("tcp", "a pose { position, rpy }", "where the TCP goes"),
            Key("base", "a pose { position, rpy }", "where the flying base goes"),
            Key(
                "held",
                "a pose with `link` { link, position, rpy }",
                "where the carried object's frame `link` goes",
            ),
            Key(
                "relative_to",
                "{ object, link }",
                "the pose is in this link's frame",
                "the world",
            ),
        ),
    ),
    read=read,
    check=check,
    plan=goto,
    tables=(RELATIVE_KEYS,),
)
