"""Masses and inertias for links a model leaves without: from their shapes and a density.

Models from datasets and scene generators often carry zero or missing inertias. A link that
has collision shapes (else visual ones) but no positive mass gets the mass and inertia of
those shapes filled with a uniform density (:data:`uamkit.models.affordances.DENSITY_KG_M3`
unless the model's sidecar says ``[inertia] density = ...``), so that a door swings in the
simulator as a door of that size would. Shapes are taken as solids; overlapping shapes count
twice (the parts of one mesh do not overlap).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from uamkit.models.tree import Geometry, Inertial, KinematicTree

MIN_MASS_KG = 1e-3  # a shape too small to give this much is taken at this mass


def shape_mass(g: Geometry, density: float) -> tuple[float, np.ndarray, np.ndarray]:
    """A solid shape's mass, centre of mass and inertia about it, in its link's frame."""
    if g.kind == "mesh":
        import trimesh

        solid: Any = trimesh.load(Path(g.mesh_path or ""), force="mesh")
        solid.apply_scale(np.asarray(g.size, dtype=float))
        solid.density = density
        m, c = float(solid.mass), np.asarray(solid.center_mass)
        I = np.asarray(solid.moment_inertia)
    else:
        if g.kind == "box":
            a, b, h = g.size
            m = density * a * b * h
            I = m / 12.0 * np.diag([b * b + h * h, a * a + h * h, a * a + b * b])
        elif g.kind == "cylinder":
            r, h = g.size
            m = density * np.pi * r * r * h
            I = m * np.diag([(3 * r * r + h * h) / 12.0, (3 * r * r + h * h) / 12.0, r * r / 2.0])
        else:  # sphere
            (r,) = g.size
            m = density * 4.0 / 3.0 * np.pi * r**3
            I = 0.4 * m * r * r * np.eye(3)
        c = np.zeros(3)
    R, p = g.origin.rotation, g.origin.translation
    return m, p + R @ c, R @ I @ R.T


def solid_inertial(shapes: tuple[Geometry, ...], density: float) -> Inertial:
    """The shapes' total mass, centre of mass and inertia (about it), as one Inertial."""
    inertias = [pin.Inertia(m, c, I) for m, c, I in (shape_mass(g, density) for g in shapes)]
    total = inertias[0]
    for extra in inertias[1:]:
        total = total + extra
    if total.mass < MIN_MASS_KG:
        total = pin.Inertia(
            MIN_MASS_KG, total.lever, total.inertia * (MIN_MASS_KG / max(total.mass, 1e-12))
        )
    return Inertial(float(total.mass), pin.SE3(np.eye(3), total.lever.copy()), total.inertia.copy())


def fill_inertias(tree: KinematicTree, density: float) -> tuple[KinematicTree, dict[str, float]]:
    """``tree`` with each link that has shapes but no positive mass given the mass and
    inertia of its collision shapes (else its visual ones) at ``density``; and the masses
    given, by link."""
    filled: dict[str, float] = {}
    links = []
    for link in tree.links:
        shapes = link.collisions or link.visuals
        if shapes and (link.inertial is None or link.inertial.mass <= 0.0):
            inertial = solid_inertial(shapes, density)
            link = dataclasses.replace(link, inertial=inertial)
            filled[link.name] = inertial.mass
        links.append(link)
    if not filled:
        return tree, {}
    return dataclasses.replace(tree, links=tuple(links)), filled


__all__ = ["MIN_MASS_KG", "fill_inertias", "shape_mass", "solid_inertial"]
