"""A cabinet as articulated-object datasets publish it (for ``uamkit bench meshes`` and the
tests): its URDF names
its meshes ``package://PKG/assets/interactive/cabinet_7/...`` while they lie beside it; its
door's link and joint share one name; the carcass is one concave mesh; the door is a thin
panel with a thin bar handle 15 mm beside the carcass's side wall, and overlaps the carcass
by 8 mm at rest; the door has a zero inertia and the carcass none. It adds nothing uamkit
needs but a grasp frame, in the sidecar file (the URDF stays as published).

The same cabinet built from boxes (:func:`box_urdf`) is what its planning time is measured
against, and :func:`write_task` writes the task the two are planned and flown in: grasp the
handle, open the door, let go, grasp it again, close it.

``python -m uamkit.bench.dataset_cabinet DIR`` writes it to DIR.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

CARCASS = (0.40, 0.50, 0.50)  # outer size (m), open at +x
WALL_M = 0.015
PANEL = (0.0086, 0.49, 0.48)  # the door's thickness, width and height
OVERLAP_M = 0.008  # the panel reaches this far into the carcass's front edge at rest
HANDLE_WIDTH_M = 0.008  # the bar, across (y) and deep (x)
HANDLE_PROUD_M = 0.038  # the bar's front face from the panel
HANDLE_LENGTH_M = 0.12
WALL_GAP_M = 0.015  # from the bar's side to the plane of the carcass's side wall


def pocket_box(outer: tuple[float, float, float], wall: float) -> trimesh.Trimesh:
    """One connected, closed mesh: a box of size ``outer`` (centred) with a pocket open at +x,
    its walls ``wall`` thick (16 vertices, 28 triangles)."""
    X, Y, Z = (0.5 * s for s in outer)
    xi, yi, zi = -X + wall, Y - wall, Z - wall
    V: list[tuple[float, float, float]] = []

    def v(p: tuple[float, float, float]) -> int:
        V.append(p)
        return len(V) - 1

    o = {(a, b, c): v((a * X, b * Y, c * Z)) for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)}
    f = {(b, c): v((X, b * yi, c * zi)) for b in (-1, 1) for c in (-1, 1)}
    k = {(b, c): v((xi, b * yi, c * zi)) for b in (-1, 1) for c in (-1, 1)}
    F: list[tuple[int, int, int]] = []

    def quad(a: int, b: int, c: int, d: int) -> None:
        F.extend([(a, b, c), (a, c, d)])

    quad(o[-1, -1, -1], o[-1, -1, 1], o[-1, 1, 1], o[-1, 1, -1])
    quad(o[-1, 1, -1], o[-1, 1, 1], o[1, 1, 1], o[1, 1, -1])
    quad(o[-1, -1, -1], o[1, -1, -1], o[1, -1, 1], o[-1, -1, 1])
    quad(o[-1, -1, 1], o[1, -1, 1], o[1, 1, 1], o[-1, 1, 1])
    quad(o[-1, -1, -1], o[-1, 1, -1], o[1, 1, -1], o[1, -1, -1])
    rim = [o[1, -1, -1], o[1, 1, -1], o[1, 1, 1], o[1, -1, 1]]
    front = [f[-1, -1], f[1, -1], f[1, 1], f[-1, 1]]
    back = [k[-1, -1], k[1, -1], k[1, 1], k[-1, 1]]
    for i in range(4):
        quad(rim[i], rim[(i + 1) % 4], front[(i + 1) % 4], front[i])
        quad(front[i], front[(i + 1) % 4], back[(i + 1) % 4], back[i])
    quad(back[0], back[1], back[2], back[3])
    mesh = trimesh.Trimesh(np.array(V), np.array(F), process=True)
    trimesh.repair.fix_normals(mesh)
    return mesh


def _box(size: tuple[float, float, float], centre: tuple[float, float, float]) -> trimesh.Trimesh:
    return trimesh.creation.box(size).apply_translation(centre)


def door_mesh(overlap_m: float = OVERLAP_M) -> trimesh.Trimesh:
    """The door in its joint's frame (the hinge at the origin, the panel toward -y), reaching
    ``overlap_m`` into the carcass: the panel and, as shells of their own, the bar and its
    two posts."""
    t, w, h = PANEL
    x0 = -overlap_m
    panel = _box((t, w, h), (x0 + 0.5 * t, -0.5 * w, 0.0))
    face = x0 + t
    y_bar = -(CARCASS[1] - WALL_GAP_M - 0.5 * HANDLE_WIDTH_M)  # the wall's plane at y = -0.50
    bar = _box(
        (HANDLE_WIDTH_M, HANDLE_WIDTH_M, HANDLE_LENGTH_M),
        (face + HANDLE_PROUD_M - 0.5 * HANDLE_WIDTH_M, y_bar, 0.0),
    )
    post_len = HANDLE_PROUD_M - HANDLE_WIDTH_M
    posts = [
        _box(
            (post_len, HANDLE_WIDTH_M, HANDLE_WIDTH_M),
            (face + 0.5 * post_len, y_bar, s * 0.05),
        )
        for s in (-1.0, 1.0)
    ]
    door: Any = trimesh.util.concatenate([panel, bar, *posts])
    return door


def grasp_position(overlap_m: float = OVERLAP_M) -> tuple[float, float, float]:
    """The bar's centre in the door's frame."""
    face = -overlap_m + PANEL[0]
    y_bar = -(CARCASS[1] - WALL_GAP_M - 0.5 * HANDLE_WIDTH_M)
    return (face + HANDLE_PROUD_M - 0.5 * HANDLE_WIDTH_M, y_bar, 0.0)


URDF = """<?xml version="1.0"?>
<robot name="cabinet_7">
  <link name="base"/>
  <link name="carcass">
    <visual><origin xyz="0 0 0.25"/><geometry>
      <mesh filename="package://PKG/assets/interactive/cabinet_7/carcass.obj"/></geometry></visual>
    <collision><origin xyz="0 0 0.25"/><geometry>
      <mesh filename="package://PKG/assets/interactive/cabinet_7/carcass.obj"/></geometry></collision>
  </link>
  <joint name="carcass" type="fixed"><parent link="base"/><child link="carcass"/></joint>
  <link name="door">
    <inertial><mass value="0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>
    <visual><geometry>
      <mesh filename="package://PKG/assets/interactive/cabinet_7/door.obj"/></geometry></visual>
    <collision><geometry>
      <mesh filename="package://PKG/assets/interactive/cabinet_7/door.obj"/></geometry></collision>
  </link>
  <joint name="door" type="revolute">
    <parent link="carcass"/><child link="door"/>
    <origin xyz="0.20 0.25 0.25"/><axis xyz="0 0 -1"/>
    <limit lower="-1.57" upper="0" effort="20" velocity="1.0"/>
    <dynamics damping="0.5" friction="0.05"/>
  </joint>
