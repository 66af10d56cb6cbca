"""Task families: each of the paper's three tasks as a generator of randomized instances.

An instance is the shipped scenario (as data) with its receptacle, table, objects, targets and
start drawn from the ranges below, then the whole set-up turned to any heading and moved over a
3 m square. Every range is stated with why an instance in it is one this platform can do by
construction (the same geometry as the shipped task, reached from a similar side); what the
ranges cannot rule out (the start overlapping the table, say) is checked after drawing, and the
instance drawn again: each trial reports how many draws it needed (``redraws``), none is
silently dropped. Where the platform physically cannot work in a part of the ranges that no
single range can cut out (the table too near the opened door's handle for the platform to stand
there), a family states it as a :class:`Rule` on the whole instance, with the reach search's
evidence, and draws such instances again the same way.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from uamkit.campaign.scene_edit import Raw, move_scene, named
from uamkit.errors import ScenarioError, UamkitError
from uamkit.models.scene import SceneObject
from uamkit.planning.reach import GoalReach, goal_reach
from uamkit.scenario import parse_scenario, scenario_path
from uamkit.tasks.reach import relaxed_problem
from uamkit.tasks.runner import check_task, robot_platform
from uamkit.tasks.scene import initial_scene
from uamkit.tasks.steps import ArticulateStep, GraspStep, TaskSpec

MAX_DRAWS = 50  # an instance that is not sensible after this many draws is an error


@dataclass(frozen=True)
class Range:
    """One varied parameter: uniform on [low, high] (``unit``), and why that range."""

    low: float
    high: float
    unit: str
    why: str


@dataclass(frozen=True)
class Rule:
    """A condition on a whole drawn instance, where the platform physically cannot work in a
    part of the ranges no single range can cut out: ``holds`` on the parsed task; ``why``
    says what the platform cannot do there and how that was shown."""

    name: str
    why: str
    holds: Callable[[TaskSpec], bool]


@dataclass(frozen=True)
class Instance:
    """A drawn scenario (as data), the parameters it was drawn with, and the redraws needed."""

    raw: Raw
    params: dict[str, float]
    redraws: int = 0
    ruled_out: int = 0  # of the redraws, those a family's rule excluded


PI = math.pi
SCENE = {
    "scene_yaw_rad": Range(-PI, PI, "rad", "any heading of the whole set-up"),
    "scene_x_m": Range(-1.5, 1.5, "m", "anywhere in a 3 m square (the floor moves with it)"),
    "scene_y_m": Range(-1.5, 1.5, "m", "anywhere in a 3 m square (the floor moves with it)"),
}


def _draw(rng: np.random.Generator, ranges: dict[str, Range]) -> dict[str, float]:
    return {k: float(rng.uniform(r.low, r.high)) for k, r in ranges.items()}


def _put(raw: Raw, obj: str, position: list[float], yaw: float | None = None) -> None:
    o = named(raw["objects"], obj, "object", "family")
    o["position"] = [float(v) for v in position]
    if yaw is not None:
        o["rpy"] = [0.0, 0.0, float(yaw)]


def _on_table(p: dict[str, float], table: str, dx: str, dy: str) -> tuple[float, float]:
    """A point (dx, dy) of the table's top frame, in the scene."""
    c, s = math.cos(p[f"{table}_yaw_rad"]), math.sin(p[f"{table}_yaw_rad"])
    x, y = p[f"{table}_x_m"], p[f"{table}_y_m"]
    return x + c * p[dx] - s * p[dy], y + s * p[dx] + c * p[dy]


def _stand(raw: Raw, height: float, cabinet_x: float, offset: float, yaw: float = 0.0) -> None:
    """The stand under the cabinet: ``height`` tall, ``offset`` behind its origin, turned with it."""
    stand = named(raw["obstacles"], "cabinet_stand", "obstacle", "family")
    stand["box"] = [stand["box"][0], stand["box"][1], float(height)]
    stand["position"] = [cabinet_x + offset * math.cos(yaw), offset * math.sin(yaw), 0.5 * height]
    stand["rpy"] = [0.0, 0.0, float(yaw)]


