"""Virtual kinematic chains (Sec. IV-A): virtual base + robot + virtual joint + inverted object.

A :class:`VirtualKinematicChain` is one serial chain from the world through the six virtual
base joints (x, y, z prismatic; roll, pitch, yaw revolute, so R_WB = R_x R_y R_z), the platform
(gimbals locked: the planning model of the paper has 6 + 4 DoF), the gripper, a fixed virtual
joint at the grasp frame, and, while an articulated object is held, that object's tree inverted
at its grasp link so that its original root ends at the tip. A free object being carried hangs
from the gripper instead. Static obstacles and the fixed parts of objects are fixed links of
the world. The chain is written as URDF + SRDF (``to_urdf``/``to_srdf``) so that other planners
load exactly the same problem.
"""

from __future__ import annotations

import dataclasses
import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass, field

import coal
import numpy as np
import pinocchio as pin

from uamkit.errors import ModelError, unknown_name
from uamkit.models.platform import (
    BASE_LINK,
    NEVER_COLLIDE,
    TCP_FRAME,
    VIRTUAL_BASE_JOINTS,
    PlatformModel,
)
from uamkit.models.scene import SEP, Obstacle, SceneObject, object_link
from uamkit.models.tree import Joint, KinematicTree, Link
from uamkit.models.urdf import to_urdf
from uamkit.vkc.invert import invert_tree

WORLD = "world"
GRIPPER_GROUP = ("arm_link_3", "gripper_finger_left", "gripper_finger_right")
VIRTUAL_JOINT = "virtual_joint"
UNLIMITED_RAD = 100.0 * math.pi  # the range given to an object's continuous joint (50 turns)


def link_frame_id(model: pin.Model, name: str) -> int:
    """The frame of the link ``name`` (a URDF may name a joint as its link: the link's BODY
    frame is meant), else the one frame of that name (an operational frame)."""
    if model.existFrame(name, pin.FrameType.BODY):
        return model.getFrameId(name, pin.FrameType.BODY)
    return model.getFrameId(name)


@dataclass(frozen=True)
class VirtualBaseLimits:
    """Limits of the virtual base joints (m and rad), in the order x, y, z, roll, pitch, yaw."""

    lower: tuple[float, ...] = (-10.0, -10.0, -10.0, -math.pi, -math.pi, -2 * math.pi)
    upper: tuple[float, ...] = (10.0, 10.0, 10.0, math.pi, math.pi, 2 * math.pi)
    velocity: tuple[float, ...] = (2.0, 2.0, 2.0, 3.0, 3.0, 3.0)

    def __post_init__(self) -> None:
        for name, lo, hi in zip(VIRTUAL_BASE_JOINTS, self.lower, self.upper, strict=True):
            if not lo < hi:
                raise ModelError(
                    f"virtual base joint '{name}': lower {lo} must be below upper {hi}"
                )


@dataclass(frozen=True, eq=False)
class Rider:
    """An object resting on ``link`` of another object, at X_link_root."""

    obj: SceneObject
    link: str
    X_link_root: pin.SE3


@dataclass(frozen=True, eq=False)
class Grasp:
    """An articulated object held at ``link`` (its grasp frame) through the virtual joint;
    ``riders`` rest on its moving links (a toy in a drawer) and move with them."""

    obj: SceneObject
    link: str
    X_tcp_link: pin.SE3 = field(default_factory=pin.SE3.Identity)
    riders: tuple[Rider, ...] = ()


@dataclass(frozen=True, eq=False)
class Held:
    """A free object carried by the gripper: rigid, at X_tcp_root."""

    obj: SceneObject
    X_tcp_root: pin.SE3


def lock_joints(
    tree: KinematicTree, values: dict[str, float], names: Sequence[str] | None = None
) -> KinematicTree:
    """Turn joints (default: all moving ones) into fixed joints at their current values."""
    targets = set(names) if names is not None else {j.name for j in tree.joints if j.is_moving}
    joints = tuple(
        dataclasses.replace(
            j, type="fixed", origin=j.transform(values.get(j.name, 0.0)), mimic=None
        )
        if j.name in targets
        else j
        for j in tree.joints
    )
    return KinematicTree(tree.name, tree.links, joints)


