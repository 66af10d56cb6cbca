"""An independent verifier: re-checks a trajectory densely, between waypoints too.

It shares no code with the optimizer's linearization: kinematics from a fresh Pinocchio data,
distances of *every* checked pair from coal (no culling), chain residuals as plain pose
differences. Clearance is checked at ``substeps`` samples per interval and *certified* in
between: a bound on how far any point of each body can move along the straight joint-space
segment between two samples (:class:`_MotionBound`) gives a lower bound on every pair's distance
there; where that bound is not enough the segment is halved (only for that pair) until it is, or
until a sample below the required distance is found. So a passed trajectory keeps every pair at
least its required distance minus ``CONTINUOUS_TOLERANCE_M`` everywhere, not only at the samples.
A plan counts as a success only when this verifier agrees.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from uamkit.models.platform import BASE_LINK
from uamkit.planning.cache import PerChain
from uamkit.planning.gimbal import funnel
from uamkit.planning.goals import Goal
from uamkit.planning.problem import PlannerOptions
from uamkit.planning.result import VerificationReport, Violation
from uamkit.vkc.chain import VirtualKinematicChain, geometry_link

CHAIN_TOLERANCE_M = 3e-3
CHAIN_TOLERANCE_RAD = 1e-2
LIMIT_TOLERANCE = 1e-6
# between samples the clearance is certified to within this of each pair's required distance
CONTINUOUS_TOLERANCE_M = 2e-4
MAX_BISECTIONS = 12  # halvings of a sample interval before an uncertified piece is reported


def _pair_links(vkc: VirtualKinematicChain) -> list[tuple[str, str]]:
    gm = vkc.collision
    return [
        (
            geometry_link(vkc.model, gm.geometryObjects[p.first]),
            geometry_link(vkc.model, gm.geometryObjects[p.second]),
        )
        for p in gm.collisionPairs
    ]


def _pair_names(vkc: VirtualKinematicChain) -> list[str]:
    return [f"{a} / {b}" for a, b in _pair_links(vkc)]


class _MotionBound:
    """How far any point of a geometry can move between two configurations of the chain.

    A point p of a body moves, per unit of joint j's velocity, at |v_j + w_j x (p - o_j)| <=
    |v_j| + |w_j| |p - o_j| for each joint j that carries it (S_j = (v_j, w_j) its motion
    axis, o_j its origin). |p - o_j| is bounded whatever the configuration by the lengths
    along the chain from j to the body: the joint offsets, the travel of prismatic joints on
    the way, the body's offset and its bounding-sphere radius. So along a straight line in
    joint space from a to b, a body moves at most ``lever @ |b - a|``, and two bodies at
    distances d_a, d_b that move at most delta_A, delta_B stay at least
    (d_a + d_b - delta_A - delta_B) / 2 apart in between.
    """

    def __init__(self, model: pin.Model, gm: pin.GeometryModel):
        self.model = model
        self.gm = gm
        joints = list(range(1, model.njoints))
        self.idx_v = np.array([model.joints[j].idx_v for j in joints])
        data = model.createData()
        pin.forwardKinematics(model, data, pin.neutral(model))
        S = np.array([np.asarray(data.joints[j].S).reshape(6) for j in joints])
        v_norm, w_norm = np.linalg.norm(S[:, :3], axis=1), np.linalg.norm(S[:, 3:], axis=1)
        travel = np.zeros(model.njoints)  # how far a prismatic joint can move its child
        for j in joints:
            if v_norm[j - 1] > 0 and w_norm[j - 1] == 0:
                k = model.joints[j].idx_q
                lo, hi = model.lowerPositionLimit[k], model.upperPositionLimit[k]
                travel[j] = (
                    v_norm[j - 1] * max(abs(lo), abs(hi)) if np.isfinite(lo + hi) else np.inf
                )
        offset = np.array(
            [np.linalg.norm(model.jointPlacements[j].translation) for j in range(model.njoints)]
        )
        self.lever = np.zeros((gm.ngeoms, len(joints)))
        for g, obj in enumerate(gm.geometryObjects):
            obj.geometry.computeLocalAABB()
            local = obj.placement.translation + obj.placement.rotation @ obj.geometry.aabb_center
            reach = float(np.linalg.norm(local)) + float(obj.geometry.aabb_radius)
            path = [j for j in model.supports[obj.parentJoint] if j > 0]
            for i, j in enumerate(path):
                # from o_j to the body: the offsets and travels of the joints after j, then the body
                after = path[i + 1 :]
                dist = reach + sum(offset[k] + travel[k] for k in after) + travel[j]
                self.lever[g, j - 1] = v_norm[j - 1] + w_norm[j - 1] * dist
        self.pair_a = np.array([p.first for p in gm.collisionPairs], dtype=int)
        self.pair_b = np.array([p.second for p in gm.collisionPairs], dtype=int)

    def displacement(self, qa: np.ndarray, qb: np.ndarray) -> np.ndarray:
        """(G,) bound on any point's motion along the straight line from ``qa`` to ``qb``."""
        return self.lever @ np.abs(pin.difference(self.model, qa, qb))[self.idx_v]

    def pair_bound(self, pair: int, qa: np.ndarray, qb: np.ndarray, da: float, db: float) -> float:
        """Lower bound on ``pair``'s distance between ``qa`` (distance da) and ``qb`` (db)."""
        delta = self.displacement(qa, qb)
        return 0.5 * (da + db - delta[self.pair_a[pair]] - delta[self.pair_b[pair]])

    def bisect(
        self,
        data: pin.Data,
        gd: pin.GeometryData,
        pair: int,
        at: Callable[[float], np.ndarray],
        a: tuple[float, float],
        b: tuple[float, float],
        required: float,
    ) -> tuple[tuple[float, float] | None, int, float]:
        """Split (a, b) (each (where, distance)) until ``pair`` is certified on every piece or a
        sample is below ``required``: ((where, distance) of that sample or None, samples
        evaluated, closest distance seen)."""
        stack = [(a, b, 0)]
        evaluated, closest = 0, np.inf
        while stack:
            (wa, da), (wb, db), depth = stack.pop()
            bound = self.pair_bound(pair, at(wa), at(wb), da, db)
            if bound >= required - CONTINUOUS_TOLERANCE_M:
                continue
            if depth >= MAX_BISECTIONS:  # not certified this finely: its bound is the verdict
                return (0.5 * (wa + wb), bound), evaluated, closest
            wm = 0.5 * (wa + wb)
            pin.forwardKinematics(self.model, data, at(wm))
            pin.updateGeometryPlacements(self.model, data, self.gm, gd)
            dm = float(pin.computeDistance(self.gm, gd, pair).min_distance)
            evaluated += 1
            closest = min(closest, dm)
            if dm < required - 1e-6:
                return (wm, dm), evaluated, closest
            stack.append(((wa, da), (wm, dm), depth + 1))
            stack.append(((wm, dm), (wb, db), depth + 1))
        return None, evaluated, closest