def _start(raw: Raw, p: dict[str, float]) -> None:
    raw.setdefault("robot", {})["start"] = {
        "base_x": p["start_x_m"],
        "base_y": p["start_y_m"],
        "base_z": p["start_z_m"],
    }


DRAWER = {
    **SCENE,
    "cabinet_height_m": Range(0.35, 0.85, "m", "the stand under the chest: its top 0.57-1.07 m up"),
    "cabinet_yaw_rad": Range(-0.5, 0.5, "rad", "the chest turned up to 29 deg toward the table"),
    "drawer_opening_m": Range(
        0.20, 0.32, "m", "open enough for the gripper around the 30 mm toy; 0.32 m is the stop"
    ),
    "toy_target_x_frac": Range(
        0.0, 1.0, "", "from 5 cm behind the drawer front to 7 cm before the carcass front"
    ),
    "toy_target_y_m": Range(-0.14, 0.14, "m", "the drawer's inner width less the toy and fingers"),
    "table_x_m": Range(1.6, 2.3, "m", "the table beside the chest, never overlapping it"),
    "table_y_m": Range(0.8, 1.4, "m", "the table beside the chest, never overlapping it"),
    "table_yaw_rad": Range(-PI, PI, "rad", "any table heading (the toy is grasped from above)"),
    "toy_dx_m": Range(-0.25, 0.25, "m", "on the 0.8 m x 0.6 m top, 15 cm from its edges"),
    "toy_dy_m": Range(-0.15, 0.15, "m", "on the 0.8 m x 0.6 m top, 15 cm from its edges"),
    "toy_yaw_rad": Range(-PI, PI, "rad", "a square toy grasped from above: any yaw"),
    "start_x_m": Range(1.8, 2.8, "m", "in front of the chest and the table, as shipped"),
    "start_y_m": Range(-0.6, 0.6, "m", "in front of the chest and the table, as shipped"),
    "start_z_m": Range(0.9, 1.5, "m", "hovering 0.9-1.5 m up"),
}


# the toy put anywhere on the open drawer's floor
DRAWER_ANYWHERE = {
    k: r for k, r in DRAWER.items() if k not in ("toy_target_x_frac", "toy_target_y_m")
}


def _drawer(p: dict[str, float]) -> Raw:
    raw = _shipped("drawer")
    h = p["cabinet_height_m"]
    _put(raw, "cabinet", [1.0, 0.0, h], p["cabinet_yaw_rad"])
    _stand(raw, h, 1.0, -0.04, p["cabinet_yaw_rad"])
    o = p["drawer_opening_m"]
    named(raw["steps"], "open the drawer", "step", "family")["value"] = o
    place = named(raw["steps"], "drop the toy into the drawer", "step", "family")
    if "toy_target_x_frac" in p:
        x = -0.05 - p["toy_target_x_frac"] * (o - 0.12)  # the drawer's part outside the chest
        place["position"] = [x, p["toy_target_y_m"], place["position"][2]]
    else:
        for key in ("position", "rpy", "into", "link"):
            place.pop(key, None)
        place["on"] = "cabinet/drawer"
    _put(raw, "table", [p["table_x_m"], p["table_y_m"], 0.0], p["table_yaw_rad"])
    tx, ty = _on_table(p, "table", "toy_dx_m", "toy_dy_m")
    _put(raw, "toy", [tx, ty, 0.70], p["table_yaw_rad"] + p["toy_yaw_rad"])
    _start(raw, p)
    return raw


