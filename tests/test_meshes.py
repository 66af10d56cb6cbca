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
        trimesh.creation.box((0.38, 0.40, 0.02)).apply_translation(
            (0, 0, 0.01)
        ),  # no shared vertex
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


def test_shells_are_parts_of_their_own(tmp_path):
    """A tray modelled as three boxes (three shells, no vertex shared): each is its own
    part, exactly."""
    u = _u_shape()
    u.export(tmp_path / "tray.obj")
    d = meshes.decompose(tmp_path / "tray.obj", (1, 1, 1), "test")
    assert len(d.parts) == 3 and d.error_m < 1e-6
    hollow = np.array([[0.0, 0.0, 0.15], [0.0, 0.1, 0.25], [0.1, -0.1, 0.1]])
    assert _inside(u.convex_hull, hollow).all()  # a hull would fill it
    for part in (trimesh.load(p) for p in d.parts):
        assert not _inside(part, hollow).any()


def test_a_concave_mesh_is_decomposed_within_the_bound(tmp_path):
    """One connected open-fronted box (a carcass as datasets model it): its hull stands
    21 cm out of it; CoACD's parts, the threshold lowered until they are, within 2 mm;
    measured independently of the decomposition's own report."""
    from uamkit.bench.dataset_cabinet import pocket_box

    box = pocket_box((0.40, 0.50, 0.50), 0.015)
    assert box.is_watertight and box.body_count == 1
    box.export(tmp_path / "carcass.obj")
    assert meshes.part_error(box.convex_hull, box) > 0.2
    d = meshes.decompose(tmp_path / "carcass.obj", (1, 1, 1), "test")
    assert d.bound_m == meshes.ERROR_M and d.error_m <= meshes.ERROR_M, d
    parts = [trimesh.load(p) for p in d.parts]
    rng = np.random.default_rng(1)
    probe = np.vstack([trimesh.sample.sample_surface(p, 300, seed=rng)[0] for p in parts])
    outside = probe[meshes.winding_number(probe, box.triangles) < 0.5]
    if len(outside):
        assert meshes.surface_distance(outside, box.triangles).max() <= meshes.ERROR_M + 1e-9
    # the pocket stays open: its middle is in no part
    middle = np.array([[0.05, 0.0, 0.0], [0.1, 0.1, 0.1], [-0.1, -0.15, -0.15]])
    assert not any(_inside(p, middle).any() for p in parts)
    assert meshes.decompose(tmp_path / "carcass.obj", (1, 1, 1), "test").parts == d.parts  # cached


def test_point_distances_and_winding_numbers_against_a_box():
    """The error measure's two pieces on a unit cube: inside/outside and distances."""
    cube = trimesh.creation.box((1.0, 1.0, 1.0))
    pts = np.array(
        [[0.0, 0.0, 0.0], [0.4, 0.4, 0.4], [1.0, 0.0, 0.0], [1.0, 1.0, 1.0], [0, 0, -0.7]]
    )
    w = meshes.winding_number(pts, cube.triangles)
    np.testing.assert_allclose(w, [1, 1, 0, 0, 0], atol=1e-9)
    d = meshes.surface_distance(pts, cube.triangles)
    np.testing.assert_allclose(d, [0.5, 0.1, 0.5, np.sqrt(3) * 0.5, 0.2], atol=1e-9)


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
