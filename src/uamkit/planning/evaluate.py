"""Evaluate the nonlinear terms of a problem (chain, goals, collisions) at one configuration."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from uamkit.planning.collision import CollisionModel
from uamkit.planning.goals import pose_residual, pose_residual_jacobian
from uamkit.planning.problem import TrajOptProblem


@dataclass(frozen=True)
class CollisionRow:
    """One linearized distance: d + grad (q' - q) >= bound."""

    pair: int
    distance: float
    bound: float
    gradient: np.ndarray | None


class ChainEvaluator:
    """Kinematics, chain residuals (eq. 5), goal residuals (eq. 6) and distances (eqs. 9-10)."""

    def __init__(self, problem: TrajOptProblem):
        self.problem = problem
        self.vkc = problem.vkc
        self.model = self.vkc.model
        self.data = self.model.createData()
        o = problem.options
        self.collision = CollisionModel(self.vkc, o.safety_distance_m, problem.pair_safety)
        self.bound = self.collision.safety + o.planning_buffer_m
        self.margin = o.planning_buffer_m + o.active_distance_m
        self.n_chain = 6 * len(self.vkc.chain_constraints)

    def at(self, q: np.ndarray, jacobians: bool) -> None:
        """Compute kinematics (and joint Jacobians) and place the geometries for ``q``."""
        if jacobians:
            pin.computeJointJacobians(self.model, self.data, q)
        else:
            pin.forwardKinematics(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        self.collision.update(self.data)

    def chain(self, jacobians: bool) -> tuple[np.ndarray, np.ndarray | None]:
        """Stacked chain residuals (6 per constrained frame) and their Jacobian."""
        if not self.n_chain:
            return np.zeros(0), (np.zeros((0, self.model.nv)) if jacobians else None)
        h = np.concatenate([pose_residual(self.data.oMf[f], X) for f, X in self.vkc.chain_constraints])
        if not jacobians:
            return h, None
        J = np.vstack([pose_residual_jacobian(self.model, self.data, f, X) for f, X in self.vkc.chain_constraints])
        return h, J

    def goals(self, q: np.ndarray, jacobians: bool) -> tuple[np.ndarray, np.ndarray | None]:
        """Stacked goal residuals and their Jacobian."""
        gs = self.problem.goals
        if not gs:
            return np.zeros(0), (np.zeros((0, self.model.nv)) if jacobians else None)
        r = np.concatenate([g.residual(self.vkc, self.data, q) for g in gs])
        if not jacobians:
            return r, None
        return r, np.vstack([g.jacobian(self.vkc, self.data, q) for g in gs])

    def collisions(self, jacobians: bool, margin: float | None = None) -> list[CollisionRow]:
        """Pairs within safety + buffer + active distance, with gradients if asked."""
        col = self.collision
        m = self.margin if margin is None else margin
        rows = []
        for k in col.candidates(self.bound + m):
            pd = col.distance(k)
            if pd.distance < self.bound[k] + m:
                grad = col.gradient(self.data, pd) if jacobians else None
                rows.append(CollisionRow(int(k), pd.distance, float(self.bound[k]), grad))
        return rows

    def violation(self, q: np.ndarray, final: bool) -> float:
        """Sum of constraint violations at one waypoint (for the merit function)."""
        self.at(q, jacobians=False)
        tol = self.problem.options.chain_tolerance
        h, _ = self.chain(False)
        v = float(np.sum(np.maximum(np.abs(h) - tol, 0.0)))
        if final:
            r, _ = self.goals(q, False)
            v += float(np.sum(np.maximum(np.abs(r) - 0.9 * self.problem.goal_tolerance(), 0.0)))
        v += sum(max(row.bound - row.distance, 0.0) for row in self.collisions(False, margin=0.0))
        return v

    def collision_violation(self, q: np.ndarray) -> float:
        """Sum of collision violations at one (intermediate) configuration."""
        self.at(q, jacobians=False)
        return sum(max(row.bound - row.distance, 0.0) for row in self.collisions(False, margin=0.0))
