"""place: put the carried object at a pose (on a surface or inside a container), let go, back off.

The pose is of the object's root frame (where it stands), in the world or in a link of the
receiving object (``into`` and ``link``); without ``rpy`` the object ends upright at any yaw.
Instead of one pose, a ``region`` (a box for the root, and a yaw interval or any yaw) lets the
optimizer choose where, with the path; ``on`` a surface the receiving object declares
(:mod:`uamkit.models.affordances`) is the region of that surface where the object's footprint
fits. The object may come within 2 mm of the receiving object, never into it; everything else
keeps the safety distance, objects already put there included (the verifier checks both).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from uamkit.errors import ScenarioError
from uamkit.models.meshes import mesh_bounds
from uamkit.models.scene import SceneObject, object_link
from uamkit.models.tree import Geometry, KinematicTree
from uamkit.planning.goals import AxisGoal, Goal, PoseGoal, PositionGoal, Region, RegionGoal
from uamkit.planning.problem import PlannerOptions
from uamkit.tasks.actions.base import ActionContext, StepOutcome, held_frame, plan_segment
from uamkit.tasks.actions.release import let_go
from uamkit.tasks.actions.spec import RETREAT_KEY, Action, Holding, StepReader
from uamkit.tasks.scene import Scene
from uamkit.tasks.steps import InsertStep, PlaceRegion, PlaceStep, TaskSpec
from uamkit.typed_config import Key, Keys

PLACE_CLEARANCE_M = 0.002


def place(ctx: ActionContext, scene: Scene, step: PlaceStep) -> StepOutcome:
    """Carry the held object to its target, release it there and retreat."""
    if scene.held is None or scene.held.obj.name != step.object:
        raise ScenarioError(
            f"step '{step.name}': placing '{step.object}' needs it picked up first (a grasp step)"
        )
    goals = place_goals(scene, step)
    obj = scene.held.obj
    pair_safety: dict[frozenset[str], float] = {}
    if step.into is not None:
        into = scene.objects[step.into]
        held_links = [object_link(obj.name, l.name) for l in obj.tree.links if l.collisions]
        for l in into.tree.links:
            for k in range(len(l.collisions)):
                for h in held_links:
                    pair_safety[frozenset((h, f"{object_link(into.name, l.name)}_{k}"))] = (
                        PLACE_CLEARANCE_M
                    )
    segment, scene = plan_segment(
        ctx, scene, goals, name=f"{step.name}: carry", pair_safety=pair_safety, step_goal=True
    )
    on = (step.into, step.into_link) if step.into and step.into_link else None
    return let_go(ctx, scene, (segment,), step.retreat_m, step.name, on)


PLACE_TOLERANCE_M = 0.005
PLACE_ROTATION_TOLERANCE_RAD = 0.05
UPRIGHT_TOLERANCE_RAD = 0.03


def place_goals(scene: Scene, step: PlaceStep) -> list[Goal]:
    """The carried object's root at the step's target: a pose, a point (upright, any yaw)
    or anywhere in a region (upright, the yaw within its interval or free); in the world or
    in ``into``'s ``into_link``."""
    if scene.held is None or scene.held.obj.name != step.object:
        raise ScenarioError(
            f"step '{step.name}': placing '{step.object}' needs it picked up first (a grasp step)"
        )
    obj = scene.held.obj
    X_ref = None
    if step.into is not None and step.into_link is not None:
        X_ref = scene.objects[step.into].link_poses()[step.into_link]
    frame = held_frame(scene, obj.tree.root, step.name)
    label = obj.name
    if step.region is not None:
        r = step.region
        lo_yaw, hi_yaw = r.yaw if r.yaw is not None else (-math.pi, math.pi)
        lower = np.array([*r.lower, 0.0, 0.0, lo_yaw])
        upper = np.array([*r.upper, 0.0, 0.0, hi_yaw])
        region = Region(pin.SE3.Identity() if X_ref is None else X_ref, lower, upper)
        where = f" {r.label}" if r.label else ""
        return [
            RegionGoal(
                frame,
                (region,),
                PLACE_TOLERANCE_M,
                UPRIGHT_TOLERANCE_RAD,
                name=f"{label} anywhere{where} in [{_fmt(r.lower)}, {_fmt(r.upper)}]",
            )
        ]
    target = step.target
    if target is None:
        raise ScenarioError(f"step '{step.name}': a placement needs a target pose or a region")
    if target.rpy is None:  # upright, any yaw
        p = target.position if X_ref is None else X_ref.act(target.position)
        return [
            PositionGoal(frame, p, PLACE_TOLERANCE_M, name=f"{label} at {p.round(3).tolist()}"),
            AxisGoal(frame, name=f"{label} upright"),
        ]
    X = target.se3() if X_ref is None else X_ref * target.se3()
    return [
        PoseGoal(
            frame,
            X,
            PLACE_TOLERANCE_M,
            PLACE_ROTATION_TOLERANCE_RAD,
            name=f"{label} at {X.translation.round(3).tolist()}",
        )
    ]


