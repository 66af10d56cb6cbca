"""Read and write URDF for :class:`~uamkit.models.tree.KinematicTree`.

Supports what planning and simulation need: links with inertial, collision and visual
primitives (box, sphere, cylinder; meshes pass through), and fixed, revolute, continuous and
prismatic joints with limits, dynamics and mimic. Errors name the file, the element and what
would be valid.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from uamkit.errors import ModelError
from uamkit.models.meshes import ERROR_M, convex_parts, resolve_mesh
from uamkit.models.tree import JOINT_TYPES, Geometry, Inertial, Joint, KinematicTree, Link
from uamkit.spatial import matrix_to_rpy, rpy_to_matrix


def _fmt(values) -> str:
    return " ".join(f"{float(v):.10g}" for v in values)


def _origin_el(parent: ET.Element, X: pin.SE3) -> None:
    if X.isIdentity(1e-12):
        return
    ET.SubElement(parent, "origin", xyz=_fmt(X.translation), rpy=_fmt(matrix_to_rpy(X.rotation)))


def _geometry_el(parent: ET.Element, tag: str, g: Geometry, name: str) -> None:
    el = ET.SubElement(parent, tag, name=name)
    _origin_el(el, g.origin)
    geo = ET.SubElement(el, "geometry")
    if g.kind == "box":
        ET.SubElement(geo, "box", size=_fmt(g.size))
    elif g.kind == "sphere":
        ET.SubElement(geo, "sphere", radius=_fmt(g.size))
    elif g.kind == "cylinder":
        ET.SubElement(geo, "cylinder", radius=_fmt(g.size[:1]), length=_fmt(g.size[1:]))
    else:
        ET.SubElement(geo, "mesh", filename=str(g.mesh_path), scale=_fmt(g.size))
    if tag == "visual":
        mat = ET.SubElement(el, "material", name=f"{name}_material")
        ET.SubElement(mat, "color", rgba=_fmt(g.rgba))


def to_urdf(tree: KinematicTree) -> str:
    """The tree as a URDF document (string)."""
    robot = ET.Element("robot", name=tree.name)
    for link in tree.links:
        el = ET.SubElement(robot, "link", name=link.name)
        if link.inertial is not None:
            ine = ET.SubElement(el, "inertial")
            _origin_el(ine, link.inertial.origin)
            ET.SubElement(ine, "mass", value=_fmt([link.inertial.mass]))
            I = link.inertial.inertia
            ET.SubElement(
                ine,
                "inertia",
                ixx=_fmt([I[0, 0]]),
                ixy=_fmt([I[0, 1]]),
                ixz=_fmt([I[0, 2]]),
                iyy=_fmt([I[1, 1]]),
                iyz=_fmt([I[1, 2]]),
                izz=_fmt([I[2, 2]]),
            )
        for k, g in enumerate(link.visuals):
            _geometry_el(el, "visual", g, f"{link.name}_visual_{k}")
        for k, g in enumerate(link.collisions):
            _geometry_el(el, "collision", g, f"{link.name}_collision_{k}")
    for j in tree.joints:
        el = ET.SubElement(robot, "joint", name=j.name, type=j.type)
        _origin_el(el, j.origin)
        ET.SubElement(el, "parent", link=j.parent)
        ET.SubElement(el, "child", link=j.child)
        if j.is_moving:
            ET.SubElement(el, "axis", xyz=_fmt(j.axis))
            limit: dict[str, str] = {"effort": _fmt([j.effort]), "velocity": _fmt([j.velocity])}
            if j.type != "continuous":
                limit |= {"lower": _fmt([j.lower]), "upper": _fmt([j.upper])}
            ET.SubElement(el, "limit", attrib=limit)
            if j.damping or j.friction:
                ET.SubElement(
                    el, "dynamics", damping=_fmt([j.damping]), friction=_fmt([j.friction])
                )
            if j.mimic is not None:
                ET.SubElement(
                    el,
                    "mimic",
                    joint=j.mimic[0],
                    multiplier=_fmt([j.mimic[1]]),
                    offset=_fmt([j.mimic[2]]),
                )
    ET.indent(robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"


# --- parsing ------------------------------------------------------------------------------


def _floats(
    el: ET.Element, attr: str, n: int, where: str, default: str | None = None
) -> tuple[float, ...]:
    raw = el.get(attr, default)
    if raw is None:
        raise ModelError(f"{where}: <{el.tag}> needs attribute '{attr}' ({n} numbers)")
    try:
        vals = tuple(float(v) for v in raw.split())
    except ValueError:
        raise ModelError(f"{where}: <{el.tag} {attr}='{raw}'> is not {n} numbers") from None
    if len(vals) != n or not all(np.isfinite(vals)):
        raise ModelError(f"{where}: <{el.tag} {attr}='{raw}'> must be {n} finite numbers")
    return vals


def _origin(el: ET.Element, where: str) -> pin.SE3:
    o = el.find("origin")
    if o is None:
        return pin.SE3.Identity()
    xyz = _floats(o, "xyz", 3, where, "0 0 0")
    rpy = _floats(o, "rpy", 3, where, "0 0 0")
    return pin.SE3(rpy_to_matrix(rpy), np.array(xyz))


def _geometry(el: ET.Element, where: str, base_dir: Path | None) -> Geometry:
    geo = el.find("geometry")
    if geo is None or len(geo) == 0:
        raise ModelError(
            f"{where}: <{el.tag}> needs a <geometry> with box, sphere, cylinder or mesh"
        )
    shape = geo[0]
    origin = _origin(el, where)
    rgba: tuple[float, ...] = (0.6, 0.6, 0.65, 1.0)
    color = el.find("material/color")
    if color is not None:
        rgba = _floats(color, "rgba", 4, where)
    if shape.tag == "box":
        return Geometry("box", _floats(shape, "size", 3, where), origin, rgba)
    if shape.tag == "sphere":
        return Geometry("sphere", _floats(shape, "radius", 1, where), origin, rgba)
    if shape.tag == "cylinder":
        r = _floats(shape, "radius", 1, where)
        length = _floats(shape, "length", 1, where)
        return Geometry("cylinder", r + length, origin, rgba)
    if shape.tag == "mesh":
        filename = shape.get("filename")
        if not filename:
            raise ModelError(f"{where}: <mesh> needs a filename")
        path = resolve_mesh(filename, base_dir, where)
        return Geometry("mesh", _floats(shape, "scale", 3, where, "1 1 1"), origin, rgba, str(path))
    raise ModelError(f"{where}: unknown geometry <{shape.tag}>; valid: box, sphere, cylinder, mesh")


def _inertial(el: ET.Element, where: str) -> Inertial | None:
    ine = el.find("inertial")
    if ine is None:
        return None
    m_el, i_el = ine.find("mass"), ine.find("inertia")
    if m_el is None or i_el is None:
        raise ModelError(f"{where}: <inertial> needs <mass> and <inertia>")
    (mass,) = _floats(m_el, "value", 1, where)
    if mass < 0:
        raise ModelError(f"{where}: negative mass {mass}")
    v = {k: _floats(i_el, k, 1, where, "0")[0] for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
    inertia = np.array(
        [
            [v["ixx"], v["ixy"], v["ixz"]],
            [v["ixy"], v["iyy"], v["iyz"]],
            [v["ixz"], v["iyz"], v["izz"]],
        ]
    )
    return Inertial(mass, _origin(ine, where), inertia)


def _link(el: ET.Element, source: str, base_dir: Path | None, error_m: float) -> Link:
    lname = el.get("name")
    if not lname:
        raise ModelError(f"{source}: a <link> has no name")
    where = f"{source}, link '{lname}'"
    collisions = _convex(
        tuple(_geometry(c, where, base_dir) for c in el.findall("collision")), where, error_m
    )
    # visual meshes are drawn as they are (only what collides need be convex)
    visuals = tuple(_geometry(c, where, base_dir) for c in el.findall("visual"))
    return Link(lname, _inertial(el, where), collisions, visuals)


def _convex(geoms: tuple[Geometry, ...], where: str, error_m: float) -> tuple[Geometry, ...]:
    """Each mesh as its convex parts within ``error_m`` of it (uamkit.models.meshes);
    primitives as they are."""
    out: list[Geometry] = []
    for g in geoms:
        if g.kind != "mesh" or g.mesh_path is None:
            out.append(g)
            continue
        for part in convex_parts(Path(g.mesh_path), g.size, where, error_m):
            out.append(Geometry("mesh", (1.0, 1.0, 1.0), g.origin, g.rgba, str(part)))
    return tuple(out)


def _joint_options(el: ET.Element, jtype: str, where: str) -> dict[str, Any]:
    """Axis, limits, dynamics and mimic of a <joint>, as Joint keyword arguments."""
    kw: dict[str, Any] = {}
    axis_el = el.find("axis")
    if axis_el is not None:
        kw["axis"] = _floats(axis_el, "xyz", 3, where)
    elif jtype != "fixed":
        kw["axis"] = (1.0, 0.0, 0.0)  # the URDF default
    lim = el.find("limit")
    if lim is not None:
        kw["lower"] = _floats(lim, "lower", 1, where, "0")[0]
        kw["upper"] = _floats(lim, "upper", 1, where, "0")[0]
        kw["velocity"] = _floats(lim, "velocity", 1, where, "1")[0]
        kw["effort"] = _floats(lim, "effort", 1, where, "1")[0]
    elif jtype in ("revolute", "prismatic"):
        raise ModelError(f"{where}: a {jtype} joint needs <limit lower=... upper=...>")
    dyn = el.find("dynamics")
    if dyn is not None:
        kw["damping"] = _floats(dyn, "damping", 1, where, "0")[0]
        kw["friction"] = _floats(dyn, "friction", 1, where, "0")[0]
    mim = el.find("mimic")
    if mim is not None:
        kw["mimic"] = (
            mim.get("joint", ""),
            _floats(mim, "multiplier", 1, where, "1")[0],
            _floats(mim, "offset", 1, where, "0")[0],
        )
    return kw


def _joint(el: ET.Element, source: str) -> Joint:
    jname = el.get("name") or "?"
    where = f"{source}, joint '{jname}'"
    jtype = el.get("type", "")
    if jtype not in JOINT_TYPES:
        raise ModelError(f"{where}: unsupported type '{jtype}'; valid: {', '.join(JOINT_TYPES)}")
    parent, child = el.find("parent"), el.find("child")
    if parent is None or child is None or not parent.get("link") or not child.get("link"):
        raise ModelError(f"{where}: needs <parent link=...> and <child link=...>")
    return Joint(
        jname,
        jtype,
        parent.get("link", ""),
        child.get("link", ""),
        _origin(el, where),
        **_joint_options(el, jtype, where),
    )


def from_urdf(
    text: str, source: str = "<string>", base_dir: Path | None = None, error_m: float = ERROR_M
) -> KinematicTree:
    """Parse a URDF document; ``source`` names it in error messages; its collision meshes
    become convex parts within ``error_m`` of them."""
    try:
        robot = ET.fromstring(text)
    except ET.ParseError as exc:
        raise ModelError(f"{source}: not valid XML ({exc})") from None
    if robot.tag != "robot":
        raise ModelError(f"{source}: the root element must be <robot>, got <{robot.tag}>")
    name = robot.get("name") or "robot"
    links = tuple(_link(el, source, base_dir, error_m) for el in robot.findall("link"))
    joints = tuple(_joint(el, source) for el in robot.findall("joint"))
    try:
        return KinematicTree(name, links, joints)
    except ModelError as exc:
        raise ModelError(f"{source}: {exc}") from None


def load_urdf(path: str | Path, error_m: float = ERROR_M) -> KinematicTree:
    """Read a URDF file; relative mesh paths resolve against its folder; collision meshes
    become convex parts within ``error_m`` of them."""
    p = Path(path)
    if not p.is_file():
        raise ModelError(f"URDF file not found: {p}")
    return from_urdf(p.read_text(), source=str(p), base_dir=p.parent, error_m=error_m)
