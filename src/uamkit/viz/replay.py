"""A self-contained HTML replay of a run (viser's scene serializer): the platform, arm and
objects moving as simulated, the planned path drawn, a play bar; it opens offline."""

from __future__ import annotations

import contextlib
import io
import socket
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from uamkit.io import write_text_atomic
from uamkit.models.mjcf import COLLISION_GROUP
from uamkit.sim.loop import SimResult


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _rgb(rgba: np.ndarray) -> tuple[int, int, int]:
    return tuple(int(255 * float(np.clip(c, 0.0, 1.0))) for c in rgba[:3])  # type: ignore[return-value]


def _add_geom(
    scene: Any,
    name: str,
    m: mujoco.MjModel,
    g: int,
    pos: np.ndarray,
    quat: np.ndarray,
    opacity: float | None = None,
) -> None:
    size, color = m.geom_size[g], _rgb(m.geom_rgba[g])
    if opacity is None and m.geom_rgba[g][3] < 1.0:
        opacity = float(m.geom_rgba[g][3])  # floors and ceilings see-through
    kind = m.geom_type[g]
    if kind == mujoco.mjtGeom.mjGEOM_BOX:
        scene.add_box(
            name, color=color, dimensions=tuple(2 * size), position=pos, wxyz=quat, opacity=opacity
        )
    elif kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        scene.add_icosphere(
            name, radius=float(size[0]), color=color, position=pos, wxyz=quat, opacity=opacity
        )
    elif kind == mujoco.mjtGeom.mjGEOM_MESH:  # a user object's convex mesh part
        mid = int(m.geom_dataid[g])
        v0, nv = int(m.mesh_vertadr[mid]), int(m.mesh_vertnum[mid])
        f0, nf = int(m.mesh_faceadr[mid]), int(m.mesh_facenum[mid])
        scene.add_mesh_simple(
            name,
            vertices=np.asarray(m.mesh_vert[v0 : v0 + nv], dtype=np.float32),
            faces=np.asarray(m.mesh_face[f0 : f0 + nf], dtype=np.uint32),
            color=color,
            position=pos,
            wxyz=quat,
            opacity=opacity,
        )
    elif kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
        scene.add_cylinder(
            name,
            radius=float(size[0]),
            height=float(2 * size[1]),
            color=color,
            position=pos,
            wxyz=quat,
            opacity=opacity,
        )


def write_replay(result: SimResult, reference_path: np.ndarray, path: Path, fps: int = 10) -> Path:
    """Write the replay page; ``reference_path`` (K, 3) is the planned body path."""
    import viser

    m = result.world.model
    d = mujoco.MjData(m)
    if result.frames:
        d.qpos[:] = result.frames[0][1]
    mujoco.mj_forward(m, d)
    quiet = io.StringIO()
    with contextlib.redirect_stdout(quiet), contextlib.redirect_stderr(quiet):  # viser's banner
        server = viser.ViserServer(host="127.0.0.1", port=_free_port(), verbose=False)
    try:
        scene = server.scene
        scene.set_up_direction("+z")
        xs = np.array([q[:3] for _, q in result.frames]) if result.frames else d.xpos[1][None]
        centre = xs.mean(axis=0)
        server.initial_camera.look_at = tuple(centre)
        server.initial_camera.position = tuple(centre + np.array([2.2, -2.2, 1.6]))
        serializer = server.get_scene_serializer()
        scene.add_grid("/grid", width=6.0, height=6.0, position=(1.0, 0.0, 0.0))
        moving = [b for b in range(1, m.nbody) if m.body_weldid[b] != 0]
        handles = {}
        for b in moving:
            handles[b] = scene.add_frame(
                f"/body_{b}", show_axes=False, position=d.xpos[b], wxyz=d.xquat[b]
            )
        for g in range(m.ngeom):
            if (
                m.geom_group[g] == COLLISION_GROUP
                and m.geom_contype[g] == 0
                and m.body_weldid[m.geom_bodyid[g]] != 0
            ):
                continue  # the robot's planning shapes: show its visual ones
            if m.geom_group[g] == COLLISION_GROUP and m.geom_bodyid[g] != 0:
                continue  # objects: their visual shapes
            b = int(m.geom_bodyid[g])
            if b in handles:
                _add_geom(scene, f"/body_{b}/geom_{g}", m, g, m.geom_pos[g], m.geom_quat[g])
            else:
                quat = np.zeros(4)
                mujoco.mju_mat2Quat(quat, d.geom_xmat[g])
                big = (
                    m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX
                    and float(np.max(m.geom_size[g])) > 1.0
                )
                _add_geom(
                    scene, f"/static/geom_{g}", m, g, d.geom_xpos[g], quat, 0.25 if big else None
                )
        pts = np.asarray(reference_path, dtype=float)
        if len(pts) >= 2:
            scene.add_spline_catmull_rom(
                "/planned_path",
                points=pts[:: max(1, len(pts) // 400)],
                color=(30, 120, 220),
                thickness=0.01,
            )
        step = max(1, round(10 / fps))
        for _, qpos in result.frames[::step]:
            d.qpos[:] = qpos
            mujoco.mj_kinematics(m, d)
            for b, h in handles.items():
                h.position = d.xpos[b].copy()
                h.wxyz = d.xquat[b].copy()
            serializer.insert_sleep(step / 10)
        page = serializer.as_html()
    finally:
        with contextlib.redirect_stdout(quiet), contextlib.redirect_stderr(quiet):
            server.stop()
    return write_text_atomic(path, page)