CABINET = {
    **SCENE,
    "cabinet_height_m": Range(
        0.3, 0.8, "m", "the stand under the cabinet: its shelf 0.56-1.06 m up"
    ),
    "door_angle_rad": Range(
        -1.57, -1.25, "rad", "the door open 72-90 deg: wide enough to reach the shelf past it"
    ),
    "table_side": Range(
        -1.0,
        1.0,
        "",
        "the side of the cabinet the table stands on: the far side (< 0) or the door's swing "
        "side (>= 0), beyond the open door's sweep (it reaches 0.74 m out)",
    ),
    "table_x_m": Range(1.7, 2.3, "m", "the table beside the cabinet, never overlapping it"),
    "table_y_m": Range(0.8, 1.4, "m", "the table's distance to that side, clear of the door"),
    "table_yaw_rad": Range(-0.6, 0.6, "rad", "the table's long edge roughly toward the robot"),
    "toy_dx_m": Range(0.28, 0.36, "m", "at the table's +x edge: the toy is grasped from its side"),
    "toy_dy_m": Range(-0.2, 0.2, "m", "along that edge"),
    "toy_yaw_rad": Range(-0.3, 0.3, "rad", "its grasp side facing off the table, within 17 deg"),
    "start_x_m": Range(1.8, 2.8, "m", "in front of the cabinet and the table"),
    "start_y_m": Range(-0.8, 0.8, "m", "anywhere in front (clear of the tables: drawn again)"),
    "start_z_m": Range(0.9, 1.5, "m", "hovering 0.9-1.5 m up"),
}
# the toy put at one point of the shelf, drawn over all of it
CABINET_POINTS = {
    **CABINET,
    "shelf_x_m": Range(0.03, 0.17, "m", "3-17 cm in from the carcass front (the shelf's depth)"),
    "shelf_y_m": Range(
        -0.207, 0.207, "m", "the shelf's whole inner width less the toy's footprint"
    ),
    "shelf_yaw_rad": Range(-0.4, 0.4, "rad", "the toy standing up to 23 deg turned"),
}


def _cabinet(p: dict[str, float]) -> Raw:
    """The cabinet task, the toy put anywhere on the shelf (``on``) or, where ``p`` draws
    one, at a point of it."""
    raw = _shipped("cabinet")
    h = p["cabinet_height_m"]
    _put(raw, "cabinet", [1.0, 0.0, h])
    _stand(raw, h, 1.0, -0.04)
    named(raw["steps"], "open the door", "step", "family")["value"] = p["door_angle_rad"]
    place = named(raw["steps"], "put the toy into the cabinet", "step", "family")
    for key in ("position", "rpy", "into", "link"):
        place.pop(key, None)
    if "shelf_x_m" in p:
        place |= {
            "into": "cabinet",
            "link": "carcass",
            "position": [p["shelf_x_m"], p["shelf_y_m"], SHELF_TARGET_Z_M],
            "rpy": [0.0, 0.0, p["shelf_yaw_rad"]],
        }
    else:
        place["on"] = "cabinet/shelf"
    side = 1.0 if p["table_side"] >= 0.0 else -1.0
    _put(raw, "table", [p["table_x_m"], side * p["table_y_m"], 0.0], p["table_yaw_rad"])
    tx, ty = _on_table(p | {"table_y_m": side * p["table_y_m"]}, "table", "toy_dx_m", "toy_dy_m")
    _put(raw, "toy", [tx, ty, 0.70], p["table_yaw_rad"] + p["toy_yaw_rad"])
    _start(raw, p)
    return raw


SHELF_TARGET_Z_M = 0.265  # a point target's height: 5 mm above the shelf (its top at 0.26)

# Where the table stands near the opened door's handle, the platform holding the handle may
# have no room: its generators reach 0.33 m out from its centre (with their rotors), and with
# the handle less than 0.10 m above the table's top they are at the table's height. Whether it
# has room is the full reach search's verdict on holding the handle with the door open (no goal
# state clear of obstacles and within the attitude limits among 20 000 sampled: out of reach
# however the platform is flown there). The search (about 5 s a grasp) is asked only where the
# table is near: within HANDLE_ROOM_M of the handle, its top less than HANDLE_OVER_TABLE_M
# below it. Elsewhere the instance is kept unasked (the search over the cabinet's height and the
# gap, docs/campaigns/0.1.0/cabinet/handle_room.py, finds a goal state everywhere there).
HANDLE_OVER_TABLE_M = 0.15
HANDLE_ROOM_M = 0.50


