"""The scene as the task planner sees it: a PDDL domain and problem, solved by Fast Downward.

The abstraction follows the authors' AKR line of work (Jiao et al., IROS 2021; the AKR-PDDL
domain): what matters to the order of the steps is which things rest where, which joints are
open, and what the gripper holds. Reaching inside a container needs its joint at a value
that gives access; the gripper holds one thing at a time; a joint is moved while its handle
is held; something carried must be put down (or installed) before a handle can be taken.

Symbols (lower case, so that PDDL's case-folding cannot confuse them):

- ``thing``: a free object (``toy``); ``grasp``: one of its grasp frames (``toy__grasp``)
- ``spot``: a declared surface (``cabinet__shelf``), or where a thing starts if that is on
  none (``toy__start``); ``container``: what "inside" means (``in__cabinet__compartment``),
  each spot in exactly one (a surface outside every container is its own, ``on__table__top``)
- ``joint``: a joint a hand moves (``cabinet__door_joint``), and ``free``, the joint of the
  containers that need none, always open; ``value``: a value of one joint
  (``cabinet__door_joint__open``, ``...__closed``, ``...__at_0_15``)
- ``receptacle``: a frame things are fed into (``socket__receptacle``)

Every action's feasibility in space is assumed (an ``ok-...`` fact in the initial state) until
its motion fails: then the task planner removes that fact (:meth:`Abstraction.blocker`) and
plans again, so that Fast Downward searches around what the geometry forbids. Unified
Planning (``unified-planning``, ``up-fast-downward``) runs Fast Downward as a separate program
(Fast Downward is GPL-3; uamkit only calls it).
"""

from __future__ import annotations

import functools
import math
import re
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from uamkit.errors import ScenarioError, UamkitError
from uamkit.models.affordances import Surface
from uamkit.models.scene import SceneObject
from uamkit.planning.problem import PlannerOptions
from uamkit.tasks.actions.place import surface_region
from uamkit.tasks.goals import GoalSet, Hover, Inside, Installed, JointAt, On, joint_values
from uamkit.tasks.scene import Scene
from uamkit.tasks.steps import (
    ArticulateStep,
    GotoStep,
    GraspStep,
    InsertStep,
    PlaceStep,
    PoseTarget,
    ReleaseStep,
    Step,
)

DOMAIN = """\
(define (domain uamkit)
  (:requirements :strips :typing :action-costs)
  (:types thing grasp spot container joint value receptacle)
  (:predicates
    (hand-empty) (holding ?o - thing ?g - grasp) (on-handle ?j - joint)
    (at ?o - thing ?p - spot) (in ?o - thing ?c - container)
    (installed ?o - thing ?r - receptacle)
    (jstate ?j - joint ?v - value) (gives-access ?j - joint ?v - value)
    (value-of ?v - value ?j - joint) (movable ?j - joint)
    (part-of ?p - spot ?c - container) (needs ?c - container ?j - joint)
    (grasp-of ?g - grasp ?o - thing) (suits ?g - grasp ?p - spot)
    (fits ?o - thing ?p - spot) (plugs ?o - thing ?r - receptacle)
    (ok-handle ?j - joint) (ok-move ?j - joint ?v - value) (ok-pick ?o - thing ?g - grasp)
    (ok-place ?o - thing ?g - grasp ?p - spot)
    (ok-install ?o - thing ?g - grasp ?r - receptacle))
  (:functions (total-cost) - number (put-cost ?p - spot) - number
              (pick-cost ?g - grasp) - number)
  (:action grasp-handle
    :parameters (?j - joint)
    :precondition (and (hand-empty) (movable ?j) (ok-handle ?j))
    :effect (and (on-handle ?j) (not (hand-empty)) (increase (total-cost) 100)))
  (:action let-go
    :parameters (?j - joint)
    :precondition (on-handle ?j)
    :effect (and (hand-empty) (not (on-handle ?j))))
  (:action move-joint
    :parameters (?j - joint ?from - value ?to - value)
    :precondition (and (on-handle ?j) (jstate ?j ?from) (value-of ?to ?j) (ok-move ?j ?to))
    :effect (and (jstate ?j ?to) (not (jstate ?j ?from)) (increase (total-cost) 100)))
  (:action pick
    :parameters (?o - thing ?g - grasp ?p - spot ?c - container ?j - joint ?v - value)
    :precondition (and (hand-empty) (at ?o ?p) (grasp-of ?g ?o) (part-of ?p ?c) (needs ?c ?j)
                       (jstate ?j ?v) (gives-access ?j ?v) (ok-pick ?o ?g))
    :effect (and (holding ?o ?g) (not (hand-empty)) (not (at ?o ?p)) (not (in ?o ?c))
                 (increase (total-cost) (pick-cost ?g))))
  (:action put
    :parameters (?o - thing ?g - grasp ?p - spot ?c - container ?j - joint ?v - value)
    :precondition (and (holding ?o ?g) (part-of ?p ?c) (needs ?c ?j) (jstate ?j ?v)
                       (gives-access ?j ?v) (suits ?g ?p) (fits ?o ?p) (ok-place ?o ?g ?p))
    :effect (and (at ?o ?p) (in ?o ?c) (hand-empty) (not (holding ?o ?g))
                 (increase (total-cost) (put-cost ?p))))
  (:action install
    :parameters (?o - thing ?g - grasp ?r - receptacle)
    :precondition (and (holding ?o ?g) (plugs ?o ?r) (ok-install ?o ?g ?r))
    :effect (and (installed ?o ?r) (hand-empty) (not (holding ?o ?g))
                 (increase (total-cost) 200)))
)
"""

