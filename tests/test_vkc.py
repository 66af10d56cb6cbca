"""Virtual kinematic chains: inversion, virtual base, virtual joint, exports."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from objects import multi_link_object
from uamkit.assets import asset_path
from uamkit.errors import ModelError
from uamkit.models.tree import Geometry
from uamkit.models.urdf import from_urdf, load_urdf
from uamkit.spatial import rpy_to_matrix
from uamkit.vkc import (
    VIRTUAL_BASE_JOINTS,
    Grasp,
    Held,
    Obstacle,
    SceneObject,
    build_vkc,
    invert_tree,
    object_link,
)


def _drawer():
    return load_urdf(asset_path("objects", "drawer_cabinet", "model.urdf"))


def _door():
    return load_urdf(asset_path("objects", "door_cabinet", "model.urdf"))


def _random_q(tree, rng):
    return {j.name: rng.uniform(j.lower, j.upper) for j in tree.moving_joints}


def _random_pose(rng):
    return pin.SE3(rpy_to_matrix(rng.uniform(-np.pi, np.pi, 3)), rng.uniform(-1, 1, 3))


@pytest.mark.parametrize(
    ("make", "grasp"),
    [(_drawer, "handle_grasp"), (_door, "handle_grasp"), (multi_link_object, "grasp")],
)
def test_inverted_tree_reproduces_every_link_pose(make, grasp, rng):
    """Re-rooted at the grasp link, every link's original frame lands where the original tree puts it."""
    tree = make()
    inv = invert_tree(tree, grasp)
    assert inv.tree.root == grasp
    assert {l.name for l in inv.tree.links} == set(tree.link_names)
    for _ in range(20):
        q = _random_q(tree, rng)
        X_W_root = _random_pose(rng)
        original = tree.link_poses(q, X_W_root)
        inverted = inv.tree.link_poses(q, original[grasp])
        for name, X in original.items():
            X_inv = inverted[name] * inv.original_frame(name)
            np.testing.assert_allclose(X_inv.homogeneous, X.homogeneous, atol=1e-12, err_msg=name)


def test_inversion_flips_axes_and_keeps_limits():
    """A path joint swaps parent and child, flips its axis, keeps its limits and its value."""
    tree = _drawer()
    inv = invert_tree(tree, "handle_grasp").tree
    j0, j1 = tree.joint("drawer_joint"), inv.joint("drawer_joint")
    assert (j1.parent, j1.child) == (j0.child, j0.parent)
    np.testing.assert_allclose(j1.axis, -np.asarray(j0.axis))
    assert (j1.lower, j1.upper) == (j0.lower, j0.upper)


def test_inverted_geometry_stays_in_place(rng):
    """Shapes and inertias re-expressed in the new link frames sit at the same world place."""
    tree = multi_link_object()
    inv = invert_tree(tree, "grasp")
    q = _random_q(tree, rng)
    orig = tree.link_poses(q, pin.SE3.Identity())
    new = inv.tree.link_poses(q, orig["grasp"])
    for link in tree.links:
        for g0, g1 in zip(link.collisions, inv.tree.link(link.name).collisions, strict=True):
            np.testing.assert_allclose(
                (new[link.name] * g1.origin).homogeneous,
                (orig[link.name] * g0.origin).homogeneous,
                atol=1e-12,
            )
        if link.inertial is not None:
            i1 = inv.tree.link(link.name).inertial
            np.testing.assert_allclose(
                (new[link.name] * i1.origin).translation,
                (orig[link.name] * link.inertial.origin).translation,
                atol=1e-12,
            )


def test_unknown_grasp_link_lists_the_links():
    """Inverting at a link that does not exist names the valid links."""
    with pytest.raises(ModelError, match=r"unknown link 'handel'.*handle_grasp"):
        invert_tree(_drawer(), "handel")