</robot>
"""


def sidecar(overlap_m: float = OVERLAP_M) -> str:
    """The one thing added: the grasp frame on the bar (approach -x, fingers along y), with
    the bar's grasp region and what a goal-level task needs of the door."""
    x, y, z = grasp_position(overlap_m)
    return f"""# added beside the published URDF: a grasp frame on the door's bar
[frames.handle_grasp]
link = "door"
position = [{x:.4f}, {y:.4f}, {z:.4f}]
rpy = [0.0, -1.5707963267948966, 0.0]

# anywhere along the middle 7 cm of the bar, approached within 0.3 rad of straight on
[grasps.handle_grasp]
lower = [-0.035, 0.0, 0.0, -0.3, 0.0, 0.0]
upper = [0.035, 0.0, 0.0, 0.3, 0.0, 0.0]

[joints.door]
handle = "handle_grasp"
"""


def write(folder: Path, overlap_m: float = OVERLAP_M) -> Path:
    """Write the cabinet into ``folder`` (its door ``overlap_m`` into the carcass at rest);
    returns its URDF's path."""
    folder.mkdir(parents=True, exist_ok=True)
    pocket_box(CARCASS, WALL_M).export(folder / "carcass.obj")
    door_mesh(overlap_m).export(folder / "door.obj")
    (folder / "mobility.urdf").write_text(URDF)
    (folder / "mobility.uamkit.toml").write_text(sidecar(overlap_m))
    return folder / "mobility.urdf"