STEP_COST = 100  # an action's cost per step it becomes (a let-go: none)
FREE = "free"  # the joint of containers that need none: always open
REST_TOLERANCE_M = 0.01  # a thing this close above a surface, within its extent, rests on it
STATE_TOLERANCE = 0.02  # a joint within this share of its range of closed (open) is closed
SIDE_COS = math.cos(math.radians(45.0))  # the approach axis's angle that tells above from side


@dataclass(frozen=True)
class Fact:
    """A ground atom: a predicate and its symbols."""

    predicate: str
    args: tuple[str, ...]

    def pddl(self) -> str:
        """As PDDL writes it."""
        return f"({self.predicate}{''.join(' ' + a for a in self.args)})"


@dataclass(frozen=True)
class SymbolicAction:
    """One action of a symbolic plan: its name and its symbols."""

    name: str
    args: tuple[str, ...]

    def __str__(self) -> str:
        return f"({self.name}{''.join(' ' + a for a in self.args)})"


@dataclass(frozen=True)
class Problem:
    """A problem of the :data:`DOMAIN`: its objects by type, its initial facts, each spot's
    cost of putting something there, and the goal (a conjunction of facts)."""

    name: str
    objects: dict[str, tuple[str, ...]]
    init: tuple[Fact, ...]
    costs: dict[tuple[str, str], int]  # (function, symbol) -> cost: put-cost, pick-cost
    goal: tuple[Fact, ...]

    def pddl(self) -> str:
        """As a PDDL problem file."""
        objects = "\n    ".join(
            f"{' '.join(names)} - {kind}" for kind, names in self.objects.items() if names
        )
        init = "\n    ".join(f.pddl() for f in self.init)
        costs = "\n    ".join(f"(= ({f} {a}) {c})" for (f, a), c in self.costs.items())
        goals = " ".join(f.pddl() for f in self.goal)
        return (
            f"(define (problem {self.name})\n  (:domain uamkit)\n"
            f"  (:objects\n    {objects})\n"
            f"  (:init\n    {init}\n    {costs}\n    (= (total-cost) 0))\n"
            f"  (:goal (and {goals}))\n  (:metric minimize (total-cost)))\n"
        )


@dataclass(frozen=True)
class _Grasp:
    obj: str
    frame: str
    approach: str  # "above", "side" or "below": where the hand comes from, the object upright
    pregrasp: float


@dataclass(frozen=True)
class _Spot:
    holder: str | None  # the object whose surface it is (None: where a thing starts)
    surface: str | None
    link: str | None
    container: str
    approach: str = "any"
    start: pin.SE3 | None = field(default=None, compare=False)  # a start spot: the root's pose