@pytest.mark.parametrize(
    ("make", "grasp"),
    [(_drawer, "handle_grasp"), (_door, "handle_grasp"), (multi_link_object, "grasp")],
)
def test_vkc_object_frames_match_the_original_tree(platform, make, grasp, rng):
    """In the Pinocchio VKC, object frames follow the original tree for any chain state."""
    tree = make()
    obj = SceneObject("obj", tree, pin.SE3.Identity(), {})
    vkc = build_vkc(
        platform,
        grasp=Grasp(obj, grasp, pin.SE3(rpy_to_matrix([0.1, 0.2, 0.3]), np.array([0.01, 0, 0.02]))),
    )
    moving = [j.name for j in tree.path_from_root(grasp) if j.is_moving]
    assert vkc.joint_names[:6] == VIRTUAL_BASE_JOINTS
    assert vkc.joint_names[6:10] == platform.arm_joint_names
    assert [n.removeprefix("obj__") for n in vkc.joint_names[10:]] == moving[::-1]
    data = vkc.model.createData()
    base_side = tree.path_from_root(grasp)[
        [j.is_moving for j in tree.path_from_root(grasp)].index(True)
    ].parent
    for _ in range(10):
        q = rng.uniform(np.maximum(vkc.lower, -2), np.minimum(vkc.upper, 2))
        pin.framesForwardKinematics(vkc.model, data, q)
        values = {n.removeprefix("obj__"): q[vkc.index(n)] for n in vkc.joint_names[10:]}
        X_W_base = data.oMf[vkc.object_frames[object_link("obj", base_side)]]
        # place the original tree so that its base-side link coincides, then compare the rest
        X_root_base = tree.link_poses(values)[base_side]
        original = tree.link_poses(values, X_W_base * X_root_base.inverse())
        for link in vkc.object_frames:
            name = link.removeprefix("obj__")
            np.testing.assert_allclose(
                data.oMf[vkc.object_frames[link]].homogeneous,
                original[name].homogeneous,
                atol=1e-10,
                err_msg=name,
            )
        # the grasp frame sits on the TCP through the virtual joint
        X_tcp = data.oMf[vkc.model.getFrameId("gripper_tcp")]
        np.testing.assert_allclose(
            (X_tcp * vkc.grasp.X_tcp_link).homogeneous, original[grasp].homogeneous, atol=1e-10
        )


def test_virtual_base_places_the_body_frame(platform, rng):
    """x, y, z, roll, pitch, yaw give p_WB = (x, y, z) and R_WB = Rx Ry Rz."""
    vkc = build_vkc(platform)
    assert vkc.nq == 10
    data = vkc.model.createData()
    for _ in range(10):
        q = rng.uniform(vkc.lower, vkc.upper)
        X = vkc.frame_pose(q, "base_link", data)
        x, y, z, r, p, yw = q[:6]
        R = (
            pin.exp3(np.array([r, 0, 0]))
            @ pin.exp3(np.array([0, p, 0]))
            @ pin.exp3(np.array([0, 0, yw]))
        )
        np.testing.assert_allclose(X.translation, [x, y, z], atol=1e-12)
        np.testing.assert_allclose(X.rotation, R, atol=1e-12)


def test_held_object_moves_with_the_gripper(platform, rng):
    """A carried object joins the chain rigidly at its grasp transform, with its geometry."""
    box = from_urdf(
        '<robot name="toy"><link name="body"><collision><geometry><box size="0.05 0.05 0.05"/></geometry></collision></link></robot>'
    )
    obj = SceneObject("toy", box, pin.SE3.Identity())
    X_tcp_obj = pin.SE3(np.eye(3), np.array([0, 0, 0.02]))
    vkc = build_vkc(platform, held=Held(obj, X_tcp_obj))
    assert vkc.nq == 10
    q = rng.uniform(vkc.lower, vkc.upper)
    X_tcp = vkc.frame_pose(q, "gripper_tcp")
    np.testing.assert_allclose(
        vkc.frame_pose(q, "toy__body").homogeneous, (X_tcp * X_tcp_obj).homogeneous, atol=1e-12
    )
    geoms = [vkc.model.frames[g.parentFrame].name for g in vkc.collision.geometryObjects]
    assert "toy__body" in geoms
    # checked against obstacles, never against the gripper holding it
    pairs = {frozenset((geoms[p.first], geoms[p.second])) for p in vkc.collision.collisionPairs}
    assert frozenset(("toy__body", "gripper_finger_left")) not in pairs
    assert frozenset(("toy__body", "generator_0")) in pairs


