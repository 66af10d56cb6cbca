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
    gradient: np.ndarray  # empty when not asked for


_EMPTY = np.zeros(0)
RELAXED_BUFFER_M = (
    5e-4  # less than the 1 mm that near-contact pairs keep below their start distance
)


class ChainEvaluator:
    """Kinematics, chain residuals (eq. 5), goal residuals (eq. 6) and distances (eqs. 9-10)."""

    def __init__(self, problem: TrajOptProblem):
        self.problem = problem
        self.vkc = problem.vkc
        self.model = self.vkc.model
        self.data = self.model.createData()
        o = problem.options
        self.collision = CollisionModel(self.vkc, o.safety_distance_m, problem.pair_safety)
        self.set_buffer(o.planning_buffer_m)
        self.n_chain = 6 * len(self.vkc.chain_constraints)

    def set_buffer(self, buffer_m: float) -> None:
        """Keep ``buffer_m`` beyond each pair's required distance (the options' planning buffer
        unless a solver asks for more room), so that the dense check between the optimizer's
        samples passes; pairs whose requirement was lowered (near contact at the start,
        placing, inserting) get a smaller one that their start state still meets."""
        o = self.problem.options
        req = self.collision.safety
        lowered = np.minimum(buffer_m, 0.5 * req + RELAXED_BUFFER_M)
        self.bound = req + np.where(req < o.safety_distance_m, lowered, buffer_m)
        # rows enter this far beyond their bound, whatever the buffer (the options' own)
        self.margin = o.planning_buffer_m + o.active_distance_m

    def at(self, q: np.ndarray, jacobians: bool) -> None:
        """Compute kinematics (and joint Jacobians) and place the geometries for ``q``."""
        if jacobians:
            pin.computeJointJacobians(self.model, self.data, q)
        else:
            pin.forwardKinematics(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        self.collision.update(self.data)

    def chain(self) -> np.ndarray:
        """Stacked chain residuals (6 per constrained frame)."""
        if not self.n_chain:
            return np.zeros(0)
        return np.concatenate(
            [pose_residual(self.data.oMf[f], X) for f, X in self.vkc.chain_constraints]
        )

    def chain_jacobian(self) -> np.ndarray:
        """Jacobian of :meth:`chain` (needs ``at(q, jacobians=True)``)."""
        if not self.n_chain:
            return np.zeros((0, self.model.nv))
        cons = self.vkc.chain_constraints
        return np.vstack([pose_residual_jacobian(self.model, self.data, f, X) for f, X in cons])

    def goals(self, q: np.ndarray) -> np.ndarray:
        """Stacked goal residuals."""
        gs = self.problem.goals
        if not gs:
            return np.zeros(0)
        return np.concatenate([g.residual(self.vkc, self.data, q) for g in gs])

    def goals_jacobian(self, q: np.ndarray) -> np.ndarray:
        """Jacobian of :meth:`goals` (needs ``at(q, jacobians=True)``)."""
        gs = self.problem.goals
        if not gs:
            return np.zeros((0, self.model.nv))
        return np.vstack([g.jacobian(self.vkc, self.data, q) for g in gs])

    def collisions(self, jacobians: bool, margin: float | None = None) -> list[CollisionRow]:
        """Pairs within safety + buffer + active distance, with gradients if asked."""
        col = self.collision
        m = self.margin if margin is None else margin
        rows = []
        for k in col.candidates(self.bound + m):
            pd = col.distance_below(k, self.bound[k] + m)
            if pd is not None:
                grad = col.gradient(self.data, pd) if jacobians else _EMPTY
                rows.append(CollisionRow(int(k), pd.distance, float(self.bound[k]), grad))
        return rows

    def collisions_batch(
        self, qs: list[np.ndarray], jacobians: bool, margin: float | None = None
    ) -> list[list[CollisionRow]]:
        """:meth:`collisions` for many configurations, with one batched broad phase.

        Leaves ``data`` at the last configuration that had candidates (or at none)."""
        col = self.collision
        m = self.margin if margin is None else margin
        cutoff = self.bound + m
        H = np.empty((len(qs), len(col.moving_joints), 4, 4))
        for s, q in enumerate(qs):
            pin.forwardKinematics(self.model, self.data, q)
            H[s] = col.joint_placements(self.data)
        mask = col.candidates_batch(H, cutoff)
        out: list[list[CollisionRow]] = []
        for s, q in enumerate(qs):
            idx = np.flatnonzero(mask[s])
            rows: list[CollisionRow] = []
            if idx.size:
                self.at(q, jacobians)
                for k in idx:
                    if not jacobians:  # distances only: no witness points needed
                        d = col.distance_value(int(k))
                        if d < cutoff[k]:
                            rows.append(CollisionRow(int(k), d, float(self.bound[k]), _EMPTY))
                        continue
                    pd = col.distance_below(int(k), cutoff[k])
                    if pd is not None:
                        rows.append(
                            CollisionRow(
                                int(k),
                                pd.distance,
                                float(self.bound[k]),
                                col.gradient(self.data, pd),
                            )
                        )
            out.append(rows)
        return out