def _virtual_base(limits: VirtualBaseLimits) -> tuple[list[Link], list[Joint]]:
    axes = [(1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 0, 0), (0, 1, 0), (0, 0, 1)]
    links = [Link(WORLD)] + [Link(f"virtual_{n}") for n in VIRTUAL_BASE_JOINTS[:-1]]
    joints = []
    for k, name in enumerate(VIRTUAL_BASE_JOINTS):
        parent = links[k].name
        child = links[k + 1].name if k + 1 < len(links) else BASE_LINK
        jtype = "prismatic" if k < 3 else "revolute"
        joints.append(
            Joint(
                name,
                jtype,
                parent,
                child,
                axis=axes[k],
                lower=limits.lower[k],
                upper=limits.upper[k],
                velocity=limits.velocity[k],
                effort=100.0,
            )
        )
    return links, joints


@dataclass(frozen=True, eq=False)
class VirtualKinematicChain:
    """One VKC: its tree, Pinocchio model and collision model, and what the planner needs."""

    name: str
    tree: KinematicTree
    model: pin.Model
    collision: pin.GeometryModel
    joint_names: tuple[str, ...]
    tip_link: str
    chain_constraints: tuple[tuple[int, pin.SE3], ...]  # (frame id, X_W target): eq. (5)
    object_frames: dict[str, int]  # "<object>__<link>" -> frame id of its true (original) frame
    disabled_pairs: frozenset[frozenset[str]]  # link pairs never checked for collision
    grasp: Grasp | None = None
    held: Held | None = None
    static_objects: tuple[str, ...] = ()

    @property
    def nq(self) -> int:
        """Number of state entries (DoF) of the chain."""
        return self.model.nq

    def index(self, joint: str) -> int:
        """Position of ``joint`` in the state vector."""
        if joint not in self.joint_names:
            raise ModelError(unknown_name("joint", joint, self.name, self.joint_names))
        return self.joint_names.index(joint)

    @property
    def lower(self) -> np.ndarray:
        """Lower joint limits (eq. 7)."""
        return np.array(self.model.lowerPositionLimit)

    @property
    def upper(self) -> np.ndarray:
        """Upper joint limits (eq. 7)."""
        return np.array(self.model.upperPositionLimit)

    @property
    def velocity_limits(self) -> np.ndarray:
        """Joint speed limits (m/s, rad/s) from the models."""
        return np.array(self.model.velocityLimit)

    def frame_id(self, name: str) -> int:
        """Pinocchio frame id of a link or object frame."""
        if name in self.object_frames:
            return self.object_frames[name]
        if not self.model.existFrame(name):
            names = sorted({f.name for f in self.model.frames})
            raise ModelError(unknown_name("frame", name, self.name, names))
        return link_frame_id(self.model, name)

    def state(self, values: dict[str, float], default: np.ndarray | None = None) -> np.ndarray:
        """A state vector from named values (others from ``default`` or 0)."""
        q = np.zeros(self.nq) if default is None else np.array(default, dtype=float)
        for k, v in values.items():
            q[self.index(k)] = v
        return q

    def frame_pose(self, q: np.ndarray, name: str, data: pin.Data | None = None) -> pin.SE3:
        """World pose of frame ``name`` at state ``q``."""
        d = data or self.model.createData()
        fid = self.frame_id(name)
        pin.forwardKinematics(self.model, d, q)
        return pin.updateFramePlacement(self.model, d, fid)

    # --- export ----------------------------------------------------------------------
    def to_urdf(self) -> str:
        """The chain, with its obstacles as fixed links of the world, as URDF."""
        return to_urdf(self.tree)

    def to_srdf(self) -> str:
        """SRDF: the planning group (world -> tip), virtual base and arm groups, disabled pairs."""
        robot = ET.Element("robot", name=self.tree.name)
        g = ET.SubElement(robot, "group", name="vkc")
        ET.SubElement(g, "chain", base_link=WORLD, tip_link=self.tip_link)
        g = ET.SubElement(robot, "group", name="virtual_base")
        for n in VIRTUAL_BASE_JOINTS:
            ET.SubElement(g, "joint", name=n)
        g = ET.SubElement(robot, "group", name="manipulator")
        ET.SubElement(g, "chain", base_link=BASE_LINK, tip_link=TCP_FRAME)
        for pair in sorted(tuple(sorted(p)) for p in self.disabled_pairs):
            ET.SubElement(robot, "disable_collisions", link1=pair[0], link2=pair[1], reason="Never")
        ET.indent(robot)
        return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"


