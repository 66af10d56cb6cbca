"""The UAM platform as a kinematic tree generated from :class:`PlatformParams`, and its
Pinocchio model (URDF with collision geometry).

Frame names (the body frame ``base_link`` is the paper's F_B):

* ``base_link``: central frame; ``electronics``: the unitemised remainder, fixed to it;
* ``generator_<i>_gimbal`` / ``generator_<i>``: after the tilting (alpha, joint
  ``generator_<i>_tilt``, about the radial axis) and twisting (beta, ``generator_<i>_twist``,
  about the tangential axis) joints: the quadcopter, F_i; ``generator_<i>_rotor_<k>``: rotors;
* ``arm_link_<j>`` after ``arm_joint_<j>``; fingers ``gripper_finger_left/right`` on the
  prismatic joint ``gripper`` (value: half the opening, m; the right finger mimics it);
* ``gripper_tcp``: tool centre point, z axis pointing out of the gripper (approach
  direction), y axis along the finger motion.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from uamkit.models.params import GRIPPER_JOINT, PlatformParams, RigidBody, default_params
from uamkit.models.tree import Geometry, Inertial, Joint, KinematicTree, Link
from uamkit.models.urdf import to_urdf
from uamkit.spatial import se3

BASE_LINK = "base_link"
TCP_FRAME = "gripper_tcp"
# the planning model's virtual base (Sec. IV-A): x, y, z prismatic, then roll, pitch, yaw
# revolute, so that R_WB = R_x R_y R_z; the robot's planning joints are these, then q_M
VIRTUAL_BASE_JOINTS = ("base_x", "base_y", "base_z", "base_roll", "base_pitch", "base_yaw")
ROTOR_SPIN = (1.0, -1.0, 1.0, -1.0)
# Link pairs that cannot touch by construction: the coupled fingers never close fully, and the
# wrist roll turns the fingers about the axis of arm link 2, keeping their distance.
NEVER_COLLIDE = (
    ("gripper_finger_left", "gripper_finger_right"),
    ("arm_link_2", "gripper_finger_left"),
    ("arm_link_2", "gripper_finger_right"),
)  # +1: counter-clockwise seen from above (reaction torque -z)

_FRAME_RGBA = (0.25, 0.25, 0.28, 1.0)
_GEN_RGBA = (0.15, 0.45, 0.85, 1.0)
_ARM_RGBA = (0.85, 0.55, 0.15, 1.0)
_GRIP_RGBA = (0.35, 0.35, 0.35, 1.0)


def generator_link(i: int) -> str:
    """Link name of quadcopter ``i`` (0-based)."""
    return f"generator_{i}"


def gimbal_joint_names(i: int) -> tuple[str, str]:
    """(tilting alpha, twisting beta) joint names of generator ``i``."""
    return f"generator_{i}_tilt", f"generator_{i}_twist"


def rotor_positions_m(params: PlatformParams) -> np.ndarray:
    """Rotor centres in the quadcopter frame, "x" layout, shape (4, 3)."""
    a = params.generator.rotor_arm_m
    angles = [math.pi / 4 + k * math.pi / 2 for k in range(params.generator.rotor_count)]
    return np.array([[a * math.cos(t), a * math.sin(t), 0.012] for t in angles])


def _inertial(body: RigidBody) -> Inertial:
    return Inertial(body.mass_kg, se3(body.com_m), body.inertia_kgm2)


def _frame_links(p: PlatformParams) -> tuple[list[Link], list[Joint]]:
    tubes = []
    for psi in p.generator.yaw_offsets_rad:
        L = p.generator.arm_length_m
        tubes.append(
            Geometry(
                "cylinder",
                (0.006, L),
                se3(
                    (0.5 * L * math.cos(psi), 0.5 * L * math.sin(psi), 0.0), (0.0, math.pi / 2, psi)
                ),
                _FRAME_RGBA,
            )
        )
    box = Geometry("box", p.frame.collision_box_m, rgba=_FRAME_RGBA)
    base = Link(BASE_LINK, _inertial(p.frame.body), (box,), (box, *tubes))
    electronics = Link("electronics", _inertial(p.remainder))
    return [base, electronics], [Joint("electronics_mount", "fixed", BASE_LINK, "electronics")]


def _generator_links(p: PlatformParams) -> tuple[list[Link], list[Joint]]:
    g = p.generator
    links: list[Link] = []
    joints: list[Joint] = []
    d = p.generator_positions_m()
    rotors = rotor_positions_m(p)
    for i, psi in enumerate(g.yaw_offsets_rad):
        tilt, twist = gimbal_joint_names(i)
        name = generator_link(i)
        links.append(Link(f"{name}_gimbal"))
        visuals = [Geometry("box", (0.09, 0.09, 0.02), rgba=_GEN_RGBA)]
        visuals += [
            Geometry("cylinder", (0.038, 0.004), se3(r), (0.7, 0.7, 0.7, 0.6)) for r in rotors
        ]
        links.append(
            Link(
                name,
                _inertial(g.body),
                (Geometry("sphere", (g.collision_radius_m,)),),
                tuple(visuals),
            )
        )
        lim: dict[str, Any] = {
            "lower": -g.gimbal_range_rad,
            "upper": g.gimbal_range_rad,
            "velocity": g.gimbal_rate_max_rad_s,
            "effort": 0.0,
            "damping": g.gimbal_damping_nms,
        }
        joints.append(
            Joint(
                tilt,
                # a full turn of range is a continuous joint (the authors' CAD): the tilting
                # angle wraps instead of stopping at +-pi, which a flip about that axis needs
                "continuous" if g.gimbal_range_rad >= math.pi - 1e-9 else "revolute",
                BASE_LINK,
                f"{name}_gimbal",
                se3(d[i], (0, 0, psi)),
                (1.0, 0.0, 0.0),
                **lim,
            )
        )
        joints.append(Joint(twist, "revolute", f"{name}_gimbal", name, axis=(0.0, 1.0, 0.0), **lim))
        for k, r in enumerate(rotors):
            links.append(Link(f"{name}_rotor_{k}"))
            joints.append(
                Joint(f"{name}_rotor_{k}_mount", "fixed", name, f"{name}_rotor_{k}", se3(r))
            )
    return links, joints


def _arm_links(p: PlatformParams) -> tuple[list[Link], list[Joint]]:
    links: list[Link] = []
    joints: list[Joint] = []
    parent = BASE_LINK
    offset = np.asarray(p.arm.mount_m)
    for k, j in enumerate(p.arm.joints):
        name = f"arm_link_{k + 1}"
        box = Geometry("box", j.collision_box_m, se3(j.collision_offset_m), _ARM_RGBA)
        links.append(Link(name, _inertial(j.link), (box,), (box,)))
        joints.append(
            Joint(
                j.name,
                "revolute",
                parent,
                name,
                se3(offset + np.asarray(j.offset_m)),
                j.axis,
                j.lower_rad,
                j.upper_rad,
                j.velocity_max_rad_s,
                j.effort_max_nm,
                damping=1e-3,
            )
        )
        parent, offset = name, np.zeros(3)
    gr = p.arm.gripper
    t = gr.finger_size_m[1]
    finger_box = Geometry(
        "box", gr.finger_size_m, se3((0.0, 0.5 * t, -0.5 * gr.finger_size_m[2])), _GRIP_RGBA
    )
    palm = np.asarray(gr.palm_offset_m)
    lim: dict[str, Any] = {
        "lower": 0.5 * gr.opening_min_m,
        "upper": 0.5 * gr.opening_max_m,
        "velocity": gr.velocity_max_m_s,
        "effort": gr.effort_max_n,
    }
    for side, sign in (("left", 1.0), ("right", -1.0)):
        name = f"gripper_finger_{side}"
        box = (
            finger_box
            if sign > 0
            else Geometry(
                "box",
                gr.finger_size_m,
                se3((0.0, -0.5 * t, -0.5 * gr.finger_size_m[2])),
                _GRIP_RGBA,
            )
        )
        links.append(Link(name, _inertial(gr.finger), (box,), (box,)))
        joints.append(
            Joint(
                GRIPPER_JOINT if sign > 0 else f"{GRIPPER_JOINT}_right",
                "prismatic",
                parent,
                name,
                se3(palm),
                (0.0, sign, 0.0),
                mimic=None if sign > 0 else (GRIPPER_JOINT, 1.0, 0.0),
                **lim,
            )
        )
    links.append(Link(TCP_FRAME))
    joints.append(
        Joint(
            f"{TCP_FRAME}_mount",
            "fixed",
            parent,
            TCP_FRAME,
            se3(gr.tcp_offset_m, (0.0, math.pi, 0.0)),
        )
    )
    return links, joints


def build_tree(params: PlatformParams | None = None) -> KinematicTree:
    """The platform's kinematic tree (body frame at the root)."""
    p = params or default_params()
    links: list[Link] = []
    joints: list[Joint] = []
    for part in (_frame_links, _generator_links, _arm_links):
        part_links, part_joints = part(p)
        links += part_links
        joints += part_joints
    return KinematicTree(p.name, tuple(links), tuple(joints))