def opened_cabinet(task: TaskSpec) -> tuple[SceneObject, list[GraspStep]]:
    """The cabinet with its door at the opening's goal value, and the steps that grasp its
    handle."""
    cabinet = next(o for o in task.objects if o.name == "cabinet")
    opening = next(
        s for s in task.steps if isinstance(s, ArticulateStep) and s.object == cabinet.name
    )
    grasps = [s for s in task.steps if isinstance(s, GraspStep) and s.object == cabinet.name]
    return dataclasses.replace(cabinet, q={**cabinet.q, opening.joint: opening.value}), grasps


def table_near_the_handle(task: TaskSpec) -> bool:
    """Whether the table's top is less than :data:`HANDLE_OVER_TABLE_M` below the opened door's
    handle and its footprint nearer than :data:`HANDLE_ROOM_M` to it."""
    opened, grasps = opened_cabinet(task)
    table = next(o for o in task.objects if o.name == "table")
    handle = opened.link_poses()[grasps[0].link].translation
    top = table.affordances.surfaces["top"]
    h = table.link_poses()[top.link].actInv(handle)  # the handle in the top's frame
    if h[2] - top.height >= HANDLE_OVER_TABLE_M:
        return False
    dx = max(top.lower[0] - h[0], 0.0, h[0] - top.upper[0])
    dy = max(top.lower[1] - h[1], 0.0, h[1] - top.upper[1])
    return math.hypot(dx, dy) < HANDLE_ROOM_M


def handle_holdable(task: TaskSpec) -> list[GoalReach]:
    """The full reach search's verdict on each step that grasps the cabinet's door handle (any
    of its ways, within the step's own limits) with the door at the opening's goal value, from
    the task's start scene less what the gripper can carry (the toy is elsewhere by then)."""
    opened, grasps = opened_cabinet(task)
    platform = robot_platform(task)
    start = initial_scene(task, platform).with_object(opened)
    fixed = {n: o for n, o in start.objects.items() if n not in start.movable}
    scene = dataclasses.replace(start, objects=fixed, movable=frozenset())
    verdicts = []
    for grasp in grasps:
        problem = relaxed_problem(task, platform, scene, grasp.index)
        if problem is None:
            raise UamkitError(f"step '{grasp.name}' (a grasp of the cabinet) has no relaxed goal")
        verdicts.append(goal_reach(problem))
    return verdicts


def room_at_the_handle(task: TaskSpec) -> bool:
    """Whether the platform can hold the opened door's handle where the table stands (see
    :data:`HANDLE_ROOM_M`): the table not near it, or the full reach search finding a goal
    state of holding it for every step that does."""
    if not table_near_the_handle(task):
        return True
    return all(v.reachable is not False for v in handle_holdable(task))


def table_at_the_handle(height_m: float, gap_m: float, door_rad: float = -1.41) -> TaskSpec:
    """The cabinet family's task (its ranges' middles otherwise) with the cabinet ``height_m``
    up, the door at ``door_rad`` and the table on the door's swing side, square to the cabinet,
    its near edge ``gap_m`` beyond the opened door's handle: where the rule's evidence is
    measured (``docs/campaigns/0.1.0/cabinet/handle_room.py``) and tested."""
    p = {k: (r.low + r.high) / 2 for k, r in CABINET.items()}
    p |= dict(cabinet_height_m=height_m, table_side=1.0, table_x_m=1.9, table_yaw_rad=0.0)
    p |= dict(start_x_m=2.6, start_y_m=-0.6, start_z_m=1.2, door_angle_rad=door_rad)
    far = parse_scenario(_cabinet(p | {"table_y_m": 1.4})).task
    opened, grasps = opened_cabinet(far)
    handle_y = opened.link_poses()[grasps[0].link].translation[1]
    table = next(o for o in far.objects if o.name == "table")
    half = table.affordances.surfaces["top"].upper[1]
    return parse_scenario(_cabinet(p | {"table_y_m": handle_y + gap_m + half})).task


CABINET_RULES = (
    Rule(
        "room at the handle",
        "the platform can hold the opened door's handle: where the table stands within "
        f"{HANDLE_ROOM_M:.2f} m of it and its top less than {HANDLE_OVER_TABLE_M:.2f} m below "
        "it, the full reach search on holding the handle with the door at the drawn opening "
        "(20 000 states sampled) finds one clear of obstacles and within the attitude limits",
        room_at_the_handle,
    ),
)


