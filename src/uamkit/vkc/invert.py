"""Kinematic inversion (Sec. IV-A): re-root an articulated object's tree at its attachable link.

Along the path from the old root R to the new root A every joint's parent and child swap. A
joint j from P to C (X_PC(q) = O_j M(a, q)) becomes a joint from C to P with axis -a and the
same value q (so an inverted drawer still reads "0.3 m open"), because
M(a, q)^-1 = M(-a, q). URDF places a child link's frame at its joint, so every path link L
other than A gets a new frame L' = its old outgoing joint frame; the offset X_L'L = O_j^-1
re-expresses L's shapes, inertia and off-path children. The old root ends at the chain's tip.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import pinocchio as pin

from uamkit.errors import ModelError
from uamkit.models.tree import Geometry, Inertial, Joint, KinematicTree, Link


@dataclass(frozen=True, eq=False)
class InvertedTree:
    """The re-rooted tree and, per link, X_L'L: the original link frame in the new link frame."""

    tree: KinematicTree
    offsets: dict[str, pin.SE3]
    original_root: str

    def original_frame(self, link: str) -> pin.SE3:
        """X_L'L for ``link`` (identity for links whose frame did not move)."""
        return self.offsets.get(link, pin.SE3.Identity())


def _moved_link(link: Link, X: pin.SE3) -> Link:
    def move(g: Geometry) -> Geometry:
        return dataclasses.replace(g, origin=X * g.origin)

    inertial = None
    if link.inertial is not None:
        inertial = Inertial(link.inertial.mass, X * link.inertial.origin, link.inertial.inertia)
    return Link(
        link.name, inertial, tuple(map(move, link.collisions)), tuple(map(move, link.visuals))
    )


def invert_tree(tree: KinematicTree, new_root: str) -> InvertedTree:
    """Re-root ``tree`` at link ``new_root``; link names stay, frames move as documented above."""
    tree.link(new_root)  # raises with the list of links if unknown
    path = tree.path_from_root(new_root)  # joints R -> ... -> new_root
    for j in path:
        if j.mimic is not None:
            raise ModelError(
                f"cannot invert '{tree.name}' at '{new_root}': joint '{j.name}' on the path is a mimic joint"
            )
    offsets: dict[str, pin.SE3] = {}
    for j in path:  # the parent of each path joint gets the inverse of that joint's origin
        offsets[j.parent] = j.origin.inverse()
    path_names = {j.name for j in path}
    joints: list[Joint] = []
    for j in tree.joints:
        if j.name in path_names:
            X_new_parent = offsets.get(j.child, pin.SE3.Identity())
            axis = (-j.axis[0], -j.axis[1], -j.axis[2])
            joints.append(
                dataclasses.replace(
                    j, parent=j.child, child=j.parent, origin=X_new_parent, axis=axis
                )
            )
        elif j.parent in offsets:
            joints.append(dataclasses.replace(j, origin=offsets[j.parent] * j.origin))
        else:
            joints.append(j)
    links = tuple(_moved_link(l, offsets[l.name]) if l.name in offsets else l for l in tree.links)
    # new root first, so that the written URDF reads top-down
    links = tuple(sorted(links, key=lambda l: l.name != new_root))
    inverted = KinematicTree(f"{tree.name}_inverted", links, tuple(joints))
    return InvertedTree(inverted, offsets, tree.root)