def test_collision_pairs_follow_the_rules(platform):
    """Adjacent links, the coupled fingers, static pairs and the grasped body are never checked."""
    obj = SceneObject("cab", _drawer(), pin.SE3(np.eye(3), np.array([1, 0, 0])))
    wall = Obstacle("wall", Geometry("box", (0.1, 1, 1)), pin.SE3(np.eye(3), np.array([-1, 0, 0])))
    vkc = build_vkc(platform, grasp=Grasp(obj, "handle_grasp"), obstacles=[wall])
    geoms = [vkc.model.frames[g.parentFrame].name for g in vkc.collision.geometryObjects]
    pairs = {frozenset((geoms[p.first], geoms[p.second])) for p in vkc.collision.collisionPairs}
    assert frozenset(("arm_link_1", "arm_link_2")) not in pairs
    assert frozenset(("gripper_finger_left", "gripper_finger_right")) not in pairs
    assert frozenset(("gripper_finger_left", "cab__handle")) not in pairs
    assert frozenset(("wall", "cab__carcass_0")) not in pairs
    assert frozenset(("cab__drawer", "cab__carcass_0")) not in pairs  # the drawer slides inside
    assert frozenset(("arm_link_2", "generator_0")) in pairs  # self-collision, eq. (10)
    assert frozenset(("generator_1", "wall")) in pairs
    assert frozenset(("generator_1", "cab__drawer")) in pairs


def test_the_gripper_may_touch_the_handle_not_the_drawer_behind_it(platform):
    """Approaching a grasp, the gripper's links may touch the shapes of the link the grasp
    frame is on (the handle), and only those: the drawer's front, rigid with the handle, stays
    an obstacle to the fingers (it is to the rest of the platform too)."""
    obj = SceneObject("cab", _drawer(), pin.SE3(np.eye(3), np.array([1, 0, 0])))
    vkc = build_vkc(platform, objects=[obj], touch=[("cab", "handle_grasp")])
    geoms = [vkc.model.frames[g.parentFrame].name for g in vkc.collision.geometryObjects]
    pairs = {frozenset((geoms[p.first], geoms[p.second])) for p in vkc.collision.collisionPairs}
    handle = [g for g in set(geoms) if g.startswith("cab__handle_")]
    front = [g for g in set(geoms) if g.startswith("cab__drawer_")]
    assert len(handle) == 3 and len(front) == 5  # the bar and its posts; the drawer's boxes
    for finger in ("gripper_finger_left", "gripper_finger_right", "arm_link_3"):
        assert not any(frozenset((finger, h)) in pairs for h in handle)
        assert all(frozenset((finger, f)) in pairs for f in front)
    assert all(frozenset(("generator_0", h)) in pairs for h in handle)


def test_exported_urdf_and_srdf_describe_the_same_chain(platform, tmp_path):
    """The URDF export loads into Pinocchio with the same joints; the SRDF names the groups."""
    obj = SceneObject("cab", _door(), pin.SE3(np.eye(3), np.array([1, 0, 0])))
    vkc = build_vkc(platform, grasp=Grasp(obj, "handle_grasp"))
    urdf = vkc.to_urdf()
    model = pin.buildModelFromXML(urdf, mimic=True)
    assert (
        tuple(model.names[j] for j in range(1, model.njoints) if model.nqs[j] > 0)
        == vkc.joint_names
    )
    srdf = vkc.to_srdf()
    assert f'tip_link="{vkc.tip_link}"' in srdf and 'base_link="world"' in srdf
    assert srdf.count("<disable_collisions") == len(vkc.disabled_pairs)
    # the round trip through our own parser keeps the tree
    again = from_urdf(urdf)
    assert again.link_names == vkc.tree.link_names
    for j0, j1 in zip(vkc.tree.joints, again.joints, strict=True):
        assert (j0.name, j0.type, j0.parent, j0.child) == (j1.name, j1.type, j1.parent, j1.child)
        np.testing.assert_allclose(j0.origin.homogeneous, j1.origin.homogeneous, atol=1e-8)
    for l0, l1 in zip(vkc.tree.links, again.links, strict=True):
        for g0, g1 in zip(l0.collisions, l1.collisions, strict=True):
            np.testing.assert_allclose(g0.origin.homogeneous, g1.origin.homogeneous, atol=1e-8)
