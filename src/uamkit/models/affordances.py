"""What an object offers a hand and a placement, beyond its URDF: how each grasp frame may be
held (a grasp region) and where things may be put down on it (surfaces).

They are read from a sidecar TOML next to the URDF, ``<stem>.uamkit.toml`` (``model.urdf`` ->
``model.uamkit.toml``), so that a URDF stays as its authors published it::

    # a vertical bar handle: anywhere along 7 cm of it, approached within 0.5 rad about it
    [grasps.handle_grasp]
    about = "handle"                       # the region's frame (default: the grasp frame)
    lower = [0, 0, -0.035, 0, 0, -0.5]     # x, y, z (m), about x, y, z (rad) in `about`
    upper = [0, 0, 0.035, 0, 0, 0.5]
    copies = 1                             # turned copies about `about`'s z (a box: 4)

    [surfaces.shelf]
    link = "carcass"
    lower = [-0.17, -0.22]                 # the surface's extent (x, y) in the link frame
    upper = [0.18, 0.22]
    height = 0.26                          # its z in the link frame
    approach = "side"                      # a hand putting things here: "side", "above", "any"

What the object offers a goal-level task (``[[goals]]``, :mod:`uamkit.tasks.goals`) besides::

    [joints.door_joint]                    # a joint a hand moves by a handle
    handle = "handle_grasp"                # the grasp frame it is moved by
    closed = 0.0                           # (default: the limit nearer zero)
    open = -1.57                           # (default: the other limit)
    access = -1.2                          # from here on toward open, inside is reachable
                                           # (default: open)

    [containers.inside]                    # what "inside cabinet" means
    surfaces = ["shelf", "floor"]          # where things put inside it rest
    joint = "door_joint"                   # the joint that must be open to reach them

    [receptacles.receptacle]               # a frame things are fed into along its z
    kind = "e27"                           # what fits: a plug of the same kind
    depth = 0.01                           # m past the opening
    standoff = 0.08                        # m before the opening the plug comes to first

    [plugs.base_tip]                       # a frame of a carried object fed into receptacles
    kind = "e27"

A grasp region says where the grasp frame may be instead of its one pose: the frame's pose in
``about`` at zero coordinates is where the URDF puts it, and the coordinates move it within the
bounds: x, y, z (m) and the rotation about x, y and z (rad) of ``about``'s frame (a Task Space
Region, Berenson et al., IJRR 2011; :class:`uamkit.planning.goals.Region` says exactly how the
rotation is measured). A yaw interval of 2 pi or more leaves the yaw free (a bulb held at any
yaw about its axis). Each copy is a way the grasp step may take, tried in turn where a later
step fails from the one taken. ``copies`` repeats the region turned about
``about``'s z by 2 pi / copies (a square block from each of its four sides). A frame without
a region is grasped at its one pose, as the URDF has it. ``pregrasp`` (m, default 0) makes a
goal-level task fly to that far back along the approach axis as a step of its own before
closing (a fragile object approached straight).
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from pathlib import Path

from uamkit.errors import ModelError, ParameterError
from uamkit.models.meshes import ERROR_M
from uamkit.models.tree import Joint, KinematicTree, Link
from uamkit.spatial import se3
from uamkit.typed_config import from_table

Six = tuple[float, float, float, float, float, float]
DENSITY_KG_M3 = 600.0  # a link without a mass: wood or MDF, as furniture mostly is


@dataclass(frozen=True)
class GraspRegion:
    """Where a hand may hold one grasp frame (see the module)."""

    lower: Six = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    upper: Six = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    about: str | None = None  # the link whose frame the region is in (None: the grasp frame)
    copies: int = 1
    pregrasp: float = 0.0  # m: a goal-level task's approach step this far back first (0: none)

    def __post_init__(self) -> None:
        for k, (lo, hi) in enumerate(zip(self.lower, self.upper, strict=True)):
            if hi < lo:
                raise ParameterError(f"upper[{k}]", hi, f"a number >= lower[{k}] = {lo}")
        for k in (3, 4):
            if self.upper[k] - self.lower[k] >= 2 * math.pi:
                raise ParameterError(
                    f"upper[{k}]",
                    self.upper[k],
                    "an interval narrower than the whole circle (only the yaw may be free)",
                )
        if self.copies < 1:
            raise ParameterError("copies", self.copies, "an integer >= 1")
        if self.pregrasp < 0:
            raise ParameterError("pregrasp", self.pregrasp, "a distance >= 0 m")


@dataclass(frozen=True)
class Surface:
    """A horizontal surface of a link where things may be put down (see the module)."""

    link: str
    lower: tuple[float, float]
    upper: tuple[float, float]
    height: float
    approach: str = "any"  # how a hand putting something here holds it: APPROACHES

    def __post_init__(self) -> None:
        for k in range(2):
            if self.upper[k] <= self.lower[k]:
                raise ParameterError(
                    f"upper[{k}]", self.upper[k], f"a number > lower[{k}] = {self.lower[k]}"
                )
        if self.approach not in APPROACHES:
            raise ParameterError("approach", self.approach, f"one of {', '.join(APPROACHES)}")


# how a hand may hold what it puts on a surface: its approach axis within 45 degrees of
# straight down ("above"), within 45 degrees of horizontal ("side"), or either
APPROACHES = ("any", "above", "side")


@dataclass(frozen=True)
class Articulation:
    """A joint a hand moves by a handle (see the module): the handle's grasp frame, the
    joint's closed and open values and the value from which what it closes is reachable."""

    handle: str
    closed: float | None = None  # None: the limit nearer zero
    open: float | None = None  # None: the other limit
    access: float | None = None  # None: open