@dataclass(frozen=True, eq=False)
class _Samples:
    """Where a trajectory is checked: ``substeps`` points per interval and the end, as
    fractional waypoint indices, the states there (``Q``), and the state at any fraction
    (straight in joint space)."""

    X: np.ndarray
    wheres: tuple[float, ...]
    Q: np.ndarray  # (len(wheres), n) the states at the samples

    @classmethod
    def of(cls, X: np.ndarray, substeps: int) -> _Samples:
        T = len(X)
        wheres: list[float] = []
        for t in range(T - 1 if T > 1 else 1):
            fractions = np.arange(substeps) / substeps if T > 1 else np.zeros(1)
            if t == T - 2:
                fractions = np.append(fractions, 1.0)
            wheres.extend(t + float(f) for f in fractions)
        w = np.array(wheres)
        if T == 1:
            Q = X[np.zeros(len(w), dtype=int)]
        else:
            t = np.minimum(np.floor(w).astype(int), T - 2)
            s = (w - t)[:, None]
            Q = (1 - s) * X[t] + s * X[t + 1]
        return cls(X, tuple(wheres), Q)

    def at(self, where: float) -> np.ndarray:
        T = len(self.X)
        t = min(int(np.floor(where)), max(T - 2, 0))
        s = where - t
        return self.X[t] if T == 1 else (1 - s) * self.X[t] + s * self.X[t + 1]