def _rigid_bodies(tree: KinematicTree) -> dict[str, str]:
    """Each link's rigid-body representative: the nearest ancestor reached through moving joints."""
    rep: dict[str, str] = {}
    for link in tree.link_names:
        cur = link
        j = tree.parent_joint(cur)
        while j is not None and not j.is_moving:
            cur = j.parent
            j = tree.parent_joint(cur)
        rep[link] = cur
    return rep


def _disabled_pairs(
    tree: KinematicTree, static: set[str], groups: dict[str, str], extra: Sequence[tuple[str, str]]
) -> frozenset[frozenset[str]]:
    """Link pairs never checked: same rigid body, adjacent through a joint, both static, same object."""
    rep = _rigid_bodies(tree)
    colliding = [l.name for l in tree.links if l.collisions]
    adjacent = {frozenset((rep[j.parent], rep[j.child])) for j in tree.joints if j.is_moving}
    out: set[frozenset[str]] = {frozenset(p) for p in extra}
    for i, a in enumerate(colliding):
        for b in colliding[i + 1 :]:
            if (
                rep[a] == rep[b]
                or frozenset((rep[a], rep[b])) in adjacent
                or (a in static and b in static)
                or (groups.get(a) is not None and groups.get(a) == groups.get(b))
            ):
                out.add(frozenset((a, b)))
    return frozenset(out)


@dataclass
class _ChainParts:
    """The chain as it is being assembled by :func:`build_vkc`'s steps."""

    tree: KinematicTree
    static_objects: list[SceneObject]
    tip: str = TCP_FRAME
    groups: dict[str, str] = field(default_factory=dict)  # link -> object it belongs to
    static: set[str] = field(default_factory=set)  # world-fixed links
    extra_disabled: list[tuple[str, str]] = field(default_factory=lambda: list(NEVER_COLLIDE))
    chain_targets: list[tuple[str, pin.SE3]] = field(default_factory=list)  # eq. (5)
    object_offsets: dict[str, tuple[str, pin.SE3]] = field(default_factory=dict)
    skip_grasped: list[str] = field(default_factory=list)  # the grasped object's moving links

    def join(
        self, links: Sequence[str], obj: str, offsets: dict[str, pin.SE3] | None = None
    ) -> None:
        """Links of object ``obj`` that move with the chain (their original frames kept)."""
        for l in links:
            self.groups[l] = obj
            self.object_offsets[l] = (l, (offsets or {}).get(l, pin.SE3.Identity()))


def _robot_parts(
    platform: PlatformModel, limits: VirtualBaseLimits, objects: Sequence[SceneObject], name: str
) -> _ChainParts:
    """Virtual base and the platform with its gimbals locked (the paper's planning model)."""
    gimbals = [j.name for j in platform.tree.joints if j.name.endswith(("_tilt", "_twist"))]
    robot = lock_joints(platform.tree, {}, gimbals)
    links, joints = _virtual_base(limits)
    tree = KinematicTree(name, tuple(links) + robot.links, tuple(joints) + robot.joints)
    return _ChainParts(tree, list(objects))


