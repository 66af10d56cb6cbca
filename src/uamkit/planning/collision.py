"""Signed distances between chain links and obstacles (eqs. 9-10) with analytic gradients.

Distances come from coal through Pinocchio's geometry model. A cheap bounding-sphere test
skips pairs that are surely farther than the cut-off. For a pair at signed distance d with
witness points p1, p2 and normal n (p2 = p1 + d n), the gradient is

    dd/dq = n^T (J_p2(q) - J_p1(q)),

J_p being the translational Jacobian of the witness point fixed on its body.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from uamkit.planning.cache import PerChain
from uamkit.vkc.chain import VirtualKinematicChain, geometry_link

GJK_TOLERANCE = 1e-9  # m; coal's default (1e-6) makes distances too noisy for gradients


def bounding_radius(geom: pin.GeometryObject) -> float:
    """Radius of a sphere about the geometry's origin that contains it."""
    g = geom.geometry
    g.computeLocalAABB()
    aabb = g.aabb_local
    corners = np.array(
        [
            [x, y, z]
            for x in (aabb.min_[0], aabb.max_[0])
            for y in (aabb.min_[1], aabb.max_[1])
            for z in (aabb.min_[2], aabb.max_[2])
        ]
    )
    return float(np.max(np.linalg.norm(corners, axis=1)))


@dataclass(frozen=True)
class PairDistance:
    """Signed distance of one collision pair at one configuration."""

    pair: int
    distance: float
    p1: np.ndarray
    p2: np.ndarray
    normal: np.ndarray


class _Shapes:
    """What the distance queries need of a chain's geometry, made once per chain: each
    geometry's link, joint and bounding sphere, the pairs, and the broad phase's boxes."""

    def __init__(self, vkc: VirtualKinematicChain):
        model, gm = vkc.model, vkc.collision
        self.links = [geometry_link(model, g) for g in gm.geometryObjects]
        self.geom_joint = np.array([g.parentJoint for g in gm.geometryObjects])
        self.radius = np.array([bounding_radius(g) for g in gm.geometryObjects])
        pairs = [(p.first, p.second) for p in gm.collisionPairs]
        self.pair_a = np.array([a for a, _ in pairs], dtype=int)
        self.pair_b = np.array([b for _, b in pairs], dtype=int)
        self.pair_links = [(self.links[a], self.links[b]) for a, b in pairs]
        # broad phase: every geometry has an oriented box (its local AABB) and a bounding sphere;
        # a pair's lower bound is the distance from the smaller one's sphere to the larger one's box
        self.moving_idx = [int(k) for k in np.flatnonzero(self.geom_joint != 0)]
        self.centre_local = np.zeros((gm.ngeoms, 3))
        self.centre = np.zeros((gm.ngeoms, 3))  # at the neutral configuration (static ones: always)
        self.obb_R = np.tile(np.eye(3), (gm.ngeoms, 1, 1))
        self.obb_h = np.zeros((gm.ngeoms, 3))
        gd0 = pin.GeometryData(gm)
        pin.updateGeometryPlacements(model, model.createData(), gm, gd0, pin.neutral(model))
        for k, g in enumerate(gm.geometryObjects):
            g.geometry.computeLocalAABB()
            box = g.geometry.aabb_local
            self.centre_local[k] = 0.5 * (np.array(box.min_) + np.array(box.max_))
            self.obb_h[k] = 0.5 * (np.array(box.max_) - np.array(box.min_))
            M = gd0.oMg[k]
            self.centre[k] = M.translation + M.rotation @ self.centre_local[k]
            self.obb_R[k] = M.rotation
        big_a = self.radius[self.pair_a] >= self.radius[self.pair_b]
        self.big = np.where(big_a, self.pair_a, self.pair_b)
        self.small = np.where(big_a, self.pair_b, self.pair_a)
        # batched broad phase over many configurations: moving geometries from joint placements
        self.moving_joints = sorted({int(self.geom_joint[k]) for k in self.moving_idx})
        col = {j: c for c, j in enumerate(self.moving_joints)}
        self.geom_col = np.array([col.get(int(j), -1) for j in self.geom_joint])
        M_jg = np.array([g.placement.homogeneous for g in gm.geometryObjects])
        self.M_R = M_jg[:, :3, :3].copy()  # geometry frames in their joints' frames
        # box centres in their joints' frames, and the radius of the sphere around each box
        self.c_joint = np.einsum("gij,gj->gi", self.M_R, self.centre_local) + M_jg[:, :3, 3]
        self.box_radius = np.linalg.norm(self.obb_h, axis=1)
        self.mov = np.array(self.moving_idx, dtype=int)


