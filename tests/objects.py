"""Object models written for the tests (not shipped): a multi-link articulated tree."""

from __future__ import annotations

import numpy as np

from uamkit.models.tree import Geometry, Inertial, Joint, KinematicTree, Link
from uamkit.spatial import se3


def _box(size, xyz=(0.0, 0.0, 0.0)):
    return Geometry("box", size, se3(xyz))


def _link(name, size, xyz=(0.0, 0.0, 0.0)):
    return Link(name, Inertial(0.2, se3(xyz), np.diag([1e-3, 2e-3, 2.5e-3])), (_box(size, xyz),))


def multi_link_object() -> KinematicTree:
    """root -R(z)-> arm -P(tilted)-> slider -fixed-> handle -fixed-> grasp, with side branches."""
    links = (
        _link("root", (0.3, 0.3, 0.05)),
        _link("arm", (0.3, 0.04, 0.04), (0.15, 0.0, 0.0)),
        _link("slider", (0.1, 0.05, 0.05), (0.05, 0.0, 0.0)),
        _link("handle", (0.02, 0.1, 0.02)),
        Link("grasp"),
        _link("flap", (0.05, 0.1, 0.01), (0.0, 0.05, 0.0)),
        _link("lid", (0.2, 0.2, 0.01)),
    )
    joints = (
        Joint(
            "hinge",
            "revolute",
            "root",
            "arm",
            se3((0.1, 0.05, 0.1), (0.1, -0.2, 0.3)),
            (0.0, 0.0, 1.0),
            -2.0,
            2.0,
        ),
        Joint(
            "slide",
            "prismatic",
            "arm",
            "slider",
            se3((0.2, 0.0, 0.02), (0.0, 0.3, 0.0)),
            (0.6, 0.8, 0.0),
            0.0,
            0.25,
        ),
        Joint("handle_mount", "fixed", "slider", "handle", se3((0.1, 0.0, 0.0), (0.2, 0.0, -0.4))),
        Joint(
            "grasp_mount", "fixed", "handle", "grasp", se3((0.0, 0.0, 0.01), (np.pi / 2, 0.0, 0.0))
        ),
        Joint(
            "flap_hinge",
            "revolute",
            "arm",
            "flap",
            se3((0.05, 0.02, 0.0)),
            (1.0, 0.0, 0.0),
            -1.0,
            1.0,
        ),
        Joint(
            "lid_hinge", "revolute", "root", "lid", se3((0.0, 0.0, 0.2)), (0.0, 1.0, 0.0), -1.0, 1.0
        ),
    )
    return KinematicTree("multi", links, joints)