def _attach_grasped(parts: _ChainParts, grasp: Grasp, riders: Sequence[Rider]) -> None:
    """The articulated object inverted at its grasp link, hanging from the virtual joint; its
    fixed part ends the chain (eq. 5 holds it at its world pose)."""
    obj = grasp.obj
    ptree = obj.tree.prefixed(obj.name + SEP)
    glink = object_link(obj.name, grasp.link)
    ptree.link(glink)
    moving_path = [j for j in ptree.path_from_root(glink) if j.is_moving]
    if not moving_path:
        raise ModelError(
            f"cannot articulate '{obj.name}' at '{grasp.link}': no moving joint between its root "
            f"'{obj.tree.root}' and that link"
        )
    prefixed_q = {object_link(obj.name, k): v for k, v in obj.q.items()}
    on_path = {j.name for j in moving_path}
    off_path = [j.name for j in ptree.joints if j.is_moving and j.name not in on_path]
    ptree = lock_joints(ptree, prefixed_q, off_path)
    inv = invert_tree(ptree, glink)
    # the part that moves: below the first moving joint; its parent link B ends the chain
    base_side = moving_path[0].parent
    moving = set(ptree.subtree_links(moving_path[0].child))
    keep = moving | {base_side}
    sub = KinematicTree(
        inv.tree.name,
        tuple(Link(l.name) if l.name == base_side else l for l in inv.tree.links if l.name in keep),
        tuple(j for j in inv.tree.joints if j.parent in keep and j.child in keep),
    )
    parts.tree = parts.tree.attached(
        sub, Joint(VIRTUAL_JOINT, "fixed", TCP_FRAME, glink, grasp.X_tcp_link)
    )
    rigid = _rigid_bodies(sub)
    parts.join(sub.link_names, obj.name, {l: inv.original_frame(l) for l in sub.link_names})
    for l in sub.link_names:
        if rigid[l] == rigid[glink]:  # the grasped body may touch the gripper
            parts.extra_disabled += [(g, l) for g in GRIPPER_GROUP]
    parts.chain_targets.append((base_side, ptree.link_poses(prefixed_q, obj.X_W_root)[base_side]))
    parts.tip = base_side
    parts.static_objects.append(obj)
    parts.skip_grasped = [l.removeprefix(obj.name + SEP) for l in moving]
    for rider in riders:
        support = object_link(obj.name, rider.link)
        if support in moving:  # on a fixed part it stays a static object
            _attach_rider(parts, rider, support, inv.original_frame(support), sub)


def _attach_rider(
    parts: _ChainParts, rider: Rider, support: str, X_support: pin.SE3, sub: KinematicTree
) -> None:
    """An object resting on a moving link of the grasped object joins the chain there."""
    rtree = lock_joints(
        rider.obj.tree.prefixed(rider.obj.name + SEP),
        {object_link(rider.obj.name, k): v for k, v in rider.obj.q.items()},
    )
    X = X_support * rider.X_link_root
    parts.tree = parts.tree.attached(
        rtree, Joint(f"{rider.obj.name}_rests_on", "fixed", support, rtree.root, X)
    )
    rigid_all = _rigid_bodies(parts.tree)
    rigid_support = rigid_all[support]
    parts.join(rtree.link_names, rider.obj.name)
    for l in rtree.link_names:
        parts.extra_disabled += [(l, m) for m in sub.link_names if rigid_all[m] == rigid_support]


def _attach_held(parts: _ChainParts, held: Held) -> None:
    """A carried free object hangs rigidly from the virtual joint."""
    hobj = held.obj
    htree = lock_joints(
        hobj.tree.prefixed(hobj.name + SEP),
        {object_link(hobj.name, k): v for k, v in hobj.q.items()},
    )
    parts.tree = parts.tree.attached(
        htree, Joint(VIRTUAL_JOINT, "fixed", TCP_FRAME, htree.root, held.X_tcp_root)
    )
    parts.join(htree.link_names, hobj.name)
    for l in htree.link_names:
        parts.extra_disabled += [(g, l) for g in GRIPPER_GROUP]
    parts.tip = htree.root