def _limit_violations(vkc: VirtualKinematicChain, X: np.ndarray) -> list[Violation]:
    """Joint limits (eq. 7) at every waypoint."""
    lo, hi = vkc.lower, vkc.upper
    out = []
    for t, x in enumerate(X):
        for k in np.flatnonzero((x < lo - LIMIT_TOLERANCE) | (x > hi + LIMIT_TOLERANCE)):
            bound = float(lo[k] if x[k] < lo[k] else hi[k])
            out.append(Violation("limit", t, vkc.joint_names[k], float(x[k]), bound))
    return out


def _step_violations(
    vkc: VirtualKinematicChain, X: np.ndarray, max_step: np.ndarray | None
) -> list[Violation]:
    """Per-step limits (eq. 8) between waypoints."""
    if max_step is None:
        return []
    steps = np.abs(np.diff(X, axis=0))
    return [
        Violation("step", t + 0.5, vkc.joint_names[k], float(steps[t, k]), float(max_step[k]))
        for t, k in zip(*np.nonzero(steps > max_step + 1e-6), strict=True)
    ]


def _chain_violations(
    vkc: VirtualKinematicChain, data: pin.Data, where: float
) -> tuple[list[Violation], float]:
    """Chain closure (eq. 5) at the placements in ``data``; the violations and the largest
    position error."""
    out, worst = [], 0.0
    for fid, X_target_inv in _CHAIN_TARGETS(vkc):
        err = X_target_inv * data.oMf[fid]
        t, w = err.translation, pin.log3(err.rotation)
        e_p, e_r = math.sqrt(t @ t), math.sqrt(w @ w)
        worst = max(worst, e_p)
        if e_p > CHAIN_TOLERANCE_M or e_r > CHAIN_TOLERANCE_RAD:
            out.append(
                Violation("chain", where, vkc.model.frames[fid].name, e_p, CHAIN_TOLERANCE_M)
            )
    return out, worst


class _Attitude:
    """The attitude terms (planning.gimbal) checked exactly: the twist and tilting angle each
    generator needs to push straight up, and the body's tilt, within their limits (funnelled
    in from a start beyond them)."""

    def __init__(self, model: pin.Model, limits: dict[str, float | None], T: int):
        self.T = T
        self.base = model.getFrameId(BASE_LINK) if model.existFrame(BASE_LINK) else None
        self.gimbals: list[int] = []
        while model.existFrame(f"generator_{len(self.gimbals)}_gimbal"):
            self.gimbals.append(model.getFrameId(f"generator_{len(self.gimbals)}_gimbal"))
        have = {"twist": bool(self.gimbals), "tilting": bool(self.gimbals)}
        have["tilt"] = self.base is not None
        self.limits = {k: v for k, v in limits.items() if v is not None and have[k]}
        self.start: dict[str, np.ndarray] = {}

    def angles(self, data: pin.Data) -> dict[str, np.ndarray]:
        """The angles at the placements in ``data``."""
        # up in generator i's mount frame: the world heights of its axes
        up = np.array([data.oMf[fid].rotation[2] for fid in self.gimbals]).reshape(-1, 3)
        R = data.oMf[self.base].rotation if self.base is not None else np.eye(3)
        return {
            "twist": np.abs(np.arcsin(np.clip(up[:, 0], -1.0, 1.0))),
            "tilting": np.abs(np.arctan2(-up[:, 1], up[:, 2])),
            "tilt": np.array([np.arccos(np.clip(R[2, 2], -1.0, 1.0))]),
        }

    def violations(self, data: pin.Data, where: float, first: bool) -> list[Violation]:
        """The limits broken at this sample (the first sample sets each funnel's start)."""
        if not self.limits:
            return []
        angles = self.angles(data)
        if first:
            self.start = angles
        out = []
        for kind, limit in self.limits.items():
            bound = funnel(limit, self.start[kind], where, self.T)
            for k in np.flatnonzero(angles[kind] > bound + 1e-9):
                name = BASE_LINK if kind == "tilt" else f"generator_{k}"
                out.append(Violation(kind, where, name, float(angles[kind][k]), float(bound[k])))
        return out


