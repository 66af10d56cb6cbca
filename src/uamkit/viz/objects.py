"""``uamkit model --object URDF``: what uamkit makes of an object model, and a picture of its
collision parts over its visual meshes.

The summary says how each mesh file was found (``package://`` rules), into how many convex
parts each collision mesh went and how far the parts stand out of it (against the bound),
which links had no mass and what was filled in, and what the sidecar file declares.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from uamkit.models import meshes
from uamkit.models.affordances import load_object
from uamkit.models.tree import Geometry, KinematicTree


def object_summary(urdf: Path) -> tuple[KinematicTree, dict[str, Any]]:
    """The object as a scene loads it, and what was done to get there."""
    tree, affordances, notes = load_object(urdf)
    base = str(urdf.parent)
    found = [
        {"file": name, "path": str(path), "how": how}
        for (folder, name), (path, how) in meshes.FOUND.items()
        if folder == base
    ]
    parts = [
        {
            "mesh": path,
            "parts": len(d.parts),
            "error_m": d.error_m,
            "bound_m": bound,
            "how": d.how,
        }
        for (path, _scale, bound), d in meshes.DECOMPOSED.items()
        if any(f["path"] == path for f in found)
    ]
    summary = {
        "name": tree.name,
        "links": [link.name for link in tree.links],
        "moving_joints": [
            {"name": j.name, "type": j.type, "lower": j.lower, "upper": j.upper}
            for j in tree.moving_joints
        ],
        "meshes_found": found,
        "collision_meshes": parts,
        "filled": list(notes),
        "declares": {
            key: sorted(getattr(affordances, key))
            for key in ("grasps", "surfaces", "joints", "containers", "receptacles", "plugs")
            if getattr(affordances, key)
        },
    }
    return tree, summary


def format_object_summary(s: dict[str, Any]) -> str:
    """The summary as text."""
    lines = [
        f"object '{s['name']}': {len(s['links'])} links, {len(s['moving_joints'])} moving joints"
    ]
    for j in s["moving_joints"]:
        lines.append(f"  joint {j['name']} ({j['type']}, {j['lower']:g} .. {j['upper']:g})")
    for f in s["meshes_found"]:
        lines.append(f"  mesh {f['file']}: {f['path']} ({f['how']})")
    for p in s["collision_meshes"]:
        ok = "within" if p["error_m"] <= p["bound_m"] else "BEYOND"
        lines.append(
            f"  collision {Path(p['mesh']).name}: {p['parts']} convex parts, standing out of "
            f"the mesh by {1000 * p['error_m']:.2f} mm at most ({ok} the {1000 * p['bound_m']:.1f} "
            f"mm bound; {p['how']})"
        )
    lines += [f"  filled: {n}" for n in s["filled"]]
    for key, names in s["declares"].items():
        lines.append(f"  declares {key}: {', '.join(names)}")
    return "\n".join(lines)


def _triangles(g: Geometry) -> np.ndarray:
    """A shape's triangles (T, 3, 3) in its own frame."""
    import trimesh

    mesh: Any
    if g.kind == "mesh":
        mesh = trimesh.load(Path(g.mesh_path or ""), force="mesh")
        mesh.apply_scale(np.asarray(g.size, dtype=float))
    elif g.kind == "box":
        mesh = trimesh.creation.box(g.size)
    elif g.kind == "cylinder":
        mesh = trimesh.creation.cylinder(radius=g.size[0], height=g.size[1], sections=24)
    else:
        mesh = trimesh.creation.icosphere(2, radius=g.size[0])
    return np.asarray(mesh.triangles)


def plot_collision_parts(
    tree: KinematicTree, out: Path, joints: dict[str, float] | None = None
) -> Path:
    """A picture of the object at ``joints`` (default: each moving joint half way through its
    range, a door half open): its visual shapes in grey, each convex collision part in a
    colour of its own, over them."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    if joints is None:
        joints = {j.name: 0.5 * (j.lower + j.upper) for j in tree.moving_joints}
    poses = tree.link_poses(joints)
    fig = plt.figure(figsize=(8, 6))
    ax = fig.add_subplot(projection="3d")
    cmap = plt.get_cmap("tab20")
    every = []
    k = 0
    for link in tree.links:
        X = poses[link.name]
        for g, kind in [
            *((g, "visual") for g in link.visuals),
            *((g, "part") for g in link.collisions),
        ]:
            T = X * g.origin
            tri = _triangles(g) @ T.rotation.T + T.translation
            every.append(tri.reshape(-1, 3))
            if kind == "visual":
                ax.add_collection3d(
                    Poly3DCollection(tri, facecolor=(0.6, 0.6, 0.6, 0.15), edgecolor="none")
                )
            else:
                color = cmap(k % 20)
                ax.add_collection3d(
                    Poly3DCollection(
                        tri,
                        facecolor=(*color[:3], 0.45),
                        edgecolor=(*color[:3], 0.8),
                        linewidth=0.2,
                    )
                )
                k += 1
    pts = np.vstack(every) if every else np.zeros((1, 3))
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    mid, half = 0.5 * (lo + hi), 0.5 * float((hi - lo).max()) + 1e-3
    ax.set_xlim(mid[0] - half, mid[0] + half)
    ax.set_ylim(mid[1] - half, mid[1] + half)
    ax.set_zlim(mid[2] - half, mid[2] + half)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title(f"{tree.name}: {k} convex collision parts (colours) over the visual shapes (grey)")
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


__all__ = ["format_object_summary", "object_summary", "plot_collision_parts"]
