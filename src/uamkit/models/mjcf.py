"""MuJoCo models generated from kinematic trees (``mujoco.MjSpec``), and the platform's
physics model with rotors, motor lag, saturation and arm actuators.

Mapping from a :class:`KinematicTree`:

* a link becomes a body; revolute/continuous joints become hinges, prismatic joints slides
  (limits, damping and friction kept); mimic joints become joint equality constraints;
* a massless, shapeless link between two moving joints (a gimbal ring) is folded away: both
  joints go into the child body, which MuJoCo applies in order, as the URDF chain does;
* a massless, shapeless link on a fixed joint becomes a site (rotors, TCP, grasp frames);
  other fixed-joint links become welded child bodies;
* collision shapes become contact geoms (group 3), visual shapes display-only geoms (group 2).
"""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin

from uamkit.models.params import GRIPPER_JOINT, PlatformParams, default_params
from uamkit.models.platform import BASE_LINK, ROTOR_SPIN, build_tree, generator_link
from uamkit.models.tree import Geometry, Joint, KinematicTree, Link
from uamkit.spatial import quat_wxyz

VISUAL_GROUP = 2
COLLISION_GROUP = 3
_TINY_MASS_KG = 1e-6


def _is_bare(link: Link) -> bool:
    return link.inertial is None and not link.collisions and not link.visuals


def _set_pose(el, X: pin.SE3) -> None:
    el.pos = np.asarray(X.translation, dtype=float)
    el.quat = quat_wxyz(X.rotation)


def _add_geom(
    spec: mujoco.MjSpec, body, g: Geometry, X_body_link: pin.SE3, name: str, collision: bool
) -> None:
    geom = body.add_geom(name=name)
    if g.kind == "box":
        geom.type = mujoco.mjtGeom.mjGEOM_BOX
        geom.size = 0.5 * np.asarray(g.size)
    elif g.kind == "sphere":
        geom.type = mujoco.mjtGeom.mjGEOM_SPHERE
        geom.size = [g.size[0], 0.0, 0.0]
    elif g.kind == "cylinder":
        geom.type = mujoco.mjtGeom.mjGEOM_CYLINDER
        geom.size = [g.size[0], 0.5 * g.size[1], 0.0]
    else:  # a convex mesh part (uamkit.models.meshes): MuJoCo collides its hull, exactly it
        mesh = spec.add_mesh(name=f"{name}_mesh", file=str(g.mesh_path))
        mesh.scale = np.asarray(g.size, dtype=float)
        geom.type = mujoco.mjtGeom.mjGEOM_MESH
        geom.meshname = mesh.name
    _set_pose(geom, X_body_link * g.origin)
    geom.rgba = np.asarray(g.rgba, dtype=float)
    geom.mass = 0.0
    if collision:
        geom.group = COLLISION_GROUP
        geom.rgba = np.array([*g.rgba[:3], 0.4])
    else:
        geom.group = VISUAL_GROUP
        geom.contype = 0
        geom.conaffinity = 0


def _set_inertial(body, link: Link, X_body_link: pin.SE3) -> None:
    body.explicitinertial = True
    if link.inertial is None or link.inertial.mass <= 0.0:
        body.mass = _TINY_MASS_KG
        body.inertia = np.full(3, 1e-10)
        return
    ine = link.inertial
    X = X_body_link * ine.origin
    evals, evecs = np.linalg.eigh(ine.inertia)
    if np.linalg.det(evecs) < 0:
        evecs[:, 0] *= -1.0
    body.mass = ine.mass
    body.ipos = np.asarray(X.translation, dtype=float)
    body.iquat = quat_wxyz(X.rotation @ evecs)
    body.inertia = np.maximum(evals, 1e-12)


def _add_joint(body, j: Joint, prefix: str) -> None:
    mj = body.add_joint(name=prefix + j.name)
    mj.type = mujoco.mjtJoint.mjJNT_SLIDE if j.type == "prismatic" else mujoco.mjtJoint.mjJNT_HINGE
    mj.axis = np.asarray(j.axis, dtype=float)
    mj.damping = [j.damping, 0.0, 0.0]
    mj.frictionloss = j.friction
    if j.type in ("revolute", "prismatic"):
        mj.limited = mujoco.mjtLimited.mjLIMITED_TRUE
        mj.range = [j.lower, j.upper]
    else:
        mj.limited = mujoco.mjtLimited.mjLIMITED_FALSE


def _fill_body(
    spec, body, tree: KinematicTree, link: Link, X_body_link: pin.SE3, prefix: str
) -> None:
    """Put ``link`` (at X_body_link in ``body``) and its subtree into ``body``."""
    for k, g in enumerate(link.collisions):
        _add_geom(spec, body, g, X_body_link, f"{prefix}{link.name}_collision_{k}", True)
    for k, g in enumerate(link.visuals):
        _add_geom(spec, body, g, X_body_link, f"{prefix}{link.name}_visual_{k}", False)
    for j in tree.child_joints(link.name):
        child = tree.link(j.child)
        if not j.is_moving and _is_bare(child):
            site = body.add_site(name=prefix + child.name)
            _set_pose(site, X_body_link * j.origin)
            _fill_body(spec, body, tree, child, X_body_link * j.origin, prefix)
            continue
        joints = [j] if j.is_moving else []
        target = child
        grand = tree.child_joints(child.name)
        if (
            j.is_moving
            and _is_bare(child)
            and len(grand) == 1
            and grand[0].is_moving
            and (grand[0].origin.isIdentity())
        ):
            joints.append(grand[0])
            target = tree.link(grand[0].child)
        sub = body.add_body(name=prefix + target.name)
        _set_pose(sub, X_body_link * j.origin)
        for jj in joints:
            _add_joint(sub, jj, prefix)
        _set_inertial(sub, target, pin.SE3.Identity())
        _fill_body(spec, sub, tree, target, pin.SE3.Identity(), prefix)