LIGHTBULB = {
    **SCENE,
    "ceiling_height_m": Range(2.0, 2.5, "m", "a room's ceiling: the flip needs about 1 m under it"),
    "socket_x_m": Range(2.3, 2.9, "m", "beyond the table, as shipped"),
    "socket_y_m": Range(-0.4, 0.4, "m", "beyond the table, as shipped"),
    "socket_yaw_rad": Range(-PI, PI, "rad", "a round receptacle: any yaw"),
    "table_x_m": Range(1.3, 1.7, "m", "between the start and the socket"),
    "table_y_m": Range(-0.3, 0.3, "m", "between the start and the socket"),
    "table_yaw_rad": Range(-PI, PI, "rad", "any table heading (the bulb is grasped from above)"),
    "bulb_dx_m": Range(-0.25, 0.25, "m", "on the 0.8 m x 0.6 m top, 15 cm from its edges"),
    "bulb_dy_m": Range(-0.15, 0.15, "m", "on the 0.8 m x 0.6 m top, 15 cm from its edges"),
    "start_x_m": Range(0.3, 0.9, "m", "before the table, as shipped"),
    "start_y_m": Range(-0.5, 0.5, "m", "before the table, as shipped"),
    "start_z_m": Range(0.9, 1.4, "m", "hovering 0.9-1.4 m up, under the ceiling"),
}


def _lightbulb(p: dict[str, float]) -> Raw:
    raw = _shipped("lightbulb")
    h = p["ceiling_height_m"]
    _put(raw, "socket", [p["socket_x_m"], p["socket_y_m"], h], p["socket_yaw_rad"])
    ceiling = named(raw["obstacles"], "ceiling", "obstacle", "family")
    ceiling["position"] = [ceiling["position"][0], ceiling["position"][1], h + 0.01]
    _put(raw, "table", [p["table_x_m"], p["table_y_m"], 0.0], p["table_yaw_rad"])
    bx, by = _on_table(p, "table", "bulb_dx_m", "bulb_dy_m")
    _put(raw, "bulb", [bx, by, 0.70])
    _start(raw, p)
    return raw


ROOM = {
    **SCENE,
    "cupboard_door": Range(
        -1.0, 1.0, "", "the cupboard's door closed (< 0) or open at cupboard_door_rad (>= 0)"
    ),
    "cupboard_door_rad": Range(
        -1.57, -0.9, "rad", "an open door: 52-90 deg (the cabinet task opens it to 90)"
    ),
    "chest_drawer": Range(
        0.0, 1.0, "", "the chest's drawer closed (< 0.75) or open at 0.30 m (>= 0.75)"
    ),
    "table_x_m": Range(1.7, 2.1, "m", "the toys' table beside the chest, as in the drawer task"),
    "table_y_m": Range(2.1, 2.5, "m", "the toys' table beside the chest, as in the drawer task"),
    "table_yaw_rad": Range(-0.5, 0.5, "rad", "the table turned up to 29 deg"),
    "toy_dx_m": Range(-0.25, -0.05, "m", "one toy on each half of the top, 15 cm from its edges"),
    "toy_dy_m": Range(-0.15, 0.15, "m", "15 cm from the top's edges"),
    "block_dx_m": Range(0.05, 0.25, "m", "one toy on each half of the top, 15 cm from its edges"),
    "block_dy_m": Range(-0.15, 0.15, "m", "15 cm from the top's edges"),
    "bench_x_m": Range(1.4, 1.8, "m", "the bulb's table between the two cabinets"),
    "bench_y_m": Range(-0.2, 0.2, "m", "the bulb's table between the two cabinets"),
    "bench_yaw_rad": Range(-0.5, 0.5, "rad", "turned up to 29 deg, clear of the cupboard's door"),
    "bulb_dx_m": Range(-0.25, 0.25, "m", "on the 0.8 m x 0.6 m top, 15 cm from its edges"),
    "bulb_dy_m": Range(-0.15, 0.15, "m", "on the 0.8 m x 0.6 m top, 15 cm from its edges"),
    "socket_dx_m": Range(0.9, 1.3, "m", "beyond the bulb's table, as in the light-bulb task"),
    "socket_y_m": Range(-0.3, 0.3, "m", "beyond the bulb's table, as in the light-bulb task"),
    "start_x_m": Range(2.0, 2.4, "m", "between the tables, facing the cabinets"),
    "start_y_m": Range(0.6, 1.2, "m", "between the tables, facing the cabinets"),
    "start_z_m": Range(0.9, 1.3, "m", "hovering 0.9-1.3 m up, under the ceiling"),
}


