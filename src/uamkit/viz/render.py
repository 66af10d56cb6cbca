"""Keyframes at the end of every step, and an animated GIF of the run, rendered offscreen with
MuJoCo on the CPU (``MUJOCO_GL=egl``; shadows off for speed)."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
from PIL import Image

from uamkit.errors import UamkitError
from uamkit.sim.loop import SimResult


def _camera(result: SimResult) -> mujoco.MjvCamera:
    d = result.world.data
    base = result.world.body("base_link")
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    xs = np.array([q[:3] for _, q in result.frames]) if result.frames else d.xpos[base][None]
    cam.lookat[:] = xs.mean(axis=0) + np.array([0.0, 0.0, -0.2])
    cam.distance = float(np.clip(np.ptp(xs, axis=0).max() * 1.3 + 1.8, 2.0, 6.0))
    cam.azimuth, cam.elevation = 135.0, -25.0
    # under a ceiling (a static shape entirely above where the robot flew) look from below it
    ceiling = _ceiling(result, float(xs[:, 2].max()))
    if ceiling is not None:
        height = cam.distance * np.sin(np.radians(-cam.elevation))
        room = ceiling - 0.15 - cam.lookat[2]
        if height > room:
            s = float(np.clip(room / cam.distance, -0.35, 0.42))
            cam.elevation = -float(np.degrees(np.arcsin(s)))
    return cam


def _ceiling(result: SimResult, top: float) -> float | None:
    """Lowest underside of the static shapes wholly above height ``top`` (None if none)."""
    m, d = result.world.model, result.world.data
    lows = []
    for g in range(m.ngeom):
        if m.geom_bodyid[g] != 0 or m.geom_type[g] != mujoco.mjtGeom.mjGEOM_BOX:
            continue  # the world's own boxes: the scenario's obstacles
        R = d.geom_xmat[g].reshape(3, 3)
        half_height = float(np.abs(R[2]) @ m.geom_size[g])
        low = float(d.geom_xpos[g][2]) - half_height
        if low > top:
            lows.append(low)
    return min(lows) if lows else None


def _renderer(result: SimResult, width: int, height: int) -> mujoco.Renderer:
    m = result.world.model
    m.vis.global_.offwidth = max(m.vis.global_.offwidth, width)
    m.vis.global_.offheight = max(m.vis.global_.offheight, height)
    r = mujoco.Renderer(m, height, width)
    return r


def _frame(
    renderer: mujoco.Renderer, result: SimResult, qpos: np.ndarray, cam: mujoco.MjvCamera
) -> np.ndarray:
    m = result.world.model
    d = mujoco.MjData(m)
    d.qpos[:] = qpos
    mujoco.mj_forward(m, d)
    opt = mujoco.MjvOption()
    opt.geomgroup[:] = 0
    opt.geomgroup[0] = 1  # obstacles
    opt.geomgroup[2] = 1  # visual shapes
    renderer.update_scene(d, cam, opt)
    renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
    return renderer.render()


def render_keyframes(
    result: SimResult, out: Path, width: int = 640, height: int = 480
) -> list[Path]:
    """One PNG per plan step, at the end of its last segment's motion."""
    out.mkdir(parents=True, exist_ok=True)
    if not result.frames:
        return []
    cam = _camera(result)
    times = np.array([t for t, _ in result.frames])
    renderer = _renderer(result, width, height)
    paths = []
    last = {}  # step -> end of its last segment
    for step, t_end in zip(result.segment_steps, result.segment_ends, strict=True):
        last[step] = t_end
    for k, t_end in enumerate(last[s] for s in sorted(last)):
        i = int(np.clip(np.searchsorted(times, t_end) - 1, 0, len(times) - 1))
        img = _frame(renderer, result, result.frames[i][1], cam)
        p = out / f"keyframe_{k + 1:02d}.png"
        Image.fromarray(img).save(p)
        paths.append(p)
    renderer.close()
    return paths


def render_animation(
    result: SimResult, path: Path, width: int = 480, height: int = 360, every: int = 1
) -> Path:
    """An animated GIF of the run (one frame per ``every`` snapshots, 10 snapshots a second)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    cam = _camera(result)
    renderer = _renderer(result, width, height)
    images = [Image.fromarray(_frame(renderer, result, q, cam)) for _, q in result.frames[::every]]
    renderer.close()
    if not images:
        raise UamkitError("no frames to animate (the run recorded no snapshots)")
    images[0].save(
        path, save_all=True, append_images=images[1:], duration=100 * every, loop=0, optimize=True
    )
    return path
