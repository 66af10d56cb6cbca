"""Mesh geometry of user objects: where a URDF's ``<mesh>`` file is, and its convex parts.

A mesh's file is found relative to its URDF, as an absolute or ``file://`` path, or as
``package://NAME/...``: in a folder NAME on ``UAMKIT_PACKAGE_PATH``, then on
``ROS_PACKAGE_PATH`` (folders separated by ``os.pathsep``), then above the URDF, then relative
to the URDF by the path's trailing parts down to the file name (how a dataset is unpacked:
its meshes beside the URDF, as ROS-free URDF tools find them too). STL, OBJ and PLY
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


def _package_roots() -> list[tuple[str, Path]]:
    """The folders ``package://`` names are looked up in, each with where it came from:
    ``UAMKIT_PACKAGE_PATH``, then ``ROS_PACKAGE_PATH`` (as ROS tools do)."""
    out = []
    for var in ("UAMKIT_PACKAGE_PATH", "ROS_PACKAGE_PATH"):
        out += [(var, Path(p)) for p in os.environ.get(var, "").split(os.pathsep) if p]
    return out


def _package_candidates(package: str, inner: str, base_dir: Path | None) -> list[tuple[str, Path]]:
    """Where ``package://PACKAGE/INNER`` may be, in order, with how each was found: a folder
    PACKAGE on the package paths (or one of them named PACKAGE), then above the URDF, then
    relative to the URDF: the path's trailing parts (a dataset unpacked with its meshes
    beside the URDF), down to the file name alone."""
    out: list[tuple[str, Path]] = []
    for var, root in _package_roots():
        out.append((f"package '{package}' on {var}", root / package / inner))
        if root.name == package:
            out.append((f"package '{package}' on {var}", root / inner))
    if base_dir is None:
        return out
    base = base_dir.resolve()
    for root in (base, *base.parents):
        out.append((f"a folder '{package}' above the URDF", root / package / inner))
        if root.name == package:
            out.append((f"the URDF's package folder '{package}'", root / inner))
    parts = Path(inner).parts
    for k in range(len(parts)):
        tail = Path(*parts[k:])
        how = (
            "the file name beside the URDF" if k == len(parts) - 1 else f"'{tail}' beside the URDF"
        )
        out.append((how, base / tail))
    return out


# how each mesh file a URDF named was found (filename as written -> (path, how)); read by
# `uamkit model --object` to say which rule it used
FOUND: dict[tuple[str, str], tuple[Path, str]] = {}


def resolve_mesh(filename: str, base_dir: Path | None, where: str) -> Path:
    """The mesh file a URDF names; refuses one that is not there, saying where it looked.
    ``package://`` is looked up as :func:`_package_candidates` says; ``file://``, relative
    (to the URDF) and absolute paths as they are."""
    if filename.startswith("package://"):
        rest = filename.removeprefix("package://")
        package, _, inner = rest.partition("/")
        tried = _package_candidates(package, inner, base_dir)
        for how, candidate in tried:
            if candidate.is_file():
                FOUND[(str(base_dir), filename)] = (candidate.resolve(), how)
                return candidate.resolve()
        listed = ", ".join(dict.fromkeys(str(c.parent) for _, c in tried)) or "(none)"
        raise ModelError(
            f"{where}: mesh '{filename}' not found: looked for '{inner}' in a folder "
            f"'{package}' on UAMKIT_PACKAGE_PATH and ROS_PACKAGE_PATH and above the URDF, then "
            f"for its trailing parts beside the URDF (in: {listed})"
        )
    path = Path(filename.removeprefix("file://"))
    if not path.is_absolute() and base_dir is not None:
        path = base_dir / path
    if not path.is_file():
        raise ModelError(f"{where}: mesh file not found: {path}")
    FOUND[(str(base_dir), filename)] = (path.resolve(), "as written")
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