@dataclass(frozen=True)
class _Joint:
    obj: str
    joint: str
    handle: str
    values: dict[str, tuple[str, float]]  # value symbol -> (state word, value)


@dataclass(frozen=True)
class _Receptacle:
    obj: str
    frame: str
    kind: str
    depth: float
    standoff: float


def symbol(*parts: str) -> str:
    """A PDDL name from ``parts`` (lower case, letters, digits and underscores, joined by
    ``__``)."""
    return "__".join(re.sub(r"[^a-z0-9_]", "_", p.lower()) for p in parts)


def _approach(obj: SceneObject, frame: str) -> str:
    """Where a hand closing on ``frame`` of the upright ``obj`` comes from (its TCP z)."""
    z = obj.tree.link_poses({}, pin.SE3.Identity())[frame].rotation[:, 2]
    if z[2] < -SIDE_COS:
        return "above"
    return "side" if abs(z[2]) <= SIDE_COS else "below"


def _handles(obj: SceneObject, joint: str) -> list[str]:
    """The links ``joint`` moves that are named like a grasp frame (its handle, where the
    model declares none)."""
    j = next(m for m in obj.tree.moving_joints if m.name == joint)
    return [n for n in obj.tree.subtree_links(j.child) if "grasp" in n]


def _grasp_frames(obj: SceneObject) -> list[str]:
    """The frames a thing is picked up by: those its model declares a grasp for, else its
    links named like a grasp frame."""
    declared = list(obj.affordances.grasps)
    return declared or [n for n in obj.tree.link_names if "grasp" in n]