class CollisionModel:
    """Collision pairs of a chain, their links and safety distances, and distance queries."""

    def __init__(
        self,
        vkc: VirtualKinematicChain,
        safety_distance: float,
        pair_safety: dict[frozenset[str], float] | None = None,
    ):
        self.vkc = vkc
        self.model = vkc.model
        self.geom_model = vkc.collision
        self.geom_data = pin.GeometryData(self.geom_model)
        for req in self.geom_data.distanceRequests:
            req.enable_signed_distance = True
            req.gjk_tolerance = GJK_TOLERANCE
        sh = _SHAPES(vkc)
        self.links, self.geom_joint, self.radius = sh.links, sh.geom_joint, sh.radius
        self.pair_a, self.pair_b, self.pair_links = sh.pair_a, sh.pair_b, sh.pair_links
        overrides = pair_safety or {}
        self.safety = np.array(
            [overrides.get(frozenset(pl), safety_distance) for pl in self.pair_links]
        )
        self.moving_idx = sh.moving_idx
        self._centre_local, self._obb_h = sh.centre_local, sh.obb_h
        self._centre, self._obb_R = sh.centre.copy(), sh.obb_R.copy()  # moving ones: updated
        self._big, self._small = sh.big, sh.small
        self.moving_joints = sh.moving_joints
        self._geom_col, self._M_R, self._c_joint = sh.geom_col, sh.M_R, sh.c_joint
        self._box_radius, self._mov = sh.box_radius, sh.mov
        self._jacobians: dict[int, np.ndarray] = {}
        self._static_R, self._static_c = sh.obb_R, sh.centre

    @property
    def n_pairs(self) -> int:
        """Number of checked pairs."""
        return len(self.pair_a)

    def update(self, data: pin.Data) -> None:
        """Place the geometries for the kinematics already in ``data``."""
        self._jacobians.clear()
        pin.updateGeometryPlacements(self.model, data, self.geom_model, self.geom_data)

    def candidates(self, cutoff: np.ndarray | float) -> np.ndarray:
        """Pairs whose bounding spheres come closer than ``cutoff`` (after :meth:`update`)."""
        centres, R = self._centre, self._obb_R
        oMg = self.geom_data.oMg
        for k in self.moving_idx:
            M = oMg[k]
            R[k] = M.rotation
            centres[k] = M.translation + R[k] @ self._centre_local[k]
        big, small = self._big, self._small
        local = np.einsum("kji,kj->ki", R[big], centres[small] - centres[big])
        outside = np.maximum(np.abs(local) - self._obb_h[big], 0.0)
        gap = np.sqrt(np.einsum("ki,ki->k", outside, outside)) - self.radius[small]
        return np.flatnonzero(gap < cutoff)

    def joint_placements(self, data: pin.Data) -> np.ndarray:
        """(J, 4, 4) world placements of the joints carrying moving geometries (after FK)."""
        placements = data.oMi.tolist()  # one call for all (indexing them one by one is slower)
        return np.array([placements[j].homogeneous for j in self.moving_joints])

    def candidates_batch(self, H: np.ndarray, cutoff: np.ndarray) -> np.ndarray:
        """(S, P) mask of pairs that may be closer than ``cutoff``, for S configurations given by
        their joint placements ``H`` (S, J, 4, 4) from :meth:`joint_placements`.

        Sphere against sphere first (cheap, over every pair), then the smaller geometry's sphere
        against the larger one's oriented box for the pairs that pass."""
        S = H.shape[0]
        mov = self._mov
        c = np.broadcast_to(self._static_c, (S, len(self._geom_col), 3)).copy()
        if mov.size:
            Hj = H[:, self._geom_col[mov]]  # (S, M, 4, 4) placements of the carrying joints
            c[:, mov] = (Hj[..., :3, :3] @ self._c_joint[mov][..., None])[..., 0] + Hj[..., :3, 3]
        big, small = self._big, self._small
        d = c[:, small] - c[:, big]  # (S, P, 3)
        reach = self._box_radius[big] + self.radius[small]
        near = np.einsum("spi,spi->sp", d, d) < np.square(np.maximum(cutoff + reach, 0.0))
        si, pi = np.nonzero(near)
        mask = np.zeros((S, len(big)), dtype=bool)
        if si.size == 0:
            return mask
        gb = big[pi]
        R = np.broadcast_to(self._static_R[gb], (len(si), 3, 3)).copy()
        moving = self._geom_col[gb] >= 0
        if np.any(moving):
            Hm = H[si[moving], self._geom_col[gb[moving]]]
            R[moving] = Hm[:, :3, :3] @ self._M_R[gb[moving]]
        local = np.einsum("kji,kj->ki", R, d[si, pi])
        outside = np.maximum(np.abs(local) - self._obb_h[gb], 0.0)
        gap = np.sqrt(np.einsum("ki,ki->k", outside, outside)) - self.radius[small[pi]]
        keep = gap < cutoff[pi]
        mask[si[keep], pi[keep]] = True
        return mask

    def distance_value(self, pair: int) -> float:
        """Exact signed distance of ``pair`` only (after :meth:`update`)."""
        return float(pin.computeDistance(self.geom_model, self.geom_data, pair).min_distance)

    def distance(self, pair: int) -> PairDistance:
        """Exact signed distance of ``pair`` (after :meth:`update`)."""
        res = pin.computeDistance(self.geom_model, self.geom_data, int(pair))
        return self._pair_distance(int(pair), res)

    def distance_below(self, pair: int, cutoff: float) -> PairDistance | None:
        """:meth:`distance` of ``pair`` if it is below ``cutoff``, else None (cheaper)."""
        res = pin.computeDistance(self.geom_model, self.geom_data, int(pair))
        return self._pair_distance(int(pair), res) if res.min_distance < cutoff else None

    def _pair_distance(self, pair: int, res: Any) -> PairDistance:
        # copies: coal's results are views that the next query overwrites
        p1 = np.array(res.getNearestPoint1())
        p2 = np.array(res.getNearestPoint2())
        n = np.array(res.normal)
        nn = math.sqrt(n @ n)
        if nn > 1e-12:
            n = n / nn
        return PairDistance(pair, float(res.min_distance), p1, p2, n)

    def near(self, margin: float) -> list[PairDistance]:
        """Exact distances of every pair closer than its safety distance + ``margin``."""
        out = []
        for k in self.candidates(self.safety + margin):
            pd = self.distance_below(k, self.safety[k] + margin)
            if pd is not None:
                out.append(pd)
        return out

    def gradient(self, data: pin.Data, pd: PairDistance) -> np.ndarray:
        """dd/dq (needs joint Jacobians in ``data``: :func:`pinocchio.computeJointJacobians`).

        With the WORLD-frame Jacobian (spatial velocity at the world origin, v_0 and w), a point
        p moves at v_0 + w x p, so n . v_p = n . v_0 + (p x n) . w, restricted to the joints that
        carry p (Pinocchio's joint Jacobian, mimic joints folded in).
        """
        g = np.zeros(self.model.nv)
        n = pd.normal
        for geom, p, sign in (
            (self.pair_a[pd.pair], pd.p1, -1.0),
            (self.pair_b[pd.pair], pd.p2, 1.0),
        ):
            jid = int(self.geom_joint[geom])
            if jid == 0:
                continue
            pxn = np.array(
                [p[1] * n[2] - p[2] * n[1], p[2] * n[0] - p[0] * n[2], p[0] * n[1] - p[1] * n[0]]
            )
            J = self._jacobians.get(jid)
            if J is None:  # shared by every pair on that body at this configuration
                J = self._jacobians[jid] = pin.getJointJacobian(self.model, data, jid, pin.WORLD)
            g += sign * (n @ J[:3] + pxn @ J[3:])
        return g


_SHAPES = PerChain(_Shapes)