def _fmt(v: Sequence[float]) -> str:
    return ", ".join(f"{x:.3g}" for x in v)


def footprint_radius(tree: KinematicTree) -> float:
    """How far the object's collision shapes reach horizontally from its root's z axis, at any
    yaw (a box's corners, a sphere's or cylinder's rim; a mesh's bounding box)."""
    poses = tree.link_poses({}, pin.SE3.Identity())
    reach = 0.0
    for link in tree.links:
        for g in link.collisions:
            X = poses[link.name] * g.origin
            for corner in _corners(g):
                p = X.act(corner)
                reach = max(reach, float(np.hypot(p[0], p[1])))
    return reach


def _corners(g: Geometry) -> np.ndarray:
    """The corners of a shape's bounding box in its own frame."""
    if g.kind == "box":
        h = 0.5 * np.asarray(g.size)
    elif g.kind == "sphere":
        h = np.full(3, g.size[0])
    elif g.kind == "cylinder":
        h = np.array([g.size[0], g.size[0], 0.5 * g.size[1]])
    else:
        lo, hi = mesh_bounds(g.mesh_path or "", g.size)
        return np.array(
            [[a, b, c] for a in (lo[0], hi[0]) for b in (lo[1], hi[1]) for c in (lo[2], hi[2])]
        )
    return np.array(
        [[a, b, c] for a in (-h[0], h[0]) for b in (-h[1], h[1]) for c in (-h[2], h[2])]
    )


def surface_region(
    into: SceneObject, surface: str, held: KinematicTree, step: str
) -> tuple[str, PlaceRegion]:
    """``into``'s surface ``surface`` as a placement region for ``held``'s root: its extent
    less the held object's footprint and the placement clearance, just above its height;
    and the link it is in. Raises where the object has no such surface or the footprint does
    not fit on it."""
    surfaces = into.affordances.surfaces
    if surface not in surfaces:
        raise ScenarioError(
            f"step '{step}': '{into.name}' declares no surface '{surface}'; its surfaces: "
            f"{', '.join(surfaces) or '(none: declare them in the model sidecar, see uamkit.models.affordances)'}"
        )
    s = surfaces[surface]
    r = footprint_radius(held) + PLACE_CLEARANCE_M
    lower = (s.lower[0] + r, s.lower[1] + r, s.height + 0.5 * PLACE_TOLERANCE_M)
    upper = (s.upper[0] - r, s.upper[1] - r, s.height + 1.5 * PLACE_TOLERANCE_M)
    if lower[0] > upper[0] or lower[1] > upper[1]:
        raise ScenarioError(
            f"step '{step}': '{held.name}' ({2 * r * 1000:.0f} mm across at any yaw, with "
            f"clearance) does not fit on {into.name}/{surface} "
            f"({(s.upper[0] - s.lower[0]) * 1000:.0f} x {(s.upper[1] - s.lower[1]) * 1000:.0f} mm)"
        )
    return s.link, PlaceRegion(lower, upper, None, f"on {into.name}/{surface}")


