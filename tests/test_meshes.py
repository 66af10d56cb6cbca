"""Mesh files become convex parts: a convex mesh its hull, a concave one a decomposition that
keeps its hollow open; paths resolve relative, absolute and through package://."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

from uamkit.errors import ModelError
from uamkit.models import meshes


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    monkeypatch.setenv("UAMKIT_CACHE", str(tmp_path / "cache"))


def _u_shape() -> trimesh.Trimesh:
    """A tray: a floor and two walls, 0.4 m long; its hollow is what a hull would fill."""
    parts = [
        trimesh.creation.box((0.4, 0.02, 0.3)).apply_translation((0, 0.2, 0.15)),
        trimesh.creation.box((0.4, 0.02, 0.3)).apply_translation((0, -0.2, 0.15)),
        trimesh.creation.box((0.4, 0.42, 0.02)).apply_translation((0, 0, 0.01)),
    ]
    return trimesh.util.concatenate(parts)


def _inside(convex: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    """Which points lie inside a convex mesh (on the inner side of every face)."""
    side = np.einsum(
        "pfk,fk->pf", points[:, None, :] - convex.triangles[None, :, 0, :], convex.face_normals
    )
    return np.all(side <= 1e-9, axis=1)


def test_a_convex_mesh_is_its_hull_scaled(tmp_path):
    trimesh.creation.box((1.0, 2.0, 3.0)).export(tmp_path / "box.stl")
    (part,) = meshes.convex_parts(tmp_path / "box.stl", (0.5, 0.5, 0.5), "test")
    m = trimesh.load(part)
    np.testing.assert_allclose(m.extents, [0.5, 1.0, 1.5], atol=1e-9)
    assert meshes.convex_parts(tmp_path / "box.stl", (0.5, 0.5, 0.5), "test") == [part]  # cached


def test_a_concave_mesh_is_decomposed_and_keeps_its_hollow(tmp_path, monkeypatch):
    monkeypatch.setattr(
        meshes,
        "COACD_OPTIONS",
        {
            "threshold": 0.05,
            "mcts_iterations": 30,
            "mcts_nodes": 8,
            "resolution": 500,
            "preprocess_resolution": 30,
            "seed": 0,
        },
    )
    u = _u_shape()
    u.export(tmp_path / "tray.stl")
    parts = [trimesh.load(p) for p in meshes.convex_parts(tmp_path / "tray.stl", (1, 1, 1), "test")]
    assert len(parts) >= 3
    hollow = np.array([[0.0, 0.0, 0.15], [0.0, 0.1, 0.25], [0.1, -0.1, 0.1]])
    assert _inside(u.convex_hull, hollow).all()  # a hull would fill it
    for part in parts:
        assert not _inside(part, hollow).any()
    walls = np.array([[0.0, 0.2, 0.15], [0.0, -0.2, 0.15], [0.1, 0.0, 0.01]])
    assert all(any(_inside(p, w[None])[0] for p in parts) for w in walls)


def test_package_paths_resolve_as_ros_tools_and_datasets_do(tmp_path, monkeypatch):
    """``package://`` on ROS_PACKAGE_PATH, then relative to the URDF: the path's trailing
    parts (a dataset unpacked with its meshes beside the URDF), then the file name; each
    lookup says which rule found it."""
    monkeypatch.delenv("UAMKIT_PACKAGE_PATH", raising=False)
    ros = tmp_path / "ros" / "my_pkg" / "meshes"
    ros.mkdir(parents=True)
    trimesh.creation.box((1, 1, 1)).export(ros / "a.stl")
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(tmp_path / "ros"))
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    assert (
        meshes.resolve_mesh("package://my_pkg/meshes/a.stl", elsewhere, "here")
        == (ros / "a.stl").resolve()
    )
    assert "ROS_PACKAGE_PATH" in meshes.FOUND[(str(elsewhere), "package://my_pkg/meshes/a.stl")][1]
    monkeypatch.delenv("ROS_PACKAGE_PATH")
    dataset = tmp_path / "dataset" / "cabinet_7"  # the URDF and its meshes in one folder
    (dataset / "textured").mkdir(parents=True)
    trimesh.creation.box((1, 1, 1)).export(dataset / "textured" / "door.obj")
    trimesh.creation.box((1, 1, 1)).export(dataset / "carcass.obj")
    name = "package://PKG/assets/interactive/cabinet_7/textured/door.obj"
    assert (
        meshes.resolve_mesh(name, dataset, "here") == (dataset / "textured" / "door.obj").resolve()
    )
    assert meshes.FOUND[(str(dataset), name)][1] == "'textured/door.obj' beside the URDF"
    flat = "package://PKG/assets/interactive/cabinet_7/carcass.obj"
    assert meshes.resolve_mesh(flat, dataset, "here") == (dataset / "carcass.obj").resolve()
    assert meshes.FOUND[(str(dataset), flat)][1] == "the file name beside the URDF"
    with pytest.raises(ModelError, match="ROS_PACKAGE_PATH"):
        meshes.resolve_mesh("package://PKG/missing.obj", dataset, "here")


def test_mesh_paths_resolve_or_are_refused(tmp_path, monkeypatch):
    (tmp_path / "pkg" / "m").mkdir(parents=True)
    trimesh.creation.box((1, 1, 1)).export(tmp_path / "pkg" / "m" / "a.stl")
    urdf_dir = tmp_path / "pkg" / "urdf"
    urdf_dir.mkdir()
    found = meshes.resolve_mesh("package://pkg/m/a.stl", urdf_dir, "here")  # from the URDF up
    assert found == (tmp_path / "pkg" / "m" / "a.stl").resolve()
    assert meshes.resolve_mesh("../m/a.stl", urdf_dir, "here") == found
    assert meshes.resolve_mesh(f"file://{found}", None, "here") == found
    monkeypatch.setenv("UAMKIT_PACKAGE_PATH", str(tmp_path))
    assert meshes.resolve_mesh("package://pkg/m/a.stl", Path("/"), "here") == found
    with pytest.raises(ModelError, match="here: mesh file not found"):
        meshes.resolve_mesh("b.stl", urdf_dir, "here")
    with pytest.raises(ModelError, match=r"looked for 'a\.stl' in a folder 'other'"):
        meshes.resolve_mesh("package://other/a.stl", urdf_dir, "here")
    (tmp_path / "bad.stl").write_text("solid nothing\nendsolid\n")
    with pytest.raises(
        ModelError, match=r"here: mesh .*bad\.stl holds no triangles|cannot read mesh"
    ):
        meshes.convex_parts(tmp_path / "bad.stl", (1, 1, 1), "here")
