"""The simulated world: the platform (from the same parameters as the planning model), the
scene's objects with their joints, free objects with contacts, static obstacles, and weld
constraints that engage when the gripper closes on something (and a socket that holds a bulb).

The robot's collision shapes make no contacts here: the planner keeps them clear, and contact
between the fingers and what they hold is replaced by the weld, which is what lets pulling the
handle move the drawer.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np
import pinocchio as pin

from uamkit.errors import UamkitError, unknown_name
from uamkit.models.mjcf import COLLISION_GROUP, add_platform, add_tree, new_spec
from uamkit.models.params import PlatformParams
from uamkit.models.platform import TCP_FRAME
from uamkit.models.scene import SEP, SceneSpec, object_link
from uamkit.models.tree import Geometry, KinematicTree
from uamkit.plan import Plan
from uamkit.spatial import quat_wxyz

GRIP_BODY = "arm_link_3"


class SimulationError(UamkitError):
    """The simulated world cannot be built or run as asked."""


@dataclass
class SimWorld:
    """A compiled MuJoCo model with the names the simulator needs."""

    model: mujoco.MjModel
    data: mujoco.MjData
    spec: mujoco.MjSpec
    welds: dict[tuple[str, str], int] = field(default_factory=dict)  # (object, link) -> equality id
    socket_welds: dict[str, int] = field(default_factory=dict)  # object -> equality id
    object_geoms: dict[str, list[int]] = field(default_factory=dict)  # object -> contact geom ids

    def set_contacts(self, obj: str, enabled: bool) -> None:
        """Switch an object's contacts (off while the gripper carries it: the weld holds it)."""
        for g in self.object_geoms.get(obj, []):
            self.model.geom_contype[g] = 1 if enabled else 0
            self.model.geom_conaffinity[g] = 1 if enabled else 0

    def body(self, name: str) -> int:
        """Body id (raises with the list of bodies if unknown)."""
        i = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, name)
        if i < 0:
            names = [self.model.body(b).name for b in range(self.model.nbody)]
            raise SimulationError(unknown_name("body", name, "the simulated world", names))
        return i


def _obstacle(spec: mujoco.MjSpec, name: str, g: Geometry, X: pin.SE3) -> None:
    geom = spec.worldbody.add_geom(name=name)
    geom.type = {
        "box": mujoco.mjtGeom.mjGEOM_BOX,
        "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
        "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
    }[g.kind]
    size = {
        "box": 0.5 * np.asarray(g.size),
        "sphere": [g.size[0], 0, 0],
        "cylinder": [g.size[0], 0.5 * g.size[1], 0],
    }[g.kind]
    geom.size = np.asarray(size, dtype=float)
    geom.pos = np.asarray(X.translation)
    geom.quat = quat_wxyz(X.rotation)
    geom.rgba = np.asarray(g.rgba, dtype=float)


def _body_of_link(tree: KinematicTree, link: str) -> str:
    """The link carrying ``link``'s MuJoCo body (bare fixed links become sites of their parent)."""
    cur = link
    while True:
        l = tree.link(cur)
        j = tree.parent_joint(cur)
        if j is None or j.is_moving or l.inertial is not None or l.collisions or l.visuals:
            return cur
        cur = j.parent


def _new_world_spec(name: str, params: PlatformParams, physics_hz: int) -> mujoco.MjSpec:
    spec = new_spec()
    spec.modelname = name
    spec.option.timestep = 1.0 / physics_hz
    spec.option.gravity = [0.0, 0.0, -params.gravity_m_s2]
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    light = spec.worldbody.add_light(name="sun")
    light.pos = [0.0, 0.0, 4.0]
    light.dir = [0.0, 0.0, -1.0]
    add_platform(spec, params, pin.SE3.Identity())
    return spec


def _weld(
    spec: mujoco.MjSpec, name: str, body1: str, body2: str, solref: list[float] | None = None
) -> str:
    eq = spec.add_equality(name=name)
    if solref is not None:
        eq.solref = solref
    eq.type = mujoco.mjtEq.mjEQ_WELD
    eq.objtype = mujoco.mjtObj.mjOBJ_BODY
    eq.name1 = body1
    eq.name2 = body2
    eq.active = False
    return name