def add_tree(
    spec: mujoco.MjSpec,
    tree: KinematicTree,
    X_W_root: pin.SE3 | None = None,
    *,
    prefix: str = "",
    free: bool = False,
):
    """Add ``tree`` to ``spec``'s world at ``X_W_root``; ``free`` gives its root a free joint."""
    root = tree.link(tree.root)
    body = spec.worldbody.add_body(name=prefix + root.name)
    _set_pose(body, X_W_root if X_W_root is not None else pin.SE3.Identity())
    if free:
        body.add_freejoint(name=prefix + root.name + "_free")
    if free or root.inertial is not None:
        _set_inertial(body, root, pin.SE3.Identity())
    _fill_body(spec, body, tree, root, pin.SE3.Identity(), prefix)
    for j in tree.joints:
        if j.mimic is not None:
            eq = spec.add_equality(name=f"{prefix}{j.name}_mimic")
            eq.type = mujoco.mjtEq.mjEQ_JOINT
            eq.name1 = prefix + j.name
            eq.name2 = prefix + j.mimic[0]
            eq.data[:5] = [j.mimic[2], j.mimic[1], 0.0, 0.0, 0.0]
    return body


def new_spec() -> mujoco.MjSpec:
    """An empty spec with angles in radians (MuJoCo's compiler defaults to degrees)."""
    spec = mujoco.MjSpec()
    spec.compiler.degree = False
    return spec


def rotor_actuator_name(i: int, k: int) -> str:
    """Actuator name of rotor ``k`` of generator ``i``."""
    return f"{generator_link(i)}_rotor_{k}"


def add_platform(
    spec: mujoco.MjSpec, params: PlatformParams, X_W_B: pin.SE3 | None = None, prefix: str = ""
):
    """Add the UAM with its actuators: 16 rotors (first-order lag, 0..t_max, yaw drag torque),
    arm joint torque motors, and a position-servoed gripper."""
    tree = build_tree(params)
    body = add_tree(spec, tree, X_W_B, prefix=prefix, free=True)
    g = params.generator
    for i in range(params.n_generators):
        for k in range(g.rotor_count):
            name = rotor_actuator_name(i, k)
            act = spec.add_actuator(name=prefix + name)
            act.trntype = mujoco.mjtTrn.mjTRN_SITE
            act.target = prefix + name
            act.dyntype = mujoco.mjtDyn.mjDYN_FILTEREXACT
            act.dynprm[0] = g.rotor_time_constant_s
            act.gaintype = mujoco.mjtGain.mjGAIN_FIXED
            act.gainprm[0] = 1.0
            act.biastype = mujoco.mjtBias.mjBIAS_NONE
            act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
            act.ctrlrange = [g.rotor_thrust_min_n, g.rotor_thrust_max_n]
            act.gear = [0.0, 0.0, 1.0, 0.0, 0.0, -ROTOR_SPIN[k] * g.rotor_torque_coefficient_m]
    for j in params.arm.joints:
        act = spec.add_actuator(name=prefix + j.name)
        act.trntype = mujoco.mjtTrn.mjTRN_JOINT
        act.target = prefix + j.name
        act.gainprm[0] = 1.0
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.ctrlrange = [-j.effort_max_nm, j.effort_max_nm]
    gr = params.arm.gripper
    act = spec.add_actuator(name=prefix + GRIPPER_JOINT)
    act.trntype = mujoco.mjtTrn.mjTRN_JOINT
    act.target = prefix + GRIPPER_JOINT
    act.set_to_position(kp=200.0, kv=2.0)
    act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
    act.ctrlrange = [0.5 * gr.opening_min_m, 0.5 * gr.opening_max_m]
    act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
    act.forcerange = [-gr.effort_max_n, gr.effort_max_n]
    return body


def platform_spec(
    params: PlatformParams | None = None, timestep_s: float = 0.001, X_W_B: pin.SE3 | None = None
) -> mujoco.MjSpec:
    """A MuJoCo spec with just the platform (and a floor), gravity from ``params``."""
    p = params or default_params()
    spec = new_spec()
    spec.modelname = p.name
    spec.option.timestep = timestep_s
    spec.option.gravity = [0.0, 0.0, -p.gravity_m_s2]
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    add_platform(spec, p, X_W_B if X_W_B is not None else pin.SE3(np.eye(3), np.array([0, 0, 1.0])))
    return spec


def platform_mjcf(params: PlatformParams | None = None) -> str:
    """The platform's MuJoCo model as MJCF XML."""
    spec = platform_spec(params)
    spec.compile()
    return spec.to_xml()


__all__ = [
    "BASE_LINK",
    "add_platform",
    "add_tree",
    "platform_mjcf",
    "platform_spec",
    "rotor_actuator_name",
]