@dataclass(frozen=True, eq=False)
class PlatformModel:
    """Pinocchio models of the platform, built from one parameter set.

    ``model`` is fixed-base (the body frame is the universe): joint order is the eight gimbal
    joints, then q_M (arm joints and gripper). ``floating`` is the same with a free-flyer root.
    """

    params: PlatformParams
    tree: KinematicTree
    urdf: str
    model: pin.Model
    floating: pin.Model
    collision: pin.GeometryModel

    @property
    def arm_joint_names(self) -> tuple[str, ...]:
        """Names of q_M in order."""
        return self.params.arm.joint_names

    @property
    def palm_joint(self) -> str:
        """The last revolute arm joint: its child (the palm link) is where the gripper holds
        what it carries."""
        return [n for n in self.arm_joint_names if self.tree.joint(n).type == "revolute"][-1]

    @property
    def robot_joint_names(self) -> tuple[str, ...]:
        """The robot's planning joints: the virtual base, then q_M (the paper's 6 + 4)."""
        return (*VIRTUAL_BASE_JOINTS, *self.arm_joint_names)

    def arm_q_indices(self, model: pin.Model | None = None) -> np.ndarray:
        """Indices of q_M in the configuration vector of ``model`` (default: fixed-base)."""
        m = model or self.model
        return np.array([m.idx_qs[m.getJointId(n)] for n in self.arm_joint_names])

    def configuration(self, q_M: np.ndarray, model: pin.Model | None = None) -> np.ndarray:
        """Full configuration with gimbals at zero (and the base at the origin if floating)."""
        m = model or self.model
        q = pin.neutral(m)
        q[self.arm_q_indices(m)] = np.asarray(q_M, dtype=float)
        return q

    def neutral_arm(self) -> np.ndarray:
        """q_M with every arm joint at 0 and the gripper half open."""
        q = np.zeros(len(self.arm_joint_names))
        g = self.params.arm.gripper
        q[-1] = 0.25 * (g.opening_min_m + g.opening_max_m)
        return q


def build_platform(params: PlatformParams | None = None) -> PlatformModel:
    """Generate the tree, URDF and Pinocchio models from ``params`` (default: the paper's UAM)."""
    p = params or default_params()
    tree = build_tree(p)
    urdf = to_urdf(tree)
    model = pin.buildModelFromXML(urdf, mimic=True)
    floating = pin.buildModelFromXML(urdf, pin.JointModelFreeFlyer(), mimic=True)
    collision = pin.buildGeomFromUrdfString(model, urdf, pin.COLLISION)
    return PlatformModel(p, tree, urdf, model, floating, collision)


@functools.cache
def default_platform() -> PlatformModel:
    """The paper's UAM, built once per process."""
    return build_platform()