class Abstraction:
    """The symbols, the static facts and the initial state of one scene, and the goal."""

    def __init__(self, goals: GoalSet, scene: Scene, name: str = "task"):
        self.name, self.goals, self.scene = name, goals, scene
        self.things: dict[str, str] = {}  # symbol -> object
        self.grasps: dict[str, _Grasp] = {}
        self.spots: dict[str, _Spot] = {}
        self.containers: dict[str, tuple[str, str]] = {}  # symbol -> (holder, name)
        self.joints: dict[str, _Joint] = {}
        self.wanted: dict[str, str] = {}  # joint symbol -> the value symbol a goal asks
        self.receptacles: dict[str, _Receptacle] = {}
        self.static: list[Fact] = []
        self.init: list[Fact] = [Fact("hand-empty", ())]
        self.ok: list[Fact] = []
        self._joints()
        self._surfaces()
        self._things()
        self._receptacles()
        self._unique()
        self.goal = self._goal()

    def _unique(self) -> None:
        """No two entities share a symbol (a surface and a grasp frame of one object both
        called "top", say): PDDL has one namespace for all objects."""
        seen: dict[str, str] = {}
        named: dict[str, list[str]] = {
            "thing": list(self.things),
            "grasp frame": list(self.grasps),
            "surface": list(self.spots),
            "container": list(self.containers),
            "joint": list(self.joints),
            "receptacle": list(self.receptacles),
            "joint value": [v for j in self.joints.values() for v in j.values],
        }
        for kind, symbols in named.items():
            for sym in symbols:
                if sym in seen:
                    raise ScenarioError(
                        f"the task planner names a {seen[sym]} and a {kind} both '{sym}'; "
                        "rename one of them (in the scenario or the model's sidecar file)"
                    )
                seen[sym] = kind

    # --- building --------------------------------------------------------------------------

    def _joints(self) -> None:
        self.static += [
            Fact("gives-access", (FREE, FREE + "__open")),
            Fact("value-of", (FREE + "__open", FREE)),
        ]
        self.init.append(Fact("jstate", (FREE, FREE + "__open")))
        wanted = {(g.object, g.joint): g for g in self.goals.goals if isinstance(g, JointAt)}
        for o in self.scene.objects.values():
            for jn, a in o.affordances.joints.items():
                self._joint(o, jn, a.handle, wanted.get((o.name, jn)))
        for (obj, jn), g in wanted.items():
            if symbol(obj, jn) in self.joints:
                continue
            o = self.scene.objects[obj]
            handles = _handles(o, jn)
            if len(handles) != 1:
                raise ScenarioError(
                    f"goals[{g.index}]: '{obj}' declares no handle for '{jn}' and "
                    f"{len(handles) or 'no'} of the links it moves are named like a grasp "
                    f"frame{' (' + ', '.join(handles) + ')' if handles else ''}; add "
                    f'[joints.{jn}] handle = "FRAME" to its model\'s sidecar file (see '
                    "uamkit.models.affordances)"
                )
            self._joint(o, jn, handles[0], g)

    def _joint(self, o: SceneObject, jn: str, handle: str, goal: JointAt | None) -> None:
        closed, opened, access = joint_values(o, jn)
        j = symbol(o.name, jn)
        span = abs(opened - closed) or 1.0
        values = {symbol(j, "closed"): ("closed", closed), symbol(j, "open"): ("open", opened)}
        now = o.q.get(jn, 0.0)

        def named(v: float) -> str:
            for s, (_, x) in values.items():
                if abs(v - x) <= STATE_TOLERANCE * span:
                    return s
            s = symbol(j, f"at_{v:.4g}".replace(".", "_").replace("-", "m"))
            values[s] = ("at", v)
            return s

        start = named(now)
        targets = {symbol(j, "closed"), symbol(j, "open")}
        if goal is not None:
            self.wanted[j] = named(goal.value)
            targets.add(self.wanted[j])
        self.joints[j] = _Joint(o.name, jn, handle, values)
        self.static.append(Fact("movable", (j,)))
        self.init.append(Fact("jstate", (j, start)))
        self.ok.append(Fact("ok-handle", (j,)))
        for s, (_, v) in values.items():
            self.static.append(Fact("value-of", (s, j)))
            if (v - access) * math.copysign(1.0, opened - closed) >= -STATE_TOLERANCE * span:
                self.static.append(Fact("gives-access", (j, s)))
            if s in targets:
                self.ok.append(Fact("ok-move", (j, s)))

    def _surfaces(self) -> None:
        for o in self.scene.objects.values():
            inside = {
                s: (c, spec.joint)
                for c, spec in o.affordances.containers.items()
                for s in spec.surfaces
            }
            for c, spec in o.affordances.containers.items():
                self.containers[symbol("in", o.name, c)] = (o.name, c)
                needs = FREE if spec.joint is None else symbol(o.name, spec.joint)
                self.static.append(Fact("needs", (symbol("in", o.name, c), needs)))
            for sn, surf in o.affordances.surfaces.items():
                if sn in inside:
                    container = symbol("in", o.name, inside[sn][0])
                else:
                    container = symbol("on", o.name, sn)
                    self.containers[container] = (o.name, sn)
                    self.static.append(Fact("needs", (container, FREE)))
                p = symbol(o.name, sn)
                self.spots[p] = _Spot(o.name, sn, surf.link, container, surf.approach)
                self.static.append(Fact("part-of", (p, container)))

    def _things(self) -> None:
        for name in sorted(self.scene.movable):
            o = self.scene.objects[name]
            t = symbol(name)
            self.things[t] = name
            frames = _grasp_frames(o)
            for f in frames:
                region = o.affordances.grasps.get(f)
                g = symbol(name, f)
                self.grasps[g] = _Grasp(
                    name, f, _approach(o, f), region.pregrasp if region else 0.0
                )
                self.static.append(Fact("grasp-of", (g, t)))
                self.ok.append(Fact("ok-pick", (t, g)))
            p = self._resting(o)
            self.init += [Fact("at", (t, p)), Fact("in", (t, self.spots[p].container))]
            for ps, spot in self.spots.items():
                if not self._fits(o, ps, spot):
                    continue
                self.static.append(Fact("fits", (t, ps)))
                for g in (symbol(name, f) for f in frames):
                    if spot.approach in ("any", self.grasps[g].approach):
                        self.static.append(Fact("suits", (g, ps)))
                        self.ok.append(Fact("ok-place", (t, g, ps)))

    def _resting(self, o: SceneObject) -> str:
        """The spot a thing starts on: a surface it rests on, else its own start spot."""
        p_W = o.X_W_root.translation
        for ps, spot in self.spots.items():
            if spot.holder is None or spot.holder == o.name:
                continue
            holder = self.scene.objects[spot.holder]
            surf: Surface = holder.affordances.surfaces[spot.surface]  # type: ignore[index]
            p = holder.link_poses()[surf.link].actInv(p_W)
            if (
                abs(p[2] - surf.height) <= REST_TOLERANCE_M
                and surf.lower[0] <= p[0] <= surf.upper[0]
                and surf.lower[1] <= p[1] <= surf.upper[1]
            ):
                return ps
        p = symbol(o.name, "start")
        container = symbol("on", o.name, "start")
        self.spots[p] = _Spot(None, None, None, container, start=o.X_W_root)
        self.containers[container] = (o.name, "start")
        self.static += [Fact("part-of", (p, container)), Fact("needs", (container, FREE))]
        return p

    def _fits(self, o: SceneObject, ps: str, spot: _Spot) -> bool:
        if spot.holder is None:  # a start spot takes back its own thing only
            return ps == symbol(o.name, "start")
        if spot.holder == o.name:
            return False
        try:
            surface_region(self.scene.objects[spot.holder], spot.surface or "", o.tree, "")
        except ScenarioError:
            return False
        return True

    def _receptacles(self) -> None:
        plugs = {
            t: {p.kind for p in self.scene.objects[o].affordances.plugs.values()}
            for t, o in self.things.items()
        }
        for o in self.scene.objects.values():
            for frame, r in o.affordances.receptacles.items():
                rs = symbol(o.name, frame)
                self.receptacles[rs] = _Receptacle(o.name, frame, r.kind, r.depth, r.standoff)
                for t, kinds in plugs.items():
                    if r.kind not in kinds:
                        continue
                    self.static.append(Fact("plugs", (t, rs)))
                    for g, spec in self.grasps.items():
                        if spec.obj == self.things[t]:
                            self.ok.append(Fact("ok-install", (t, g, rs)))

    def _goal(self) -> list[Fact]:
        out = []
        for g in self.goals.goals:
            if isinstance(g, Inside):
                out.append(self._placed(g, symbol("in", g.holder, g.container), "containers"))
            elif isinstance(g, On):
                out.append(self._placed(g, symbol(g.holder, g.surface), "spots"))
            elif isinstance(g, Installed):
                out.append(self._installed(g))
            elif isinstance(g, JointAt):
                j = symbol(g.object, g.joint)
                out.append(Fact("jstate", (j, self.wanted[j])))
        return out

    def _placed(self, g: Inside | On, where: str, kind: str) -> Fact:
        t = symbol(g.object)
        if kind == "spots":
            if Fact("fits", (t, where)) not in self.static:
                raise ScenarioError(f"goals[{g.index}]: {self._misfit(g.object, [where])}")
            return Fact("at", (t, where))
        spots = [p for p, s in self.spots.items() if s.container == where]
        if not any(Fact("fits", (t, p)) in self.static for p in spots):
            raise ScenarioError(f"goals[{g.index}]: {self._misfit(g.object, spots)}")
        return Fact("in", (t, where))

    def _misfit(self, obj: str, spots: list[str]) -> str:
        """Why ``obj`` fits on none of ``spots`` (the first surface's own message)."""
        o = self.scene.objects[obj]
        for p in spots:
            spot = self.spots[p]
            try:
                surface_region(
                    self.scene.objects[spot.holder or ""], spot.surface or "", o.tree, ""
                )
            except ScenarioError as exc:
                return str(exc).removeprefix("step '': ")
        return f"'{obj}' fits on none of {', '.join(spots)}"

    def _installed(self, g: Installed) -> Fact:
        t, r = symbol(g.object), symbol(g.holder, g.receptacle)
        if Fact("plugs", (t, r)) not in self.static:
            kinds = [p.kind for p in self.scene.objects[g.object].affordances.plugs.values()]
            raise ScenarioError(
                f"goals[{g.index}]: '{g.object}' has no plug that fits {g.holder}/{g.receptacle} "
                f"(a '{self.receptacles[r].kind}' receptacle; its plugs: "
                f"{', '.join(kinds) or 'none declared'})"
            )
        return Fact("installed", (t, r))

    # --- PDDL ------------------------------------------------------------------------------

    def problem(
        self, blocked: frozenset[Fact] = frozenset(), goal: list[Fact] | None = None
    ) -> Problem:
        """The planning problem, the motions found infeasible (``blocked``) left out of the
        ``ok-...`` facts; ``goal``: another goal than the task's (a subset, for messages)."""
        objects = {
            "thing": tuple(self.things),
            "grasp": tuple(self.grasps),
            "spot": tuple(self.spots),
            "container": tuple(self.containers),
            "joint": (FREE, *self.joints),
            "value": (FREE + "__open", *(v for j in self.joints.values() for v in j.values)),
            "receptacle": tuple(self.receptacles),
        }
        facts = [*self.static, *self.init, *(f for f in self.ok if f not in blocked)]
        return Problem(
            symbol(self.name),
            objects,
            tuple(dict.fromkeys(facts)),
            self._costs(),
            tuple(self.goal if goal is None else goal),
        )

    def _costs(self) -> dict[tuple[str, str], int]:
        """What putting something on each spot and picking by each grasp cost: a step's
        (:data:`STEP_COST`), and one more for each spot its container (each grasp its
        object) declares before it, so that of sequences equally short the task planner
        takes the surfaces and the grasps in the order the model lists them."""
        out = {}
        for p, spot in self.spots.items():
            holder = self.scene.objects[spot.holder] if spot.holder else None
            c = self.containers[spot.container][1]
            inside = holder.affordances.containers.get(c) if holder else None
            rank = inside.surfaces.index(spot.surface) if inside and spot.surface else 0
            out[("put-cost", p)] = STEP_COST + rank
        for g, grasp in self.grasps.items():
            frames = _grasp_frames(self.scene.objects[grasp.obj])
            out[("pick-cost", g)] = STEP_COST + frames.index(grasp.frame)
        return out

    # --- feedback --------------------------------------------------------------------------

    def blocker(self, action: SymbolicAction) -> Fact | None:
        """The ``ok-...`` fact an action's motion failing takes away (None: a let-go)."""
        a = action.args
        return {
            "grasp-handle": lambda: Fact("ok-handle", (a[0],)),
            "move-joint": lambda: Fact("ok-move", (a[0], a[2])),
            "pick": lambda: Fact("ok-pick", (a[0], a[1])),
            "put": lambda: Fact("ok-place", (a[0], a[1], a[2])),
            "install": lambda: Fact("ok-install", a),
        }.get(action.name, lambda: None)()

    def words(self, fact: Fact) -> str:
        """What a blocked fact means, in words."""
        a = fact.args
        if fact.predicate == "ok-handle":
            j = self.joints[a[0]]
            return f"the handle of {j.obj}/{j.joint} cannot be grasped"
        if fact.predicate == "ok-move":
            j = self.joints[a[0]]
            state, value = j.values[a[1]]
            return f"{j.obj}/{j.joint} cannot be moved {state} ({value:g}) by its handle"
        g = self.grasps[a[1]]
        if fact.predicate == "ok-pick":
            return f"{g.obj} cannot be picked up by {g.frame}"
        if fact.predicate == "ok-place":
            return f"{g.obj}, held by {g.frame}, cannot be put on {self._spot_words(a[2])}"
        r = self.receptacles[a[2]]
        return f"{g.obj}, held by {g.frame}, cannot be installed in {r.obj}/{r.frame}"

    def _spot_words(self, p: str) -> str:
        s = self.spots[p]
        return (
            f"{s.holder}/{s.surface}"
            if s.holder
            else f"where {self.containers[s.container][0]} started"
        )

    # --- steps -----------------------------------------------------------------------------

    def steps(
        self, plan: list[SymbolicAction], planner: PlannerOptions
    ) -> tuple[tuple[Step, ...], tuple[int, ...]]:
        """The steps a symbolic plan becomes, and for each the index of the action it came
        from (a release before a goto belongs to the action that needs it)."""
        out: list[Step] = []
        origin: list[int] = []
        on_handle = False
        for i, action in enumerate(plan):
            made = self._translate(action, len(out), planner, on_handle)
            # the gripper stays on a handle from its grasp through the moves and the symbolic
            # let-go, until a step takes something else (a grasp lets go first) or a release
            on_handle = action.name == "grasp-handle" or (
                on_handle and action.name in ("move-joint", "let-go")
            )
            out += made
            origin += [i] * len(made)
        hover = self.goals.hover
        if hover is not None:
            made = self._hover(hover, len(out), planner, on_handle)
            out += made
            origin += [len(plan)] * len(made)
        return tuple(out), tuple(origin)

    def _translate(
        self, action: SymbolicAction, k: int, planner: PlannerOptions, on_handle: bool
    ) -> list[Step]:
        a = action.args
        if action.name == "grasp-handle":
            j = self.joints[a[0]]
            return [
                GraspStep(
                    k, f"grasp the handle of {j.obj}/{j.joint}", j.obj, j.handle, planner=planner
                )
            ]
        if action.name == "move-joint":
            j = self.joints[a[0]]
            state, value = j.values[a[2]]
            verb = {"open": "open", "closed": "close"}.get(state, f"move to {value:g}")
            return [
                ArticulateStep(
                    k, f"{verb} {j.obj}/{j.joint}", j.obj, j.joint, value, planner=planner
                )
            ]
        if action.name == "pick":
            return self._pick(self.grasps[a[1]], k, planner, on_handle)
        if action.name == "put":
            return [self._put(self.grasps[a[1]], a[2], k, planner)]
        if action.name == "install":
            return self._install(self.grasps[a[1]], self.receptacles[a[2]], k, planner)
        return []  # let-go: the next grasp lets go of the handle (or a release, before a goto)

    def _release(self, k: int, planner: PlannerOptions, on_handle: bool) -> list[Step]:
        return [ReleaseStep(k, "let go of the handle", planner=planner)] if on_handle else []

    def _pick(self, g: _Grasp, k: int, planner: PlannerOptions, on_handle: bool) -> list[Step]:
        out = []
        if g.pregrasp > 0:
            out = self._release(k, planner, on_handle)
            target = PoseTarget(np.array([0.0, 0.0, -g.pregrasp]), np.zeros(3))
            out.append(
                GotoStep(
                    k + len(out),
                    f"approach {g.obj}",
                    "tcp",
                    target,
                    None,
                    (g.obj, g.frame),
                    planner=planner,
                )
            )
        out.append(GraspStep(k + len(out), f"pick up {g.obj}", g.obj, g.frame, planner=planner))
        return out

    def _put(self, g: _Grasp, p: str, k: int, planner: PlannerOptions) -> PlaceStep:
        spot = self.spots[p]
        obj = self.scene.objects[g.obj]
        if spot.start is not None:  # where it started (on no declared surface)
            X = spot.start
            target = PoseTarget(X.translation.copy(), pin.rpy.matrixToRpy(X.rotation))
            return PlaceStep(
                k, f"put {g.obj} back where it started", g.obj, target, planner=planner
            )
        holder = self.scene.objects[spot.holder or ""]
        link, region = surface_region(holder, spot.surface or "", obj.tree, "")
        verb = "into" if p.startswith("in__") or spot.container.startswith("in__") else "on"
        return PlaceStep(
            k,
            f"put {g.obj} {verb} {spot.holder}/{spot.surface}",
            g.obj,
            None,
            spot.holder,
            link,
            region=region,
            planner=planner,
        )

    def _install(self, g: _Grasp, r: _Receptacle, k: int, planner: PlannerOptions) -> list[Step]:
        obj = self.scene.objects[g.obj]
        plug = next(f for f, p in obj.affordances.plugs.items() if p.kind == r.kind)
        under = PoseTarget(np.array([0.0, 0.0, -r.standoff]), np.zeros(3))
        return [
            GotoStep(
                k,
                f"bring {g.obj} under {r.obj}/{r.frame}",
                "held",
                under,
                plug,
                (r.obj, r.frame),
                planner=planner,
            ),
            InsertStep(
                k + 1,
                f"install {g.obj} in {r.obj}/{r.frame}",
                g.obj,
                plug,
                r.obj,
                r.frame,
                depth_m=r.depth,
                planner=planner,
            ),
        ]

    def _hover(self, hover: Hover, k: int, planner: PlannerOptions, on_handle: bool) -> list[Step]:
        out = self._release(k, planner, on_handle)
        target = PoseTarget(np.asarray(hover.position, dtype=float).copy(), None)
        out.append(GotoStep(k + len(out), "hover at the end", "base", target, planner=planner))
        return out


