"""A small, explicit kinematic-tree description: links, joints, geometry, inertia.

This is the common language between the platform parameters, object URDFs, the virtual
kinematic chains built from them, and the two engines: a tree is written to URDF for Pinocchio
(and other planners) and turned into a MuJoCo model by :mod:`uamkit.models.mjcf`. Trees are
immutable; every edit returns a new tree. Poses are :class:`pinocchio.SE3` (``X_parent_child``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from uamkit.errors import ModelError, unknown_name

JOINT_TYPES = ("fixed", "revolute", "continuous", "prismatic")
GEOMETRY_KINDS = ("box", "sphere", "cylinder", "mesh")


def _identity() -> pin.SE3:
    return pin.SE3.Identity()


@dataclass(frozen=True, eq=False)
class Geometry:
    """A collision or visual shape in its link's frame.

    ``size``: box full extents (x, y, z); sphere (radius,); cylinder (radius, length) along z;
    mesh: scale (sx, sy, sz) with ``mesh_path``.
    """

    kind: str
    size: tuple[float, ...]
    origin: pin.SE3 = field(default_factory=_identity)
    rgba: tuple[float, ...] = (0.6, 0.6, 0.65, 1.0)
    mesh_path: str | None = None

    def __post_init__(self) -> None:
        if self.kind not in GEOMETRY_KINDS:
            raise ModelError(
                f"unknown geometry kind '{self.kind}'; valid: {', '.join(GEOMETRY_KINDS)}"
            )
        expected = {"box": 3, "sphere": 1, "cylinder": 2, "mesh": 3}[self.kind]
        if len(self.size) != expected or min(self.size) <= 0.0:
            raise ModelError(f"{self.kind} needs {expected} positive size values, got {self.size}")
        if self.kind == "mesh" and not self.mesh_path:
            raise ModelError("mesh geometry needs a mesh_path")


@dataclass(frozen=True, eq=False)
class Inertial:
    """Mass (kg), CoM frame in the link frame, and 3x3 inertia about the CoM in that frame."""

    mass: float
    origin: pin.SE3
    inertia: np.ndarray

    def as_pinocchio(self) -> pin.Inertia:
        """The same inertia as a Pinocchio spatial inertia in the link frame."""
        R = self.origin.rotation
        return pin.Inertia(self.mass, self.origin.translation, R @ self.inertia @ R.T)


@dataclass(frozen=True, eq=False)
class Link:
    """A rigid body: optional inertia, collision and visual shapes."""

    name: str
    inertial: Inertial | None = None
    collisions: tuple[Geometry, ...] = ()
    visuals: tuple[Geometry, ...] = ()


@dataclass(frozen=True, eq=False)
class Joint:
    """A joint from ``parent`` to ``child``: X_parent_child(q) = origin * motion(axis, q)."""

    name: str
    type: str
    parent: str
    child: str
    origin: pin.SE3 = field(default_factory=_identity)
    axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    lower: float = 0.0
    upper: float = 0.0
    velocity: float = 1.0  # rad/s or m/s
    effort: float = 1.0  # N m or N
    damping: float = 0.0
    friction: float = 0.0
    mimic: tuple[str, float, float] | None = None  # (joint, multiplier, offset)

    def __post_init__(self) -> None:
        if self.type not in JOINT_TYPES:
            raise ModelError(
                f"joint '{self.name}' has unknown type '{self.type}'; valid: {', '.join(JOINT_TYPES)}"
            )
        if self.type != "fixed":
            n = float(np.linalg.norm(self.axis))
            if n < 1e-9:
                raise ModelError(f"joint '{self.name}' has a zero axis")
            if abs(n - 1.0) > 1e-9:
                object.__setattr__(self, "axis", tuple(float(a) / n for a in self.axis))
        if self.type in ("revolute", "prismatic") and not self.lower <= self.upper:
            raise ModelError(f"joint '{self.name}': lower limit {self.lower} > upper {self.upper}")

    @property
    def is_moving(self) -> bool:
        """True for every joint type but fixed."""
        return self.type != "fixed"

    def motion(self, q: float) -> pin.SE3:
        """X_jointframe_child for joint value ``q`` (rad or m)."""
        a = np.asarray(self.axis, dtype=float)
        if self.type in ("revolute", "continuous"):
            return pin.SE3(pin.exp3(a * q), np.zeros(3))
        if self.type == "prismatic":
            return pin.SE3(np.eye(3), a * q)
        return _identity()

    def transform(self, q: float) -> pin.SE3:
        """X_parent_child for joint value ``q``."""
        return self.origin * self.motion(q)


@dataclass(frozen=True, eq=False)
class KinematicTree:
    """An immutable tree of links and joints with one root link."""

    name: str
    links: tuple[Link, ...]
    joints: tuple[Joint, ...]

    def __post_init__(self) -> None:
        names = [link.name for link in self.links]
        if len(set(names)) != len(names):
            dup = sorted({n for n in names if names.count(n) > 1})
            raise ModelError(f"tree '{self.name}' has duplicate link names: {', '.join(dup)}")
        jnames = [j.name for j in self.joints]
        if len(set(jnames)) != len(jnames):
            dup = sorted({n for n in jnames if jnames.count(n) > 1})
            raise ModelError(f"tree '{self.name}' has duplicate joint names: {', '.join(dup)}")
        known = set(names)
        children: set[str] = set()
        for j in self.joints:
            for end in (j.parent, j.child):
                if end not in known:
                    raise ModelError(
                        f"joint '{j.name}' of '{self.name}': "
                        + unknown_name("link", end, self.name, names)
                    )
            if j.child in children:
                raise ModelError(f"link '{j.child}' of '{self.name}' has two parent joints")
            children.add(j.child)
        roots = [n for n in names if n not in children]
        if len(roots) != 1:
            raise ModelError(
                f"tree '{self.name}' must have exactly one root link, found {roots or 'none (a cycle)'}"
            )
        # reachability (no cycles disconnected from the root)
        seen = {roots[0]}
        stack = [roots[0]]
        while stack:
            for j in self.child_joints(stack.pop()):
                seen.add(j.child)
                stack.append(j.child)
        if seen != known:
            raise ModelError(
                f"tree '{self.name}' has links not reachable from the root: {sorted(known - seen)}"
            )

    # --- look-ups -------------------------------------------------------------------------
    @property
    def root(self) -> str:
        """Name of the root link."""
        children = {j.child for j in self.joints}
        return next(link.name for link in self.links if link.name not in children)

    @property
    def link_names(self) -> tuple[str, ...]:
        """Every link name, in declaration order."""
        return tuple(link.name for link in self.links)

    @property
    def moving_joints(self) -> tuple[Joint, ...]:
        """The non-fixed joints that are not mimics, in declaration order."""
        return tuple(j for j in self.joints if j.is_moving and j.mimic is None)

    def link(self, name: str) -> Link:
        """The link called ``name``; an unknown name lists the valid ones."""
        for link in self.links:
            if link.name == name:
                return link
        raise ModelError(unknown_name("link", name, self.name, self.link_names))

    def joint(self, name: str) -> Joint:
        """The joint called ``name``; an unknown name lists the valid ones."""
        for j in self.joints:
            if j.name == name:
                return j
        raise ModelError(unknown_name("joint", name, self.name, [j.name for j in self.joints]))

    def parent_joint(self, link: str) -> Joint | None:
        """The joint whose child is ``link`` (None for the root)."""
        self.link(link)
        return next((j for j in self.joints if j.child == link), None)

    def child_joints(self, link: str) -> tuple[Joint, ...]:
        """Joints whose parent is ``link``."""
        return tuple(j for j in self.joints if j.parent == link)

    def path_from_root(self, link: str) -> list[Joint]:
        """Joints from the root down to ``link``."""
        path: list[Joint] = []
        j = self.parent_joint(link)
        while j is not None:
            path.append(j)
            j = self.parent_joint(j.parent)
        return path[::-1]

    def subtree_links(self, link: str) -> list[str]:
        """``link`` and every link below it."""
        out = [link]
        for j in self.child_joints(link):
            out.extend(self.subtree_links(j.child))
        return out

    # --- kinematics (pure, independent of Pinocchio; used by checks) ----------------------
    def link_poses(
        self, q: Mapping[str, float] | None = None, X_W_root: pin.SE3 | None = None
    ) -> dict[str, pin.SE3]:
        """World pose of every link for joint values ``q`` (missing joints at 0, mimics follow)."""
        q = dict(q or {})
        poses = {self.root: X_W_root if X_W_root is not None else _identity()}
        stack = [self.root]
        while stack:
            parent = stack.pop()
            for j in self.child_joints(parent):
                if j.mimic is not None:
                    src, mult, off = j.mimic
                    value = mult * q.get(src, 0.0) + off
                else:
                    value = q.get(j.name, 0.0)
                poses[j.child] = poses[parent] * j.transform(value)
                stack.append(j.child)
        return poses

    # --- edits ----------------------------------------------------------------------------
    def prefixed(self, prefix: str) -> KinematicTree:
        """Every link and joint name prefixed (to merge several trees into one model)."""
        links = tuple(dataclasses.replace(l, name=prefix + l.name) for l in self.links)
        joints = tuple(
            dataclasses.replace(
                j,
                name=prefix + j.name,
                parent=prefix + j.parent,
                child=prefix + j.child,
                mimic=None if j.mimic is None else (prefix + j.mimic[0], j.mimic[1], j.mimic[2]),
            )
            for j in self.joints
        )
        return KinematicTree(self.name, links, joints)

    def attached(
        self, other: KinematicTree, joint: Joint, name: str | None = None
    ) -> KinematicTree:
        """This tree with ``other`` hung below ``joint.parent`` (``joint.child`` = other's root)."""
        if joint.child != other.root:
            raise ModelError(
                f"joint '{joint.name}' must have '{other.root}' (the root of '{other.name}') as child"
            )
        return KinematicTree(
            name or self.name, self.links + other.links, (*self.joints, joint, *other.joints)
        )