@dataclass(frozen=True)
class Container:
    """What "inside" an object means: the surfaces things put inside it rest on, and the
    joint (of the same object) that must be open to reach them."""

    surfaces: tuple[str, ...]
    joint: str | None = None

    def __post_init__(self) -> None:
        if not self.surfaces:
            raise ParameterError("surfaces", [], "a list of at least one surface")


@dataclass(frozen=True)
class Receptacle:
    """A frame a plug of the same ``kind`` is fed into along its z (see the module)."""

    kind: str
    depth: float = 0.01
    standoff: float = 0.08

    def __post_init__(self) -> None:
        if self.depth <= 0:
            raise ParameterError("depth", self.depth, "a distance > 0 m")
        if self.standoff <= 0:
            raise ParameterError("standoff", self.standoff, "a distance > 0 m")


@dataclass(frozen=True)
class Plug:
    """A frame of a carried object that is fed into receptacles of its ``kind``."""

    kind: str


@dataclass(frozen=True)
class Affordances:
    """An object's grasp regions (by grasp frame), surfaces and containers (by name), the
    joints a hand moves (by joint), its receptacles and plugs (by frame)."""

    grasps: dict[str, GraspRegion] = field(default_factory=dict)
    surfaces: dict[str, Surface] = field(default_factory=dict)
    joints: dict[str, Articulation] = field(default_factory=dict)
    containers: dict[str, Container] = field(default_factory=dict)
    receptacles: dict[str, Receptacle] = field(default_factory=dict)
    plugs: dict[str, Plug] = field(default_factory=dict)


NONE = Affordances()


def sidecar_path(urdf: str | Path) -> Path:
    """Where an object's affordances are read from: ``<stem>.uamkit.toml`` beside the URDF."""
    p = Path(urdf)
    return p.with_name(p.stem + ".uamkit.toml")


@dataclass(frozen=True)
class Frame:
    """A frame declared beside a URDF on one of its links (a grasp frame a downloaded model
    lacks): ``position`` (m) and ``rpy`` (rad) in ``link``'s frame."""

    link: str
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Collision:
    """How the object's collision meshes become convex parts."""

    error_m: float = ERROR_M  # how far a part may stand out of its mesh

    def __post_init__(self) -> None:
        if not 0.0 < self.error_m <= 0.05:
            raise ParameterError("error_m", self.error_m, "a distance in (0, 0.05] m")


@dataclass(frozen=True)
class Density:
    """What a link without a mass is made of (its mass and inertia from its collision shapes)."""

    density: float = DENSITY_KG_M3

    def __post_init__(self) -> None:
        if not 1.0 <= self.density <= 25000.0:
            raise ParameterError("density", self.density, "a density in [1, 25000] kg/m^3")


@dataclass(frozen=True)
class Sidecar(Affordances):
    """A model's sidecar file as written (see the module), before it meets the URDF: the
    affordances, and the frames to add, the collision bound and the density."""

    frames: dict[str, Frame] = field(default_factory=dict)
    collision: Collision = field(default_factory=Collision)
    inertia: Density = field(default_factory=Density)
    path: str = ""


def read_sidecar(urdf: str | Path) -> Sidecar:
    """The sidecar file beside ``urdf`` (an empty one where there is none), its types and
    bounds checked; its names are checked against the model by :func:`apply_sidecar`."""
    path = sidecar_path(urdf)
    if not path.is_file():
        return Sidecar()
    try:
        raw = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ModelError(f"{path}: not valid TOML ({exc})") from None
    if "path" in raw:
        raise ModelError(f"{path}: path: unknown key")
    try:
        return dataclasses.replace(from_table(Sidecar, raw, source=str(path)), path=str(path))
    except ParameterError as exc:
        raise ModelError(str(exc)) from None