def read(r: StepReader, k: int, name: str, planner: PlannerOptions) -> PlaceStep:
    t, where, ctx = r.t, r.where, r.ctx
    o = r.object("object")
    given = [key for key in ("position", "region", "on") if key in t]
    if len(given) != 1:
        raise ctx.fail(
            where,
            "a placement needs exactly one of 'position' (with 'rpy' or not), 'region' = "
            "{ lower = [x, y, z], upper = [x, y, z], yaw = [lo, hi] } or 'on' = "
            f'"object/surface"; got {", ".join(given) or "none"}',
        )
    if "rpy" in t and "position" not in t:
        raise ctx.fail(f"{where}.rpy", "'rpy' goes with 'position'")
    if "on" in t:
        for key in ("into", "link"):
            if key in t:
                raise ctx.fail(f"{where}.{key}", "'on' names the object and surface already")
        holder, (link, region) = place_surface(r, o)
        return PlaceStep(k, name, o.name, None, holder, link, r.retreat(), region, planner=planner)
    into_name = r.object("into").name if "into" in t else None
    into_link = None
    if "link" in t:
        if into_name is None:
            raise ctx.fail(f"{where}.link", "'link' names a link of 'into'; give 'into' too")
        into_link = r.link(r.objects[into_name], "link")
    into = into_name
    if "region" in t:
        placed = place_region(r)
        return PlaceStep(
            k, name, o.name, None, into, into_link, r.retreat(), placed, planner=planner
        )
    target = ctx.pose({key: t[key] for key in ("position", "rpy") if key in t}, where)
    return PlaceStep(k, name, o.name, target, into, into_link, r.retreat(), planner=planner)


PLACE_REGION_KEYS = Keys(
    '[[steps]] action = "place": region',
    "A box for the placed object's root, in the world or in `into`'s `link`, and its yaw.",
    (
        Key("lower", "[x, y, z] (m)", "the box's lower corner", required=True),
        Key("upper", "[x, y, z] (m)", "the box's upper corner", required=True),
        Key("yaw", "[lo, hi] (rad)", "the yaw interval about the vertical", "any yaw"),
    ),
)


def place_region(r: StepReader) -> PlaceRegion:
    """A placement's ``region`` table."""
    ctx, at = r.ctx, f"{r.where}.region"
    t = ctx.table(r.t["region"], at)
    ctx.keys(t, at, PLACE_REGION_KEYS)
    lo = ctx.vector(t["lower"], f"{at}.lower")
    hi = ctx.vector(t["upper"], f"{at}.upper")
    yaw = None
    if "yaw" in t:
        y = ctx.vector(t["yaw"], f"{at}.yaw", 2)
        yaw = (float(y[0]), float(y[1]))
    try:
        return PlaceRegion(
            (float(lo[0]), float(lo[1]), float(lo[2])),
            (float(hi[0]), float(hi[1]), float(hi[2])),
            yaw,
        )
    except ScenarioError as exc:
        raise ctx.fail(at, str(exc)) from None


def place_surface(r: StepReader, o: SceneObject) -> tuple[str, tuple[str, PlaceRegion]]:
    """A placement's ``on = "object/surface"``: the object and the surface's region."""
    ctx, at = r.ctx, f"{r.where}.on"
    value = ctx.string(r.t["on"], at)
    obj_name, _, surface = value.partition("/")
    into = r.object_named(obj_name, at)
    try:
        return into.name, surface_region(into, surface, o.tree, r.t.get("name", ""))
    except ScenarioError as exc:
        raise ctx.fail(at, str(exc)) from None


def check(holding: Holding, task: TaskSpec, step: PlaceStep | InsertStep, where: str) -> None:
    """What is put down must be what is carried (a placement or an insertion)."""
    if holding.name != step.object or holding.articulated:
        raise ScenarioError(
            f"{where}: {step.action} '{step.object}' needs it picked up first "
            f"(the gripper holds {holding.name or 'nothing'})"
        )
    holding.name = None


ACTION = Action(
    "place",
    PlaceStep,
    keys=Keys(
        '[[steps]] action = "place"',
        "Put the carried object down (exactly one of `position`, `region` or `on`), let go and "
        "back off.",
        (
            Key("object", "an object's name", "the carried object", required=True),
            Key("position", "[x, y, z] (m)", "where its root goes (in `into`'s `link` if given)"),
            Key(
                "rpy",
                "[roll, pitch, yaw] (rad)",
                "its orientation, with `position`",
                "upright, any yaw",
            ),
            Key(
                "region",
                "{ lower, upper, yaw }",
                "anywhere in this box (and yaw interval) the optimizer chooses",
            ),
            Key(
                "on",
                '"object/surface"',
                "anywhere on a surface the object declares where the footprint fits",
            ),
            Key("into", "an object's name", "the object it is put in or on (the frame's owner)"),
            Key("link", "a link of `into`", "the frame `position` or `region` is given in"),
            RETREAT_KEY,
        ),
    ),
    read=read,
    check=check,
    plan=place,
    tables=(PLACE_REGION_KEYS,),
)