def _box_el(size: tuple[float, ...], centre: tuple[float, ...]) -> str:
    xyz = " ".join(f"{v:.5g}" for v in centre)
    dims = " ".join(f"{v:.5g}" for v in size)
    return f'<collision><origin xyz="{xyz}"/><geometry><box size="{dims}"/></geometry></collision>'


def box_urdf() -> str:
    """The same cabinet, its carcass and door as boxes (what a hand-built model would be)."""
    X, Y, Z = CARCASS
    w = WALL_M
    carcass = [
        ((w, Y, Z), (-0.5 * X + 0.5 * w, 0, 0.5 * Z)),  # back
        ((X, w, Z), (0, 0.5 * Y - 0.5 * w, 0.5 * Z)),  # sides
        ((X, w, Z), (0, -0.5 * Y + 0.5 * w, 0.5 * Z)),
        ((X, Y, w), (0, 0, Z - 0.5 * w)),  # top, bottom
        ((X, Y, w), (0, 0, 0.5 * w)),
    ]
    t, wd, h = PANEL
    face = -OVERLAP_M + t
    gx, gy, _ = grasp_position()
    post = HANDLE_PROUD_M - HANDLE_WIDTH_M
    door = [
        ((t, wd, h), (-OVERLAP_M + 0.5 * t, -0.5 * wd, 0)),
        ((HANDLE_WIDTH_M, HANDLE_WIDTH_M, HANDLE_LENGTH_M), (gx, gy, 0)),
        ((post, HANDLE_WIDTH_M, HANDLE_WIDTH_M), (face + 0.5 * post, gy, 0.05)),
        ((post, HANDLE_WIDTH_M, HANDLE_WIDTH_M), (face + 0.5 * post, gy, -0.05)),
    ]
    text = URDF.replace("cabinet_7", "cabinet_7_boxes")
    for link, boxes in (("carcass", carcass), ("door", door)):
        start = text.index(f'<link name="{link}">')
        end = text.index("</link>", start)
        body = text[start:end]
        cut = body.index("<collision>")
        text = text[:start] + body[:cut] + "".join(_box_el(*b) for b in boxes) + text[end:]
    return text


TASK = """name = "{name}"
seed = 0
[planner]
max_generator_twist_rad = 0.9
[robot]
start = {{ base_x = 2.1, base_y = -0.3, base_z = 1.1 }}
[[objects]]
name = "cabinet"
urdf = "{urdf}"
position = [1.0, 0.0, 0.5]
[[obstacles]]
name = "cabinet_stand"
box = [0.30, 0.40, 0.50]
position = [0.96, 0.0, 0.25]
[[obstacles]]
name = "floor"
box = [6.0, 6.0, 0.02]
position = [1.0, 0.0, -0.01]
[[steps]]
name = "grasp the handle"
action = "grasp"
object = "cabinet"
link = "handle_grasp"
[[steps]]
name = "open the door"
action = "articulate"
object = "cabinet"
joint = "door"
value = -1.2
[[steps]]
name = "let go of the handle"
action = "release"
[[steps]]
name = "grasp the handle again"
action = "grasp"
object = "cabinet"
link = "handle_grasp"
[[steps]]
name = "close the door"
action = "articulate"
object = "cabinet"
joint = "door"
value = 0.0
"""


def write_task(folder: Path, boxes: bool = False, overlap_m: float = OVERLAP_M) -> Path:
    """The cabinet (``boxes``: built from boxes; its door ``overlap_m`` into the carcass) and
    its five-step task in ``folder``; returns the scenario file."""
    urdf = write(folder / "cabinet_7", overlap_m)
    if boxes:
        urdf = urdf.with_name("boxes.urdf")
        urdf.write_text(box_urdf())
        urdf.with_name("boxes.uamkit.toml").write_text(sidecar())
    name = "dataset_cabinet_boxes" if boxes else "dataset_cabinet"
    path = folder / f"{name}.toml"
    path.write_text(TASK.format(name=name, urdf=urdf.relative_to(folder).as_posix()))
    return path


if __name__ == "__main__":  # pragma: no cover
    print(write(Path(sys.argv[1])))
