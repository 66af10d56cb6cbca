"""An independent verifier: re-checks a trajectory densely, between waypoints too.

It shares no code with the optimizer's linearization: kinematics from a fresh Pinocchio data,
distances of *every* checked pair from coal (no culling), chain residuals as plain pose
differences. A plan counts as a success only when this verifier agrees.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from uamkit.planning.goals import Goal
from uamkit.planning.result import VerificationReport, Violation
from uamkit.vkc.chain import VirtualKinematicChain, geometry_link

CHAIN_TOLERANCE_M = 3e-3
CHAIN_TOLERANCE_RAD = 1e-2
LIMIT_TOLERANCE = 1e-6


def _pair_names(vkc: VirtualKinematicChain) -> list[str]:
    gm = vkc.collision
    names = []
    for p in gm.collisionPairs:
        a = geometry_link(vkc.model, gm.geometryObjects[p.first])
        b = geometry_link(vkc.model, gm.geometryObjects[p.second])
        names.append(f"{a} / {b}")
    return names


def verify_trajectory(
    vkc: VirtualKinematicChain,
    trajectory: np.ndarray,
    goals: Sequence[Goal],
    safety_distance_m: float,
    *,
    pair_safety: dict[frozenset[str], float] | None = None,
    substeps: int = 8,
    max_step: np.ndarray | None = None,
) -> VerificationReport:
    """Check limits, chain closure, goals and clearance at ``substeps`` samples per interval."""
    X = np.asarray(trajectory, dtype=float)
    model = vkc.model
    data = model.createData()
    gm = vkc.collision
    gd = pin.GeometryData(gm)
    for req in gd.distanceRequests:
        req.enable_signed_distance = True
    names = _pair_names(vkc)
    overrides = pair_safety or {}
    links = [
        (
            geometry_link(model, gm.geometryObjects[p.first]),
            geometry_link(model, gm.geometryObjects[p.second]),
        )
        for p in gm.collisionPairs
    ]
    required = np.array([overrides.get(frozenset(l), safety_distance_m) for l in links])
    violations: list[Violation] = []
    lo, hi = vkc.lower, vkc.upper
    # one sweep for the closest pair, one collision sweep with each pair's required distance as
    # its security margin (coal reports a collision below it); pairs are read one by one only
    # where that sweep finds an offender
    gd_req = pin.GeometryData(gm)
    for pair, req in enumerate(gd_req.collisionRequests):
        req.security_margin = float(required[pair]) - 1e-6
        req.gjk_tolerance = 1e-9
        req.enable_contact = False
    for t, x in enumerate(X):
        for k in np.flatnonzero((x < lo - LIMIT_TOLERANCE) | (x > hi + LIMIT_TOLERANCE)):
            violations.append(
                Violation(
                    "limit",
                    t,
                    vkc.joint_names[k],
                    float(x[k]),
                    float(lo[k] if x[k] < lo[k] else hi[k]),
                )
            )
    if max_step is not None:
        steps = np.abs(np.diff(X, axis=0))
        for t, k in zip(*np.nonzero(steps > max_step + 1e-6), strict=True):
            violations.append(
                Violation(
                    "step", t + 0.5, vkc.joint_names[k], float(steps[t, k]), float(max_step[k])
                )
            )

    min_clear, min_pair, max_chain = np.inf, "", 0.0
    samples = 0
    T = len(X)
    for t in range(T - 1 if T > 1 else 1):
        fractions = np.arange(substeps) / substeps if T > 1 else [0.0]
        if t == T - 2:
            fractions = np.append(fractions, 1.0)
        for s in fractions:
            x = X[t] if T == 1 else (1 - s) * X[t] + s * X[t + 1]
            where = t + s
            samples += 1
            pin.framesForwardKinematics(model, data, x)
            for fid, X_target in vkc.chain_constraints:
                err = X_target.inverse() * data.oMf[fid]
                e_p = float(np.linalg.norm(err.translation))
                e_r = float(np.linalg.norm(pin.log3(err.rotation)))
                max_chain = max(max_chain, e_p)
                if e_p > CHAIN_TOLERANCE_M or e_r > CHAIN_TOLERANCE_RAD:
                    violations.append(
                        Violation("chain", where, model.frames[fid].name, e_p, CHAIN_TOLERANCE_M)
                    )
            if gm.collisionPairs:
                pin.updateGeometryPlacements(model, data, gm, gd)
                closest = int(pin.computeDistances(gm, gd))  # every pair, no culling
                d_min = float(gd.distanceResults[closest].min_distance)
                if d_min < min_clear:
                    min_clear, min_pair = d_min, names[closest]
                pin.updateGeometryPlacements(model, data, gm, gd_req)
                if pin.computeCollisions(gm, gd_req, False):
                    for pair, res in enumerate(gd_req.collisionResults):
                        if res.isCollision():
                            d = float(gd.distanceResults[pair].min_distance)
                            violations.append(
                                Violation("collision", where, names[pair], d, float(required[pair]))
                            )

    goal_ratio = 0.0
    if goals:
        pin.framesForwardKinematics(model, data, X[-1])
        pin.computeJointJacobians(model, data, X[-1])
        for g in goals:
            r = g.residual(vkc, data, X[-1])
            ratio = float(np.max(np.abs(r) / g.tolerance()))
            goal_ratio = max(goal_ratio, ratio)
            if ratio > 1.0 + 1e-9:
                violations.append(
                    Violation(
                        "goal",
                        T - 1,
                        g.name,
                        float(np.max(np.abs(r))),
                        float(np.min(g.tolerance())),
                    )
                )
    return VerificationReport(
        ok=not violations,
        min_clearance_m=float(min_clear),
        min_clearance_pair=min_pair,
        max_chain_error=max_chain,
        max_goal_ratio=goal_ratio,
        samples=samples,
        violations=tuple(violations),
    )