FLOOR_BIT = 2  # a floor touches the robot's shapes, and nothing else


def _set_contacts(spec: mujoco.MjSpec, world: SceneSpec, floor: bool = False) -> None:
    """Robot shapes make no contacts (with a floor: only with it); objects do."""
    prefixes = tuple(o.name + SEP for o in world.objects)
    for g in spec.geoms:
        if g.group != COLLISION_GROUP:
            continue
        if not (g.name or "").startswith(prefixes):
            g.contype = FLOOR_BIT if floor else 0
            g.conaffinity = 0
        g.friction = [1.0, 0.01, 0.001]
        g.condim = 3


def _weld_names(spec: mujoco.MjSpec, world: SceneSpec, plan: Plan) -> tuple[dict, dict]:
    """A weld for every (object, link) the gripper closes on, and one per seat (the socket's
    thread holding what is let go in it)."""
    grips: dict[tuple[str, str], str] = {}
    for seg in plan.segments():
        for e in seg.events:
            if e.action != "close" or e.link is None or (e.object, e.link) in grips:
                continue
            obj = world.object(e.object)
            body = object_link(obj.name, _body_of_link(obj.tree, e.link))
            name = f"grip_{obj.name}_{e.link}"
            grips[(obj.name, e.link)] = _weld(spec, name, GRIP_BODY, body, [0.01, 1.0])
    sockets: dict[str, str] = {}
    for obj_name, seat in plan.seats():
        obj, into = world.object(obj_name), world.object(seat.socket)
        sockets[obj.name] = _weld(
            spec,
            f"socket_{obj.name}",
            object_link(into.name, into.tree.root),
            object_link(obj.name, obj.tree.root),
        )
    return grips, sockets


def _object_bodies(model: mujoco.MjModel, prefix: str) -> set[int]:
    return {b for b in range(model.nbody) if (model.body(b).name or "").startswith(prefix)}


def _touching(model: mujoco.MjModel, bodies: set[int], joints: list[int]) -> set[tuple[int, int]]:
    """Pairs of ``bodies`` whose shapes touch or overlap with the ``joints`` at rest, at each
    limit and half way (MuJoCo's own collision test)."""
    data = mujoco.MjData(model)
    settings: list[dict[int, float]] = [{}] + [
        {j: v} for j in joints for v in (*model.jnt_range[j], 0.5 * sum(model.jnt_range[j]))
    ]
    out: set[tuple[int, int]] = set()
    for values in settings:
        mujoco.mj_resetData(model, data)
        for j, v in values.items():
            data.qpos[model.jnt_qposadr[j]] = v
        mujoco.mj_forward(model, data)
        for c in data.contact[: data.ncon]:
            a, b = (int(model.geom_bodyid[g]) for g in (c.geom1, c.geom2))
            if a != b and a in bodies and b in bodies and c.dist <= TOUCH_M:
                out.add((min(a, b), max(a, b)))
    return out


TOUCH_M = 1e-4  # parts of one object closer than this at rest or at a joint value never collide


def exclude_touching_parts(spec: mujoco.MjSpec, model: mujoco.MjModel, world: SceneSpec) -> int:
    """Write a contact exclusion for each pair of one object's parts that touch or overlap at
    rest or at any joint value tried (:func:`_touching`): as the planner never checks one
    object's links against each other, the simulator does not let a door's shapes, overlapping
    its carcass's in the model, push it open. Returns how many were written."""
    n = 0
    for obj in world.objects:
        prefix = obj.name + SEP
        bodies = _object_bodies(model, prefix)
        if len(bodies) < 2:
            continue
        joints = [
            j
            for j in range(model.njnt)
            if model.jnt_bodyid[j] in bodies and model.jnt_type[j] != mujoco.mjtJoint.mjJNT_FREE
        ]
        for a, b in sorted(_touching(model, bodies, joints)):
            ex = spec.add_exclude()
            ex.bodyname1, ex.bodyname2 = model.body(a).name, model.body(b).name
            n += 1
    return n


