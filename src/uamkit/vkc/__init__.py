"""Virtual kinematic chains: virtual base, kinematic inversion, virtual joint (Sec. IV-A)."""

from uamkit.vkc.chain import (
    VIRTUAL_BASE_JOINTS,
    Grasp,
    Held,
    Obstacle,
    SceneObject,
    VirtualBaseLimits,
    VirtualKinematicChain,
    build_vkc,
    object_link,
)
from uamkit.vkc.invert import InvertedTree, invert_tree

__all__ = [
    "VIRTUAL_BASE_JOINTS",
    "Grasp",
    "Held",
    "InvertedTree",
    "Obstacle",
    "SceneObject",
    "VirtualBaseLimits",
    "VirtualKinematicChain",
    "build_vkc",
    "invert_tree",
    "object_link",
]