def apply_sidecar(sidecar: Sidecar, tree: KinematicTree) -> tuple[KinematicTree, Affordances]:
    """``tree`` with the sidecar's frames added (fixed to their links), and its affordances,
    every link and joint they name checked against it. Errors name the file, the key and
    what would be valid."""
    path = sidecar.path
    tree = add_frames(tree, sidecar.frames, path)
    out = Affordances(**{f.name: dict(getattr(sidecar, f.name)) for f in fields(Affordances)})
    links = tree.link_names

    def check(link: str | None, key: str) -> None:
        if link is not None and link not in links:
            raise ModelError(
                f"{path}: {key} names the link '{link}', which '{tree.name}' does not have; "
                f"its links: {', '.join(links)}"
            )

    for frame, g in out.grasps.items():
        check(frame, f"grasps.{frame}")
        check(g.about, f"grasps.{frame}.about")
    for name, surf in out.surfaces.items():
        check(surf.link, f"surfaces.{name}.link")
    for frame in (*out.receptacles, *out.plugs):
        check(frame, f"{'receptacles' if frame in out.receptacles else 'plugs'}.{frame}")
    _check_articulations(out, tree, path, check)
    return tree, out


def add_frames(tree: KinematicTree, frames: dict[str, Frame], where: str) -> KinematicTree:
    """``tree`` with each frame a link of its own, fixed to its parent link."""
    if not frames:
        return tree
    names = set(tree.link_names)
    links, joints = list(tree.links), list(tree.joints)
    taken = {j.name for j in tree.joints}
    for name, f in frames.items():
        if name in names:
            raise ModelError(f"{where}: frames.{name}: '{tree.name}' has a link '{name}' already")
        if f.link not in names:
            raise ModelError(
                f"{where}: frames.{name}.link names the link '{f.link}', which '{tree.name}' "
                f"does not have; its links: {', '.join(tree.link_names)}"
            )
        joint = f"{name}_frame"
        while joint in taken:
            joint += "_"
        taken.add(joint)
        links.append(Link(name))
        joints.append(Joint(joint, "fixed", f.link, name, se3(f.position, f.rpy)))
    return KinematicTree(tree.name, tuple(links), tuple(joints))


def load_object(urdf: str | Path) -> tuple[KinematicTree, Affordances, tuple[str, ...]]:
    """An object model as a scene takes it: the URDF (its collision meshes as convex parts
    within the sidecar's ``[collision] error_m``), the sidecar's frames added, masses filled
    for links with shapes but none (at its ``[inertia] density``), and its affordances; with
    notes on what was filled in."""
    from uamkit.models.mass import fill_inertias
    from uamkit.models.urdf import load_urdf

    sidecar = read_sidecar(urdf)
    tree = load_urdf(urdf, sidecar.collision.error_m)
    tree, affordances = apply_sidecar(sidecar, tree)
    tree, filled = fill_inertias(tree, sidecar.inertia.density)
    density = sidecar.inertia.density
    notes = tuple(
        f"link '{link}' has no mass in the URDF: {mass:.3g} kg and its inertia taken from its "
        f"shapes at {density:g} kg/m^3"
        for link, mass in filled.items()
    )
    return tree, affordances, notes


def _check_articulations(
    out: Affordances, tree: KinematicTree, path: str, check: Callable[[str | None, str], None]
) -> None:
    """The declared joints are moving joints of ``tree``, their handles links, their values
    within the limits; containers name declared surfaces and joints."""
    moving = {j.name: j for j in tree.moving_joints}
    for name, a in out.joints.items():
        if name not in moving:
            raise ModelError(
                f"{path}: joints.{name}: '{tree.name}' has no moving joint '{name}'; its moving "
                f"joints: {', '.join(moving) or '(none)'}"
            )
        check(a.handle, f"joints.{name}.handle")
        j = moving[name]
        for key in ("closed", "open", "access"):
            v = getattr(a, key)
            if v is not None and j.type != "continuous" and not j.lower <= v <= j.upper:
                raise ModelError(
                    f"{path}: joints.{name}.{key}: {v} is outside the joint's limits "
                    f"[{j.lower}, {j.upper}]"
                )
    for name, c in out.containers.items():
        for s in c.surfaces:
            if s not in out.surfaces:
                raise ModelError(
                    f"{path}: containers.{name}.surfaces: no surface '{s}' is declared; "
                    f"surfaces: {', '.join(out.surfaces) or '(none)'}"
                )
        if c.joint is not None and c.joint not in out.joints:
            raise ModelError(
                f"{path}: containers.{name}.joint: '{c.joint}' is not declared under [joints]; "
                f"declared: {', '.join(out.joints) or '(none)'}"
            )
