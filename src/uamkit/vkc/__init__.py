"""Virtual kinematic chains: virtual base, kinematic inversion, virtual joint (Sec. IV-A)."""

from uamkit.models.platform import VIRTUAL_BASE_JOINTS
from uamkit.models.scene import Obstacle, SceneObject, object_link
from uamkit.vkc.chain import (
    Grasp,
    Held,
    Rider,
    VirtualBaseLimits,
    VirtualKinematicChain,
    build_vkc,
)
from uamkit.vkc.invert import InvertedTree, invert_tree

__all__ = [
    "VIRTUAL_BASE_JOINTS",
    "Grasp",
    "Held",
    "InvertedTree",
    "Obstacle",
    "Rider",
    "SceneObject",
    "VirtualBaseLimits",
    "VirtualKinematicChain",
    "build_vkc",
    "invert_tree",
    "object_link",
]
