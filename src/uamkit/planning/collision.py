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

import numba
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


@numba.njit(
    "b1[:, ::1](f8[:, :, :, ::1], i8[::1], f8[:, :, ::1], f8[:, ::1], f8[:, :, ::1], f8[:, ::1],"
    " i8[::1], i8[::1], f8[:, ::1], f8[::1], f8[::1])",
    cache=True,
)
def _broad_phase(H, geom_col, M_R, c_joint, static_R, static_c, big, small, obb_h, radius, cutoff):
    """(S, P) mask of the pairs whose lower bound is below ``cutoff``, for S configurations given
    by the placements ``H`` (S, J, 4, 4) of the joints carrying moving geometries: each
    geometry's box (``obb_h`` half extents about its centre) placed by its joint (column
    ``geom_col``, -1: static, ``static_R`` and ``static_c``), and a pair's bound the distance
    from the ``small`` one's sphere (``radius``) to the ``big`` one's box."""
    S, G, P = H.shape[0], geom_col.shape[0], big.shape[0]
    mask = np.zeros((S, P), dtype=np.bool_)
    R = np.empty((G, 3, 3))
    c = np.empty((G, 3))
    for s in range(S):
        for g in range(G):
            j = geom_col[g]
            if j < 0:
                R[g] = static_R[g]
                c[g] = static_c[g]
                continue
            for a in range(3):
                c[g, a] = H[s, j, a, 3]
                for b in range(3):
                    c[g, a] += H[s, j, a, b] * c_joint[g, b]
                    r = 0.0
                    for k in range(3):
                        r += H[s, j, a, k] * M_R[g, k, b]
                    R[g, a, b] = r
        for p in range(P):
            gb, gs = big[p], small[p]
            gap2 = 0.0
            for a in range(3):  # the small one's centre in the big one's box frame
                local = 0.0
                for k in range(3):
                    local += R[gb, k, a] * (c[gs, k] - c[gb, k])
                out = abs(local) - obb_h[gb, a]
                if out > 0.0:
                    gap2 += out * out
            mask[s, p] = np.sqrt(gap2) - radius[gs] < cutoff[p]
    return mask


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
        # moving geometries placed from their joints' placements (static ones: as at neutral)
        self.moving_joints = sorted({int(j) for j in self.geom_joint if j != 0})
        col = {j: c for c, j in enumerate(self.moving_joints)}
        self.geom_col = np.array([col.get(int(j), -1) for j in self.geom_joint], dtype=np.int64)
        M_jg = np.array([g.placement.homogeneous for g in gm.geometryObjects])
        self.M_R = M_jg[:, :3, :3].copy()  # geometry frames in their joints' frames
        # box centres in their joints' frames
        self.c_joint = np.einsum("gij,gj->gi", self.M_R, self.centre_local) + M_jg[:, :3, 3]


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
        self.moving_joints = sh.moving_joints
        self._kernel_args = (
            sh.geom_col,
            np.ascontiguousarray(sh.M_R),
            np.ascontiguousarray(sh.c_joint),
            np.ascontiguousarray(sh.obb_R),
            np.ascontiguousarray(sh.centre),
            sh.big.astype(np.int64),
            sh.small.astype(np.int64),
            np.ascontiguousarray(sh.obb_h),
            np.ascontiguousarray(sh.radius, dtype=float),
        )
        self._jacobians: dict[int, np.ndarray] = {}
        self._placed: pin.Data | None = None  # the kinematics of the last update

    @property
    def n_pairs(self) -> int:
        """Number of checked pairs."""
        return len(self.pair_a)

    def update(self, data: pin.Data) -> None:
        """Place the geometries for the kinematics already in ``data``."""
        self._jacobians.clear()
        self._placed = data
        pin.updateGeometryPlacements(self.model, data, self.geom_model, self.geom_data)

    def candidates(self, cutoff: np.ndarray | float) -> np.ndarray:
        """Pairs whose lower bound (:meth:`candidates_batch`) is below ``cutoff`` (after
        :meth:`update`)."""
        H = self.joint_placements(self._placed)[None]
        return np.flatnonzero(self.candidates_batch(H, cutoff)[0])

    def joint_placements(self, data: pin.Data) -> np.ndarray:
        """(J, 4, 4) world placements of the joints carrying moving geometries (after FK)."""
        if not self.moving_joints:
            return np.zeros((0, 4, 4))
        placements = data.oMi.tolist()  # one call for all (indexing them one by one is slower)
        return np.array([placements[j].homogeneous for j in self.moving_joints])

    def candidates_batch(self, H: np.ndarray, cutoff: np.ndarray | float) -> np.ndarray:
        """(S, P) mask of pairs that may be closer than ``cutoff``, for S configurations given by
        their joint placements ``H`` (S, J, 4, 4) from :meth:`joint_placements`: the distance
        from the smaller geometry's bounding sphere to the larger one's oriented box (a lower
        bound on the pair's distance), one compiled pass."""
        cut = np.empty(self.n_pairs)
        cut[:] = cutoff
        return _broad_phase(np.ascontiguousarray(H, dtype=float), *self._kernel_args, cut)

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
