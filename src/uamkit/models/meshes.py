"""Mesh geometry of user objects: where a URDF's ``<mesh>`` file is, and its convex parts.

A mesh's file is found relative to its URDF, as an absolute or ``file://`` path, or as
``package://NAME/...``: in a folder NAME on ``UAMKIT_PACKAGE_PATH``, then on
``ROS_PACKAGE_PATH`` (folders separated by ``os.pathsep``), then above the URDF, then relative
to the URDF by the path's trailing parts down to the file name (how a dataset is unpacked:
its meshes beside the URDF, as ROS-free URDF tools find them too). STL, OBJ and PLY
load through trimesh, DAE too (with pycollada).

Every mesh becomes convex parts (STL files in a cache, one geometry each) that stand out of it
by no more than a stated bound (:data:`ERROR_M`, 2 mm unless the object's sidecar file sets
its own): each connected shell of the mesh (a handle modelled as its own shell stays its own
part) becomes its convex hull where the hull is within the bound, else it is decomposed with
CoACD, its threshold lowered until its parts are (:func:`decompose`, which also says how far
each part stands out, measured: :func:`part_error`). Convex parts are what both engines take exactly: coal gives signed
distances between convex shapes (the planner's gradients, the certified verifier's bounds),
and MuJoCo collides a mesh as its convex hull. The parts are cached by the file's content and
scale (``UAMKIT_CACHE``, default ``~/.cache/uamkit``), so a mesh is decomposed once.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from uamkit.errors import ModelError

_VERSION = "2"  # of the part files' layout: a new version decomposes again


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


ERROR_M = 0.002  # default bound on how far a convex part may stand out of its mesh
# CoACD's concavity thresholds (a share of the mesh's size), tried in turn until the parts
# stand out of the mesh by no more than the bound
COACD_THRESHOLDS = (0.05, 0.02, 0.01)  # (0.005 takes minutes on a simple mesh)
SAMPLES = 400  # points sampled on each part's surface to measure how far it stands out


@dataclass(frozen=True)
class Decomposition:
    """A mesh's convex parts (STL files), how far each stands out of the mesh (m: the
    largest distance from a point of the part outside the mesh's solid to its surface), the
    bound asked and how the parts were made."""

    parts: tuple[Path, ...]
    errors_m: tuple[float, ...]
    bound_m: float
    how: str

    @property
    def error_m(self) -> float:
        """The largest of the parts' errors."""
        return max(self.errors_m, default=0.0)


# every decomposition made or read in this process, by (mesh file, scale, bound): what
# `uamkit model --object` reports
DECOMPOSED: dict[tuple[str, tuple[float, ...], float], Decomposition] = {}


def convex_parts(
    path: Path, scale: tuple[float, ...], where: str, error_m: float = ERROR_M
) -> list[Path]:
    """STL files of the mesh's convex parts (made once, then read from the cache)."""
    d = decompose(path, scale, where, error_m)
    DECOMPOSED[(str(path), tuple(float(s) for s in scale), float(error_m))] = d
    return list(d.parts)


def decompose(
    path: Path, scale: tuple[float, ...], where: str, error_m: float = ERROR_M
) -> Decomposition:
    """The mesh as convex parts that stand out of it by at most ``error_m``: each connected
    piece of it (a handle modelled as its own shell stays its own part) as its hull where
    that is within the bound, else decomposed by CoACD, its threshold lowered until the parts
    are within the bound (:data:`COACD_THRESHOLDS`; where even the last is not, its parts,
    with their error stated). Made once, then read from the cache."""
    key = repr((tuple(float(s) for s in scale), float(error_m))).encode() + _VERSION.encode()
    folder = _cache_dir() / hashlib.sha256(path.read_bytes() + key).hexdigest()[:24]
    done = folder / "parts.json"
    if done.is_file():
        doc = json.loads(done.read_text())
        parts = tuple(folder / n for n in doc["parts"])
        if parts and all(p.is_file() for p in parts):
            return Decomposition(parts, tuple(doc["errors_m"]), doc["bound_m"], doc["how"])
    mesh = _load(path, scale, where)
    pieces: list[Any] = []
    errors: list[float] = []
    hows: list[str] = []
    shells = mesh.split(only_watertight=False) if mesh.body_count > 1 else [mesh]
    for shell in shells:
        got, errs, how = _shell_parts(shell, error_m)
        pieces += got
        errors += errs
        hows.append(how)
    how = f"{len(shells)} shell(s): " + "; ".join(sorted(set(hows)))
    folder.mkdir(parents=True, exist_ok=True)
    names = []
    for k, piece in enumerate(pieces):
        name = f"part_{k:03d}.stl"
        tmp = folder / f".{name}.{os.getpid()}"
        piece.export(tmp, file_type="stl")
        os.replace(tmp, folder / name)
        names.append(name)
    doc = {"parts": names, "errors_m": errors, "bound_m": error_m, "how": how}
    tmp = folder / f".parts.{os.getpid()}"
    tmp.write_text(json.dumps(doc))
    os.replace(tmp, done)
    return Decomposition(tuple(folder / n for n in names), tuple(errors), error_m, how)


