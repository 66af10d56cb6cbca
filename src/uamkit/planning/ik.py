"""Damped least-squares inverse kinematics on a VKC: goals, chain constraint, limits and a
collision push-out term. Used to seed the trajectory optimizer (and restarts)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uamkit.planning.evaluate import ChainEvaluator

STALL_WINDOW = 10  # iterations
STALL_IMPROVEMENT = 0.01  # stop when the residual fell by less than this fraction over the window


@dataclass(frozen=True)
class IKResult:
    """An IK solution and how well it meets the goals and the chain."""

    q: np.ndarray
    goal_error: float  # max |r_i| / tol_i over goal components
    chain_error: float  # max |h|
    min_distance_margin: float  # min (d - bound) over near pairs (>= 0: clear)
    iterations: int

    @property
    def converged(self) -> bool:
        """Goals within tolerance and the chain closed."""
        return self.goal_error <= 1.0 and self.chain_error <= 1e-3


def solve_ik(
    ev: ChainEvaluator,
    q0: np.ndarray,
    *,
    q_rest: np.ndarray | None = None,
    include_goals: bool = True,
    max_iterations: int = 150,
    damping: float = 1e-3,
    rest_gain: float = 0.05,
    collision: bool = True,
) -> IKResult:
    """Levenberg-Marquardt on [chain; goals / tol; collision hinges], clamped to the limits."""
    vkc = ev.vkc
    lo, hi = ev.problem.bounds()
    lo, hi = lo[: vkc.nq], hi[: vkc.nq]
    q = np.clip(np.array(q0, dtype=float), lo, hi)
    rest = q.copy() if q_rest is None else np.asarray(q_rest, dtype=float)
    tol = ev.problem.goal_tolerance()
    it = 0
    history: list[float] = []
    polish = 30  # final iterations without the rest-pose pull, so it cannot bias the goal
    for it in range(1, max_iterations + polish + 1):
        gain = rest_gain if it <= max_iterations else 0.0
        ev.at(q, jacobians=True)
        h = ev.chain()
        blocks_r, blocks_J = [h], [ev.chain_jacobian()]
        done = h.size == 0 or float(np.max(np.abs(h))) < 1e-5
        if include_goals and ev.problem.goals:
            r = ev.goals(q)
            blocks_r.append(r)
            blocks_J.append(ev.goals_jacobian(q))
            done = done and bool(np.all(np.abs(r) <= 0.1 * tol))
        if collision:
            for row in ev.collisions(True, margin=0.01):
                gap = row.bound + 0.01 - row.distance
                if gap > 0:
                    blocks_r.append(np.array([gap]))
                    blocks_J.append(-row.gradient[None, :])
                    done = done and gap <= 0.01  # clear of the bound itself
        if done:
            break
        res = np.concatenate(blocks_r)
        J = np.vstack(blocks_J)
        norm_res = float(np.linalg.norm(res))
        history.append(norm_res)
        if (
            len(history) > STALL_WINDOW
            and norm_res > (1.0 - STALL_IMPROVEMENT) * history[-1 - STALL_WINDOW]
        ):
            break  # no longer improving: a limit or a collision holds it
        # free joints only
        free = hi > lo
        Jf = J[:, free]
        A = Jf @ Jf.T + damping * np.eye(len(res))
        dq = np.zeros(vkc.nq)
        step = -Jf.T @ np.linalg.solve(A, res) if res.size else np.zeros(int(free.sum()))
        # null-space pull toward the rest pose
        pull = gain * (rest - q)[free]
        if res.size:
            N = np.eye(int(free.sum())) - Jf.T @ np.linalg.solve(A, Jf)
            pull = N @ pull
        dq[free] = step + pull
        norm = np.max(np.abs(dq))
        if norm > 0.2:
            dq *= 0.2 / norm
        q = np.clip(q + dq, lo, hi)
        if norm < 1e-9:
            break
    ev.at(q, jacobians=False)
    h = ev.chain()
    goal_err = 0.0
    if ev.problem.goals:
        r = ev.goals(q)
        goal_err = float(np.max(np.abs(r) / tol))
    rows = ev.collisions(False, margin=0.0)
    margin = min((row.distance - row.bound for row in rows), default=np.inf)
    return IKResult(q, goal_err, float(np.max(np.abs(h))) if h.size else 0.0, float(margin), it)