def _touched_link(tree: KinematicTree, link: str) -> str:
    """The link whose shapes a grasp at ``link`` touches: ``link`` itself, or (a bare grasp
    frame) the nearest link above it through fixed joints that has collision shapes."""
    cur = link
    while not tree.link(cur).collisions:
        j = tree.parent_joint(cur)
        if j is None or j.is_moving:
            return link
        cur = j.parent
    return cur


def touch_neighbours(tree: KinematicTree, link: str) -> tuple[str, ...]:
    """The links with shapes rigid with the one a grasp at ``link`` touches (the drawer's
    front behind its handle), that one left out: obstacles to the fingers as to the rest."""
    touched = _touched_link(tree, link)
    rigid = _rigid_bodies(tree)
    return tuple(
        l.name
        for l in tree.links
        if l.collisions and l.name != touched and rigid[l.name] == rigid[touched]
    )


def touch_neighbour_pairs(obj_name: str, tree: KinematicTree, link: str) -> list[frozenset[str]]:
    """The pairs (a gripper link, a shape of :func:`touch_neighbours`) of object ``obj_name``
    touched at ``link``, named as a chain names a static object's shapes: the pairs a caller
    may give a smaller safety distance than the rest (they must come near to grasp)."""
    return [
        frozenset((g, f"{object_link(obj_name, l)}_{k}"))
        for l in touch_neighbours(tree, link)
        for k in range(len(tree.link(l).collisions))
        for g in GRIPPER_GROUP
    ]


def _allow_touch(parts: _ChainParts, touch: Sequence[tuple[str, str]], name: str) -> None:
    """The gripper may touch the shapes of each (object, link) in ``touch``: the link the
    grasp frame is on (a handle, a free object's body), not the rest of its rigid body (the
    drawer's front behind its handle stays an obstacle to the fingers)."""
    for obj_name, link in touch:
        matches = [o for o in parts.static_objects if o.name == obj_name]
        if not matches:
            raise ModelError(
                unknown_name("object", obj_name, name, [o.name for o in parts.static_objects])
            )
        otree = matches[0].tree
        otree.link(link)
        olink = otree.link(_touched_link(otree, link))
        for k in range(len(olink.collisions)):
            parts.extra_disabled += [
                (g, f"{object_link(obj_name, olink.name)}_{k}") for g in GRIPPER_GROUP
            ]


def _add_static_world(
    parts: _ChainParts, grasp: Grasp | None, obstacles: Sequence[Obstacle], name: str
) -> None:
    """Other objects (the grasped one without its moving part) and obstacles, as fixed links
    of the world."""
    world_obstacles = list(obstacles)
    for o in parts.static_objects:
        skip = parts.skip_grasped if grasp is not None and o is grasp.obj else []
        for ob in o.static_obstacles(skip):
            world_obstacles.append(ob)
            parts.groups[ob.name] = o.name
    extra_links, extra_joints = [], []
    for ob in world_obstacles:
        if ob.name in parts.tree.link_names:
            raise ModelError(f"obstacle name '{ob.name}' clashes with a link of the chain")
        extra_links.append(Link(ob.name, collisions=(ob.geometry,), visuals=(ob.geometry,)))
        extra_joints.append(Joint(f"{ob.name}_fixed", "fixed", WORLD, ob.name, ob.X_W))
        parts.static.add(ob.name)
    t = parts.tree
    parts.tree = KinematicTree(name, t.links + tuple(extra_links), t.joints + tuple(extra_joints))


def _unlimited(tree: KinematicTree) -> KinematicTree:
    """Continuous joints as revolute joints of +-UNLIMITED_RAD: one coordinate each (a
    continuous joint is (cos, sin) in Pinocchio, which the planner's per-joint rows do not
    take), turning as far as any plan could want."""
    joints = tuple(
        dataclasses.replace(j, type="revolute", lower=-UNLIMITED_RAD, upper=UNLIMITED_RAD)
        if j.type == "continuous"
        else j
        for j in tree.joints
    )
    return KinematicTree(tree.name, tree.links, joints)


