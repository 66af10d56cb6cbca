"""Mesh geometry of user objects: where a URDF's ``<mesh>`` file is, and its convex parts.

A mesh's file is found relative to its URDF, as an absolute or ``file://`` path, or as
``package://NAME/...`` in a folder NAME on the search path (``UAMKIT_PACKAGE_PATH``, folders
separated by ``os.pathsep``, then the URDF's own folder and those above it). STL, OBJ and PLY
load through trimesh, DAE too (with pycollada).

Every mesh becomes convex parts (STL files in a cache, one geometry each): a mesh that is
(nearly) convex becomes its convex hull; a concave one (a cabinet's carcass as one mesh) is
decomposed with CoACD. Convex parts are what both engines take exactly: coal gives signed
distances between convex shapes (the planner's gradients, the certified verifier's bounds),
and MuJoCo collides a mesh as its convex hull. The parts are cached by the file's content and
scale (``UAMKIT_CACHE``, default ``~/.cache/uamkit``), so a mesh is decomposed once.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numpy as np

from uamkit.errors import ModelError

CONVEX_RATIO = 0.97  # a mesh whose volume is this share of its hull's counts as convex
# CoACD's settings (its defaults: a simple concave mesh takes half a minute, once)
COACD_OPTIONS: dict[str, object] = {"threshold": 0.05, "seed": 0}
_VERSION = "1"  # of the part files' layout: a new version decomposes again


def _search_path(base_dir: Path | None) -> list[Path]:
    env = [Path(p) for p in os.environ.get("UAMKIT_PACKAGE_PATH", "").split(os.pathsep) if p]
    here = [base_dir.resolve(), *base_dir.resolve().parents] if base_dir is not None else []
    return env + here


def resolve_mesh(filename: str, base_dir: Path | None, where: str) -> Path:
    """The mesh file a URDF names; refuses one that is not there, saying where it looked."""
    if filename.startswith("package://"):
        rest = filename.removeprefix("package://")
        package, _, inner = rest.partition("/")
        places = _search_path(base_dir)
        for root in places:
            for candidate in (
                root / package / inner,
                root / inner if root.name == package else None,
            ):
                if candidate is not None and candidate.is_file():
                    return candidate.resolve()
        listed = ", ".join(str(p) for p in places) or "(none)"
        raise ModelError(
            f"{where}: mesh '{filename}' not found: no folder '{package}' holding '{inner}' on "
            f"the search path (UAMKIT_PACKAGE_PATH, then the URDF's folders: {listed})"
        )
    path = Path(filename.removeprefix("file://"))
    if not path.is_absolute() and base_dir is not None:
        path = base_dir / path
    if not path.is_file():
        raise ModelError(f"{where}: mesh file not found: {path}")
    return path.resolve()


def _cache_dir() -> Path:
    return Path(os.environ.get("UAMKIT_CACHE", Path.home() / ".cache" / "uamkit")) / "meshes"


def _load(path: Path, scale: tuple[float, ...], where: str):  # -> trimesh.Trimesh
    import trimesh

    try:
        mesh = trimesh.load(path, force="mesh")
    except Exception as exc:  # trimesh raises many kinds; the file is what is wrong
        raise ModelError(f"{where}: cannot read mesh {path}: {exc}") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ModelError(f"{where}: mesh {path} holds no triangles")
    mesh.apply_scale(np.asarray(scale, dtype=float))
    return mesh


def convex_parts(path: Path, scale: tuple[float, ...], where: str) -> list[Path]:
    """STL files of the mesh's convex parts (made once, then read from the cache)."""
    digest = hashlib.sha256(
        path.read_bytes() + repr(tuple(float(s) for s in scale)).encode() + _VERSION.encode()
    ).hexdigest()[:24]
    folder = _cache_dir() / digest
    done = folder / "parts.txt"
    if done.is_file():
        parts = [folder / n for n in done.read_text().split()]
        if parts and all(p.is_file() for p in parts):
            return parts
    mesh = _load(path, scale, where)
    hull = mesh.convex_hull
    convex = mesh.is_watertight and hull.volume > 0 and mesh.volume >= CONVEX_RATIO * hull.volume
    pieces = [hull] if convex else _decompose(mesh)
    folder.mkdir(parents=True, exist_ok=True)
    names = []
    for k, piece in enumerate(pieces):
        name = f"part_{k:03d}.stl"
        tmp = folder / f".{name}.{os.getpid()}"
        piece.export(tmp, file_type="stl")
        os.replace(tmp, folder / name)
        names.append(name)
    tmp = folder / f".parts.{os.getpid()}"
    tmp.write_text("\n".join(names) + "\n")
    os.replace(tmp, done)
    return [folder / n for n in names]


def _decompose(mesh):  # -> list[trimesh.Trimesh]
    import coacd
    import trimesh

    coacd.set_log_level("error")
    parts = coacd.run_coacd(coacd.Mesh(mesh.vertices, mesh.faces), **COACD_OPTIONS)
    return [trimesh.Trimesh(v, f).convex_hull for v, f in parts]


def mesh_bounds(path: str | Path, scale: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray]:
    """The axis-aligned bounds of a mesh file, scaled, in its own frame."""
    mesh = _load(Path(path), scale, str(path))
    lo, hi = mesh.bounds
    return np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