def _shell_parts(shell: Any, error_m: float) -> tuple[list[Any], list[float], str]:
    """One connected shell as convex parts within ``error_m`` where they can be had."""
    hull = shell.convex_hull
    err = part_error(hull, shell)
    if err <= error_m:
        return [hull], [err], "hull"
    best: tuple[list[Any], list[float], str] = ([hull], [err], "hull")
    for threshold in COACD_THRESHOLDS:
        parts = _coacd(shell, threshold)
        errs = [part_error(p, shell) for p in parts]
        best = (parts, errs, f"CoACD at threshold {threshold}")
        if max(errs) <= error_m:
            break
    return best


def _coacd(mesh: Any, threshold: float) -> list[Any]:
    import coacd
    import trimesh

    coacd.set_log_level("error")
    parts = coacd.run_coacd(coacd.Mesh(mesh.vertices, mesh.faces), threshold=threshold, seed=0)
    return [trimesh.Trimesh(v, f).convex_hull for v, f in parts]


def part_error(part: Any, mesh: Any, samples: int = SAMPLES) -> float:
    """How far the convex ``part`` stands out of ``mesh``'s solid: the largest distance to
    the mesh's surface of the part's vertices and of points sampled on its surface that lie
    outside the solid (by winding number; a mesh with holes counts as closed over them)."""
    import trimesh

    rng = np.random.default_rng(0)
    points = np.vstack([part.vertices, trimesh.sample.sample_surface(part, samples, seed=rng)[0]])
    outside = points[winding_number(points, mesh.triangles) < 0.5]
    if len(outside) == 0:
        return 0.0
    return float(surface_distance(outside, mesh.triangles).max())


def winding_number(points: np.ndarray, triangles: np.ndarray, chunk: int = 64) -> np.ndarray:
    """The generalized winding number of a closed triangle surface at each point (1 inside,
    0 outside): the solid angles of the triangles (Van Oosterom and Strackee, 1983) over 4 pi."""
    out = np.empty(len(points))
    for s in range(0, len(points), chunk):
        v = triangles[None] - points[s : s + chunk, None, None, :]
        a, b, c = v[..., 0, :], v[..., 1, :], v[..., 2, :]
        la, lb, lc = (np.linalg.norm(x, axis=-1) for x in (a, b, c))
        det = np.einsum("nfi,nfi->nf", a, np.cross(b, c))
        dot = np.einsum
        den = (
            la * lb * lc
            + dot("nfi,nfi->nf", a, b) * lc
            + dot("nfi,nfi->nf", a, c) * lb
            + dot("nfi,nfi->nf", b, c) * la
        )
        out[s : s + chunk] = np.arctan2(det, den).sum(axis=1) / (2.0 * np.pi)
    return out


def surface_distance(points: np.ndarray, triangles: np.ndarray, chunk: int = 64) -> np.ndarray:
    """The distance from each point to the nearest of the triangles (the closest point on a
    triangle by its Voronoi regions: Ericson, Real-Time Collision Detection, 2005, 5.1.5)."""
    A, B, C = triangles[:, 0], triangles[:, 1], triangles[:, 2]
    AB, AC = B - A, C - A
    out = np.empty(len(points))
    tiny = 1e-30

    def safe(x: np.ndarray) -> np.ndarray:
        return np.where(np.abs(x) < tiny, tiny, x)

    for s in range(0, len(points), chunk):
        P = points[s : s + chunk, None, :]
        d1, d2 = (AB * (P - A)).sum(-1), (AC * (P - A)).sum(-1)
        d3, d4 = (AB * (P - B)).sum(-1), (AC * (P - B)).sum(-1)
        d5, d6 = (AB * (P - C)).sum(-1), (AC * (P - C)).sum(-1)
        va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
        denom = safe(va + vb + vc)
        Q = A + AB * (vb / denom)[..., None] + AC * (vc / denom)[..., None]
        t_ab = np.clip(d1 / safe(d1 - d3), 0, 1)[..., None]
        t_ac = np.clip(d2 / safe(d2 - d6), 0, 1)[..., None]
        t_bc = np.clip((d4 - d3) / safe((d4 - d3) + (d5 - d6)), 0, 1)[..., None]
        regions = (  # the later ones win: vertices over edges over the face
            ((va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0), B + (C - B) * t_bc),
            ((vb <= 0) & (d2 >= 0) & (d6 <= 0), A + AC * t_ac),
            ((vc <= 0) & (d1 >= 0) & (d3 <= 0), A + AB * t_ab),
            ((d6 >= 0) & (d5 <= d6), C + 0 * Q),
            ((d3 >= 0) & (d4 <= d3), B + 0 * Q),
            ((d1 <= 0) & (d2 <= 0), A + 0 * Q),
        )
        for mask, at in regions:
            Q = np.where(mask[..., None], at, Q)
        out[s : s + chunk] = np.linalg.norm(P - Q, axis=-1).min(axis=1)
    return out


def mesh_bounds(path: str | Path, scale: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray]:
    """The axis-aligned bounds of a mesh file, scaled, in its own frame."""
    mesh = _load(Path(path), scale, str(path))
    lo, hi = mesh.bounds
    return np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