def _meshes_as_convex(collision: pin.GeometryModel) -> None:
    """Mesh geometry (each a convex part, see uamkit.models.meshes) as coal convex shapes:
    signed distances with witness points, as for the primitives."""
    for obj in collision.geometryObjects:
        g = obj.geometry
        if isinstance(g, coal.BVHModelBase):
            g.buildConvexRepresentation(False)
            obj.geometry = g.convex


def _compile(
    parts: _ChainParts, name: str, grasp: Grasp | None, held: Held | None
) -> VirtualKinematicChain:
    """Pinocchio and collision models of the assembled tree, the objects' original frames and
    the collision pairs."""
    parts.tree = _unlimited(parts.tree)
    urdf = to_urdf(parts.tree)
    model = pin.buildModelFromXML(urdf, mimic=True)
    collision = pin.buildGeomFromUrdfString(model, urdf, pin.COLLISION)
    _meshes_as_convex(collision)
    object_frames: dict[str, int] = {}
    for l, (link, X_off) in parts.object_offsets.items():
        parent = link_frame_id(model, link)
        f = model.frames[parent]
        frame = pin.Frame(
            l + "@original", f.parentJoint, parent, f.placement * X_off, pin.FrameType.OP_FRAME
        )
        object_frames[l] = model.addFrame(frame)
    chain = tuple((object_frames[l], X) for l, X in parts.chain_targets)
    disabled = _disabled_pairs(parts.tree, parts.static, parts.groups, parts.extra_disabled)
    _add_collision_pairs(model, collision, disabled)
    joint_names = tuple(model.names[j] for j in range(1, model.njoints) if model.nqs[j] > 0)
    return VirtualKinematicChain(
        name,
        parts.tree,
        model,
        collision,
        joint_names,
        parts.tip,
        chain,
        object_frames,
        disabled,
        grasp,
        held,
        tuple(o.name for o in parts.static_objects),
    )


def build_vkc(
    platform: PlatformModel,
    *,
    grasp: Grasp | None = None,
    held: Held | None = None,
    objects: Sequence[SceneObject] = (),
    obstacles: Sequence[Obstacle] = (),
    base_limits: VirtualBaseLimits | None = None,
    touch: Sequence[tuple[str, str]] = (),
    name: str = "vkc",
) -> VirtualKinematicChain:
    """Build the VKC for one action: ``grasp`` (articulated, inverted; its riders, objects
    resting on a moving link of it, join the chain on that link) or ``held`` (free object) or
    neither; other ``objects`` and ``obstacles`` are static. ``touch`` lists (object, link)
    whose rigid body the gripper may touch (the handle or object about to be grasped)."""
    if grasp is not None and held is not None:
        raise ModelError(
            "a chain can hold one thing: an articulated object (grasp) or a free object (held)"
        )
    parts = _robot_parts(platform, base_limits or VirtualBaseLimits(), objects, name)
    if grasp is not None:
        _attach_grasped(parts, grasp, grasp.riders)
    if held is not None:
        _attach_held(parts, held)
    _add_static_world(parts, grasp, obstacles, name)
    _allow_touch(parts, touch, name)
    return _compile(parts, name, grasp, held)


def geometry_link(model: pin.Model, geom: pin.GeometryObject) -> str:
    """The link (URDF name) a geometry object belongs to."""
    return model.frames[geom.parentFrame].name


def _add_collision_pairs(
    model: pin.Model, collision: pin.GeometryModel, disabled: frozenset[frozenset[str]]
) -> None:
    links = [geometry_link(model, g) for g in collision.geometryObjects]
    for a in range(collision.ngeoms):
        for b in range(a + 1, collision.ngeoms):
            if links[a] != links[b] and frozenset((links[a], links[b])) not in disabled:
                collision.addCollisionPair(pin.CollisionPair(a, b))