@dataclass(frozen=True)
class Solution:
    """What Fast Downward answered: a plan (None: none exists) and how long it took."""

    actions: tuple[SymbolicAction, ...] | None
    time_s: float


SEARCH = {"optimal": "fast-downward-opt", "satisficing": "fast-downward"}


def _private_sas_file(planner: Any, path: Path) -> None:
    """Make Fast Downward's driver write its intermediate task to ``path``: by default it
    writes ``output.sas`` in the working directory, where two planners running at once (a
    campaign's workers) overwrite each other's. (up-fast-downward 1.0 builds the driver's
    command in ``_base_cmd``; the option goes before the files.)"""
    base = getattr(planner, "_base_cmd", None)
    if base is None:  # pragma: no cover - the pinned up-fast-downward has it
        raise UamkitError("this up-fast-downward cannot be told where to write its task file")
    planner._base_cmd = lambda plan_file: [*base(plan_file), "--sas-file", str(path)]


def solve(problem: Problem, search: str = "optimal") -> Solution:
    """Fast Downward (through Unified Planning) on a problem of the :data:`DOMAIN`."""
    t0 = time.perf_counter()
    try:
        from unified_planning.engines import PlanGenerationResultStatus as Status
        from unified_planning.shortcuts import OneshotPlanner
    except ImportError as exc:  # pragma: no cover - a pinned dependency
        raise UamkitError(
            "goal-level tasks need the task planner: pip install unified-planning up-fast-downward "
            f"({exc})"
        ) from None
    up_problem = _up_problem(problem)
    with (
        tempfile.TemporaryDirectory(prefix="uamkit-fd-") as tmp,
        OneshotPlanner(name=SEARCH[search]) as planner,
    ):
        # the spots' and grasps' costs are static numeric fluents, which Fast Downward's translator folds
        # into the action costs (LM-cut takes those); Unified Planning's kind check does not
        planner.skip_checks = True
        _private_sas_file(planner, Path(tmp) / "output.sas")
        result = planner.solve(up_problem)
    dt = time.perf_counter() - t0
    if result.status not in (Status.SOLVED_SATISFICING, Status.SOLVED_OPTIMALLY):
        return Solution(None, dt)
    actions = tuple(
        SymbolicAction(a.action.name, tuple(str(p) for p in a.actual_parameters))
        for a in result.plan.actions
    )
    return Solution(actions, dt)


