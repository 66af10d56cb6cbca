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

A grasp region says where the grasp frame may be instead of its one pose: the frame's pose in
``about`` at zero coordinates is where the URDF puts it, and the coordinates move it within the
bounds: x, y, z (m) and the rotation about x, y and z (rad) of ``about``'s frame (a Task Space
Region, Berenson et al., IJRR 2011; :class:`uamkit.planning.goals.Region` says exactly how the
rotation is measured). A yaw interval of 2 pi or more leaves the yaw free (a bulb held at any
yaw about its axis). Each copy is a way the grasp step may take, tried in turn where a later
step fails from the one taken. ``copies`` repeats the region turned about
``about``'s z by 2 pi / copies (a square block from each of its four sides). A frame without
a region is grasped at its one pose, as the URDF has it.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from uamkit.errors import ModelError, ParameterError
from uamkit.models.tree import KinematicTree
from uamkit.typed_config import from_table

Six = tuple[float, float, float, float, float, float]


@dataclass(frozen=True)
class GraspRegion:
    """Where a hand may hold one grasp frame (see the module)."""

    lower: Six
    upper: Six
    about: str | None = None  # the link whose frame the region is in (None: the grasp frame)
    copies: int = 1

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


@dataclass(frozen=True)
class Surface:
    """A horizontal surface of a link where things may be put down (see the module)."""

    link: str
    lower: tuple[float, float]
    upper: tuple[float, float]
    height: float

    def __post_init__(self) -> None:
        for k in range(2):
            if self.upper[k] <= self.lower[k]:
                raise ParameterError(
                    f"upper[{k}]", self.upper[k], f"a number > lower[{k}] = {self.lower[k]}"
                )


@dataclass(frozen=True)
class Affordances:
    """An object's grasp regions (by grasp frame) and surfaces (by name)."""

    grasps: dict[str, GraspRegion] = field(default_factory=dict)
    surfaces: dict[str, Surface] = field(default_factory=dict)


NONE = Affordances()


def sidecar_path(urdf: str | Path) -> Path:
    """Where an object's affordances are read from: ``<stem>.uamkit.toml`` beside the URDF."""
    p = Path(urdf)
    return p.with_name(p.stem + ".uamkit.toml")


def load_affordances(urdf: str | Path, tree: KinematicTree) -> Affordances:
    """The affordances beside ``urdf`` (none where there is no sidecar file), every link they
    name checked against ``tree``. Errors name the file, the key and what would be valid."""
    path = sidecar_path(urdf)
    if not path.is_file():
        return NONE
    try:
        raw = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ModelError(f"{path}: not valid TOML ({exc})") from None
    try:
        out = from_table(_Sidecar, raw, source=str(path))
    except ParameterError as exc:
        raise ModelError(str(exc)) from None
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
    for name, s in out.surfaces.items():
        check(s.link, f"surfaces.{name}.link")
    return Affordances(dict(out.grasps), dict(out.surfaces))


@dataclass(frozen=True)
class _Sidecar:
    grasps: dict[str, GraspRegion] = field(default_factory=dict)
    surfaces: dict[str, Surface] = field(default_factory=dict)