class _Clearance:
    """Every checked pair's distance at the samples (read only where it matters: a pair below
    its bound there, or an interval the closest distance alone cannot certify; otherwise the
    closest distance bounds them all), and certified between them."""

    def __init__(
        self,
        vkc: VirtualKinematicChain,
        data: pin.Data,
        samples: _Samples,
        safety_distance_m: float,
        pair_safety: dict[frozenset[str], float] | None,
    ):
        self.model, self.data, self.gm, self.samples = vkc.model, data, vkc.collision, samples
        self.gd = pin.GeometryData(self.gm)
        for req in self.gd.distanceRequests:
            req.enable_signed_distance = True
        self.names = _PAIR_NAMES(vkc)
        overrides = pair_safety or {}
        self.links = _PAIR_LINKS(vkc)
        self.required = np.array(
            [overrides.get(frozenset(l), safety_distance_m) for l in self.links]
        )
        self.req_max = float(np.max(self.required)) if len(self.required) else 0.0
        self.motion = _MOTION(vkc) if self.gm.collisionPairs else None
        n = len(samples.wheres)
        self.rows: list[np.ndarray | None] = [None] * n
        self.dmin = np.full(n, np.inf)
        self.min_clear, self.min_pair = np.inf, ""
        self.evaluated = 0

    def _seen(self, distance: float, pair: str) -> None:
        if distance < self.min_clear:
            self.min_clear, self.min_pair = float(distance), pair

    def all_pairs(self, i: int, placed: bool = False) -> np.ndarray:
        """Every pair's distance at sample ``i`` (placed: the geometry is already there)."""
        row = self.rows[i]
        if row is None:
            m, gm, gd = self.model, self.gm, self.gd
            if not placed:
                pin.forwardKinematics(m, self.data, self.samples.Q[i])
                pin.updateGeometryPlacements(m, self.data, gm, gd)
                pin.computeDistances(gm, gd)
            row = np.fromiter((r.min_distance for r in gd.distanceResults), float, len(self.links))
            self.rows[i] = row
        return row

    def at_sample(self, i: int) -> list[Violation]:
        """The pairs below their distance at sample ``i`` (kinematics already computed)."""
        if self.motion is None:
            return []
        pin.updateGeometryPlacements(self.model, self.data, self.gm, self.gd)
        closest_pair = int(pin.computeDistances(self.gm, self.gd))  # every pair, no culling
        self.dmin[i] = float(self.gd.distanceResults[closest_pair].min_distance)
        self._seen(self.dmin[i], self.names[closest_pair])
        if self.dmin[i] >= self.req_max - 1e-6:
            return []
        d = self.all_pairs(i, placed=True)
        where = self.samples.wheres[i]
        return [
            Violation("collision", where, self.names[k], float(d[k]), float(self.required[k]))
            for k in np.flatnonzero(d < self.required - 1e-6)
        ]

    def between(self) -> list[Violation]:
        """Certify every pair between consecutive samples, or bisect until a sample falls
        below its bound."""
        if self.motion is None:
            return []
        motion, at, wheres, Q = self.motion, self.samples.at, self.samples.wheres, self.samples.Q
        out = []
        for i in range(len(wheres) - 1):
            wa, wb = wheres[i], wheres[i + 1]
            delta = motion.displacement(Q[i], Q[i + 1])
            moves = delta[motion.pair_a] + delta[motion.pair_b]
            bound = 0.5 * (self.dmin[i] + self.dmin[i + 1] - np.max(moves))
            if bound >= self.req_max - CONTINUOUS_TOLERANCE_M:
                continue  # the closest distance certifies every pair
            da, db = self.all_pairs(i), self.all_pairs(i + 1)
            lower = 0.5 * (da + db - moves)
            for pair in map(int, np.flatnonzero(lower < self.required - CONTINUOUS_TOLERANCE_M)):
                if min(da[pair], db[pair]) < self.required[pair] - 1e-6:
                    continue  # already reported at a sample
                need = float(self.required[pair])
                hit, evaluated, closest = motion.bisect(
                    self.data, self.gd, pair, at, (wa, float(da[pair])), (wb, float(db[pair])), need
                )
                self.evaluated += evaluated
                self._seen(closest, self.names[pair])
                if hit is not None:
                    out.append(Violation("collision", hit[0], self.names[pair], hit[1], need))
        return out