def build_world(
    params: PlatformParams, world: SceneSpec, plan: Plan, physics_hz: int, floor: bool = False
) -> SimWorld:
    """The MuJoCo world of a plan: the platform, ``world``'s objects at the plan's initial
    states, its obstacles, and the welds the plan's gripper events use (``floor``: a ground
    plane at z = 0 that the robot lands on, for the twin)."""
    spec = _new_world_spec(world.name, params, physics_hz)
    for obj in world.objects:
        if obj.name not in plan.objects_initial:
            raise SimulationError(f"the plan has no initial state of object '{obj.name}'")
        state = plan.objects_initial[obj.name]
        add_tree(spec, obj.tree, state.X_W, prefix=obj.name + SEP, free=obj.movable)
    for ob in world.obstacles:
        _obstacle(spec, ob.name, ob.geometry, ob.X_W)
    if floor:
        plane = spec.worldbody.add_geom(name="uamkit_floor")
        plane.type = mujoco.mjtGeom.mjGEOM_PLANE
        plane.size = [10.0, 10.0, 0.1]
        plane.contype, plane.conaffinity = 0, FLOOR_BIT
        plane.group = COLLISION_GROUP + 1  # not one of the scene's collision shapes
    _set_contacts(spec, world, floor)
    grips, sockets = _weld_names(spec, world, plan)
    model = spec.compile()
    if exclude_touching_parts(spec, model, world):
        model = spec.compile()
    data = mujoco.MjData(model)

    def eq_id(n: str) -> int:
        return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_EQUALITY, n)

    object_geoms = {
        o.name: [
            g
            for g in range(model.ngeom)
            if (model.geom(g).name or "").startswith(o.name + SEP) and model.geom_contype[g]
        ]
        for o in world.objects
    }
    for obj in world.objects:
        for jn, v in plan.objects_initial[obj.name].joints.items():
            data.joint(object_link(obj.name, jn)).qpos = v
    welds = {k: eq_id(n) for k, n in grips.items()}
    socket_ids = {o: eq_id(n) for o, n in sockets.items()}
    return SimWorld(model, data, spec, welds, socket_ids, object_geoms)


def engage_weld(world: SimWorld, eq_id: int) -> None:
    """Activate a weld at the bodies' current relative pose (the gripper closes on it),
    anchored where the fingers hold it (the TCP): a weld anchored at a door's hinge would
    hold the door by its rotation alone, which MuJoCo's weld keeps only softly."""
    m, d = world.model, world.data
    b1, b2 = m.eq_obj1id[eq_id], m.eq_obj2id[eq_id]
    # relative pose of body2 in body1's frame
    R1, p1 = d.xmat[b1].reshape(3, 3), d.xpos[b1]
    R2, p2 = d.xmat[b2].reshape(3, 3), d.xpos[b2]
    site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, TCP_FRAME)
    grip = d.site_xpos[site] if site >= 0 and m.site_bodyid[site] == b1 else p1
    anchor = R2.T @ (grip - p2)
    engage_weld_at(world, eq_id, pin.SE3(R1.T @ R2, R1.T @ (p2 - p1)), anchor)


def engage_weld_at(
    world: SimWorld, eq_id: int, X12: pin.SE3, anchor: np.ndarray | None = None
) -> None:
    """Activate a weld that holds body2 at pose ``X12`` in body1's frame, at the point
    ``anchor`` of body2 (its frame; default its origin); from elsewhere the weld's spring
    pulls it there (a socket drawing a bulb to its seat)."""
    m = world.model
    data = m.eq_data[eq_id]
    a2 = np.zeros(3) if anchor is None else np.asarray(anchor, dtype=float)
    data[0:3] = a2  # the weld point in body2's frame
    data[3:6] = X12.act(a2)  # the same point in body1's frame, where it is to be held
    data[6:10] = quat_wxyz(X12.rotation)
    data[10] = 1.0
    world.data.eq_active[eq_id] = 1


def release_weld(world: SimWorld, eq_id: int) -> None:
    """Deactivate a weld (the gripper opens)."""
    world.data.eq_active[eq_id] = 0