def _room(p: dict[str, float]) -> Raw:
    """The room: both toys into the chest, the bulb installed, every door and drawer closed,
    the cupboard and the chest starting closed or open."""
    raw = _shipped("room")
    door = p["cupboard_door_rad"] if p["cupboard_door"] >= 0.0 else 0.0
    named(raw["objects"], "cupboard", "object", "family")["joints"] = {"door_joint": door}
    drawer = 0.30 if p["chest_drawer"] >= 0.75 else 0.0
    named(raw["objects"], "chest", "object", "family")["joints"] = {"drawer_joint": drawer}
    _put(raw, "table", [p["table_x_m"], p["table_y_m"], 0.0], p["table_yaw_rad"])
    for toy in ("toy", "block"):
        x, y = _on_table(p, "table", f"{toy}_dx_m", f"{toy}_dy_m")
        _put(raw, toy, [x, y, 0.70], p["table_yaw_rad"])
    bench = {"bench_x_m": p["bench_x_m"], "bench_y_m": p["bench_y_m"]}
    _put(raw, "bench", [*bench.values(), 0.0], p["bench_yaw_rad"])
    bx, by = _on_table(p, "bench", "bulb_dx_m", "bulb_dy_m")
    _put(raw, "bulb", [bx, by, 0.70])
    _put(raw, "socket", [p["bench_x_m"] + p["socket_dx_m"], p["socket_y_m"], 2.2])
    _start(raw, p)
    return raw


def _shipped(name: str) -> Raw:
    return tomllib.loads(scenario_path(name).read_text())


@dataclass(frozen=True)
class Family:
    """A task family: its ranges and how an instance is built from drawn parameters."""

    name: str
    description: str
    ranges: dict[str, Range]
    build: Callable[[dict[str, float]], Raw]
    rules: tuple[Rule, ...] = ()

    def sample(self, rng: np.random.Generator, obstacles: int = 0) -> Instance:
        """A sensible instance (drawn again while it is not; ``redraws`` counts how often),
        with ``obstacles`` extra boxes (:data:`CLUTTER`) in the set-up."""

        def draw() -> tuple[Raw, dict[str, float]]:
            p = _draw(rng, self.ranges)
            built = self.build(p)
            p |= _clutter(built, rng, obstacles)
            raw = move_scene(built, p["scene_yaw_rad"], (p["scene_x_m"], p["scene_y_m"]))
            raw["name"] = f"{self.name}_instance"
            return raw, p

        return first_sensible(draw, f"family '{self.name}'", self.rules)


# optional extra obstacles ("clutter"): upright boxes standing on the floor of the set-up
CLUTTER = {
    "x_m": Range(0.0, 3.0, "m", "over the set-up (the shipped scenes span x 0.5-2.6 m)"),
    "y_m": Range(-1.5, 1.5, "m", "over the set-up"),
    "yaw_rad": Range(-PI, PI, "rad", "any heading"),
    "size_x_m": Range(0.1, 0.4, "m", "a post, a crate or a chair"),
    "size_y_m": Range(0.1, 0.4, "m", "a post, a crate or a chair"),
    "height_m": Range(0.3, 1.5, "m", "from a stool to a shelf"),
}
CLUTTER_KEEP_OUT_M = 0.6  # no box within this (horizontally) of an object or the start