def _goal_violations(
    vkc: VirtualKinematicChain, data: pin.Data, X: np.ndarray, goals: Sequence[Goal]
) -> tuple[list[Violation], float]:
    """Goals (eq. 6) at the last waypoint; the violations and the largest residual over its
    tolerance."""
    if not goals:
        return [], 0.0
    pin.framesForwardKinematics(vkc.model, data, X[-1])
    pin.computeJointJacobians(vkc.model, data, X[-1])
    out, worst = [], 0.0
    for g in goals:
        r = g.residual(vkc, data, X[-1])
        ratio = float(np.max(np.abs(r) / g.tolerance()))
        worst = max(worst, ratio)
        if ratio > 1.0 + 1e-9:
            value, bound = float(np.max(np.abs(r))), float(np.min(g.tolerance()))
            out.append(Violation("goal", len(X) - 1, g.name, value, bound))
    return out, worst


@dataclass(frozen=True)
class AttitudeLimits:
    """The attitude limits a trajectory keeps at its waypoints (None: that one off), as
    :class:`~uamkit.planning.problem.PlannerOptions` sets them."""

    max_generator_twist_rad: float | None = None
    max_tilt_rad: float | None = None
    max_generator_tilting_rad: float | None = None

    @classmethod
    def of(cls, options: PlannerOptions) -> AttitudeLimits:
        return cls(
            options.max_generator_twist_rad,
            options.max_tilt_rad,
            options.max_generator_tilting_rad,
        )


def verify_trajectory(
    vkc: VirtualKinematicChain,
    trajectory: np.ndarray,
    goals: Sequence[Goal],
    safety_distance_m: float,
    *,
    pair_safety: dict[frozenset[str], float] | None = None,
    substeps: int = 2,
    max_step: np.ndarray | None = None,
    attitude: AttitudeLimits = AttitudeLimits(),
) -> VerificationReport:
    """Check limits, chain closure, goals and clearance at ``substeps`` samples per interval,
    and the ``attitude`` limits at the waypoints."""
    X = np.asarray(trajectory, dtype=float)
    data = vkc.model.createData()
    samples = _Samples.of(X, substeps)
    violations = _limit_violations(vkc, X) + _step_violations(vkc, X, max_step)
    limits = {
        "twist": attitude.max_generator_twist_rad,
        "tilting": attitude.max_generator_tilting_rad,
        "tilt": attitude.max_tilt_rad,
    }
    attitude_check = _Attitude(vkc.model, limits, len(X))
    clearance = _Clearance(vkc, data, samples, safety_distance_m, pair_safety)
    max_chain = 0.0
    for i, where in enumerate(samples.wheres):
        pin.framesForwardKinematics(vkc.model, data, samples.Q[i])
        chain, err = _chain_violations(vkc, data, where)
        max_chain = max(max_chain, err)
        violations += (
            chain + attitude_check.violations(data, where, i == 0) + clearance.at_sample(i)
        )
    violations += clearance.between()
    goal, goal_ratio = _goal_violations(vkc, data, X, goals)
    violations += goal
    return VerificationReport(
        ok=not violations,
        min_clearance_m=float(clearance.min_clear),
        min_clearance_pair=clearance.min_pair,
        max_chain_error=max_chain,
        max_goal_ratio=goal_ratio,
        samples=len(samples.wheres) + clearance.evaluated,
        violations=tuple(violations),
    )


_PAIR_LINKS = PerChain(_pair_links)
_CHAIN_TARGETS = PerChain(lambda vkc: [(f, X.inverse()) for f, X in vkc.chain_constraints])
_PAIR_NAMES = PerChain(_pair_names)
_MOTION = PerChain(lambda vkc: _MotionBound(vkc.model, vkc.collision))