_EMPTY = (
    "(define (problem empty) (:domain uamkit) (:init (= (total-cost) 0)) "
    "(:goal (and (hand-empty))) (:metric minimize (total-cost)))"
)


@functools.cache
def _up_domain() -> Any:
    """The :data:`DOMAIN` as Unified Planning reads it, once a process (its PDDL reader takes
    longer to build and to parse than Fast Downward takes to solve)."""
    from unified_planning.io import PDDLReader
    from unified_planning.shortcuts import get_environment

    env = get_environment()
    env.credits_stream = None
    return PDDLReader(env).parse_problem_string(DOMAIN, _EMPTY)


def _up_problem(problem: Problem) -> Any:
    """``problem`` as a Unified Planning problem: the domain's, with its objects, initial
    facts, spot costs and goal added."""
    from unified_planning.model import Object
    from unified_planning.shortcuts import And, Int

    up = _up_domain().clone()
    up.name = problem.name
    up.clear_goals()
    for kind, names in problem.objects.items():
        t = up.user_type(kind)
        for name in names:
            up.add_object(Object(name, t))
    for f in problem.init:
        up.set_initial_value(up.fluent(f.predicate)(*(up.object(a) for a in f.args)), True)
    for (function, a), c in problem.costs.items():
        up.set_initial_value(up.fluent(function)(up.object(a)), Int(c))
    atoms = [up.fluent(f.predicate)(*(up.object(a) for a in f.args)) for f in problem.goal]
    up.add_goal(And(*atoms) if atoms else True)
    return up


__all__ = [
    "DOMAIN",
    "Abstraction",
    "Fact",
    "Problem",
    "Solution",
    "SymbolicAction",
    "solve",
    "symbol",
]