def _clutter(raw: Raw, rng: np.random.Generator, n: int) -> dict[str, float]:
    """Add ``n`` boxes that keep out of the objects' and the start's way; their parameters."""
    start = raw.get("robot", {}).get("start", {})
    keep = [np.asarray(o["position"][:2], dtype=float) for o in raw.get("objects", [])]
    keep.append(np.array([start.get("base_x", 0.0), start.get("base_y", 0.0)]))
    params: dict[str, float] = {}
    for k in range(n):
        for _ in range(MAX_DRAWS):
            b = _draw(rng, CLUTTER)
            xy = np.array([b["x_m"], b["y_m"]])
            if min(float(np.linalg.norm(xy - q)) for q in keep) >= CLUTTER_KEEP_OUT_M:
                break
        raw.setdefault("obstacles", []).append(
            {
                "name": f"clutter_{k}",
                "box": [b["size_x_m"], b["size_y_m"], b["height_m"]],
                "position": [b["x_m"], b["y_m"], 0.5 * b["height_m"]],
                "rpy": [0.0, 0.0, b["yaw_rad"]],
                "color": [0.45, 0.35, 0.3, 1.0],
            }
        )
        keep.append(xy)
        params |= {f"clutter_{k}_{key}": v for key, v in b.items()}
    return params


def first_sensible(
    draw: Callable[[], tuple[Raw, dict[str, Any]]], what: str, rules: tuple[Rule, ...] = ()
) -> Instance:
    """The first of ``draw()``'s instances that is :func:`sensible` and keeps every rule, with
    the redraws counted (and of them, those a rule excluded)."""
    ruled_out = 0
    for k in range(MAX_DRAWS):
        raw, params = draw()
        task = sensible_task(raw)
        if task is None:
            continue
        if all(rule.holds(task) for rule in rules):
            return Instance(raw, params, k, ruled_out)
        ruled_out += 1
    raise UamkitError(f"{what}: no sensible instance in {MAX_DRAWS} draws")


def sensible_task(raw: Raw) -> TaskSpec | None:
    """The instance's task where it is a valid scenario whose start is within the limits and
    collision-free, else None."""
    try:
        task = parse_scenario(raw).task
        check_task(task, robot_platform(task))
    except ScenarioError:
        return None
    return task


def sensible(raw: Raw) -> bool:
    """The instance is a valid scenario whose start is within the limits and collision-free."""
    return sensible_task(raw) is not None


FAMILIES: dict[str, Family] = {
    "drawer": Family(
        "drawer", "open a drawer, put a toy from the table into it, close it", DRAWER, _drawer
    ),
    "drawer_anywhere": Family(
        "drawer_anywhere",
        "open a drawer, put a toy from the table anywhere in it, close it",
        DRAWER_ANYWHERE,
        _drawer,
    ),
    "cabinet": Family(
        "cabinet",
        "open a cabinet door, put a toy anywhere on its shelf, close the door",
        CABINET,
        _cabinet,
        CABINET_RULES,
    ),
    "cabinet_points": Family(
        "cabinet_points",
        "open a cabinet door, put a toy at a point of its shelf, close the door",
        CABINET_POINTS,
        _cabinet,
        CABINET_RULES,
    ),
    "lightbulb": Family(
        "lightbulb",
        "pick a bulb from a table, flip, install it in a ceiling socket",
        LIGHTBULB,
        _lightbulb,
    ),
    "room": Family(
        "room",
        "goals only: two toys into a chest, a bulb installed, a cupboard and the chest closed",
        ROOM,
        _room,
    ),
}


def family(name: str) -> Family:
    """The family called ``name``."""
    if name not in FAMILIES:
        raise ScenarioError(f"unknown family '{name}'; families are: {', '.join(FAMILIES)}")
    return FAMILIES[name]


def describe_rules(fam: Family) -> list[dict[str, str]]:
    """The family's rules as rows (for the documentation and ``campaign.json``)."""
    return [{"rule": r.name, "why": r.why} for r in fam.rules]


def describe(fam: Family) -> list[dict[str, Any]]:
    """The family's ranges as rows (for the documentation and ``campaign.json``)."""
    return [
        {"parameter": k, "low": r.low, "high": r.high, "unit": r.unit, "why": r.why}
        for k, r in fam.ranges.items()
    ]
