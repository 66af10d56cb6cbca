"""Damped least-squares inverse kinematics on a VKC: goals, chain constraint, limits and a
collision push-out term. Used to seed the trajectory optimizer (and restarts)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from uamkit.planning.evaluate import ChainEvaluator

STALL_WINDOW = 10  # iterations
STALL_IMPROVEMENT = 0.01
# a region goal's coordinates need only come within this share of its half-widths (the optimizer
# keeps 0.9 of its tolerances)
REGION_FILL = 0.8
ATTITUDE_MARGIN = 0.01  # an attitude term beyond its bound is pushed this far inside (sin / cos)  # stop when the residual fell by less than this fraction over the window


@dataclass(frozen=True)
class IKResult:
    """An IK solution and how well it meets the goals and the chain."""

    q: np.ndarray
    goal_error: float  # max |r_i| / tol_i over goal components
    chain_error: float  # max |h|
    min_distance_margin: float  # min (d - bound) over near pairs (>= 0: clear)
    iterations: int
    attitude_excess: float = 0.0  # summed excess over the attitude terms given (0: within)

    @property
    def converged(self) -> bool:
        """Goals within tolerance and the chain closed."""
        return self.goal_error <= 1.0 and self.chain_error <= 1e-3

    @property
    def usable(self) -> bool:
        """Converged, clear of collision and within the attitude terms: a goal state to plan to."""
        return self.converged and self.min_distance_margin >= 0 and self.attitude_excess <= 1e-6


# (placements in data, with Jacobians?) -> (excesses > 0, their gradients): the attitude terms
# beyond their bounds (uamkit.planning.scp.SequentialConvexSolver.attitude_excess)
AttitudeExcess = Callable[[pin.Data, bool], tuple[np.ndarray, np.ndarray]]


Rows = list[np.ndarray]


def _goal_rows(
    ev: ChainEvaluator,
    q: np.ndarray,
    tol: np.ndarray,
    slack: float,
    r_out: Rows,
    J_out: Rows,
    region: np.ndarray | None = None,
) -> bool:
    """The goal rows (all of them, or with ``slack`` those beyond the band, by how far);
    whether the goals are met. ``region``: the goals' bands (a region goal's half-widths),
    of which the IK need only come within :data:`REGION_FILL` (a point goal's band is 0)."""
    r = ev.goals(q)
    if slack <= 0.0 and region is None:
        r_out.append(r)
        J_out.append(ev.goals_jacobian(q))
        return bool(np.all(np.abs(r) <= 0.1 * tol))
    if slack > 0.0 or region is None:
        band = slack * tol
    else:  # a point component still goes to a tenth of its tolerance
        band = np.where(region > 0.0, REGION_FILL * region, 0.1 * tol)
    out = np.abs(r) > band
    r_out.append((r - np.clip(r, -band, band))[out])
    J_out.append(ev.goals_jacobian(q)[out])
    return not bool(np.any(out))


def _hinge_rows(
    ev: ChainEvaluator,
    collision: bool,
    attitude: AttitudeExcess | None,
    push_out: float,
    r_out: Rows,
    J_out: Rows,
) -> bool:
    """Collision and attitude hinges pushing ``push_out`` past their bounds; whether every
    one is within its bound."""
    done = True
    if collision:
        for row in ev.collisions(True, margin=push_out):
            gap = row.bound + push_out - row.distance
            if gap > 0:
                r_out.append(np.array([gap]))
                J_out.append(-row.gradient[None, :])
                done = done and gap <= push_out  # clear of the bound itself
    if attitude is not None:
        r_att, J_att = attitude(ev.data, True)
        if r_att.size:
            r_out.append(r_att + push_out)
            J_out.append(J_att)
            done = False
    return done


def _step(
    J: np.ndarray, res: np.ndarray, free: np.ndarray, damping: float, pull: np.ndarray
) -> np.ndarray:
    """A damped least-squares step on the ``free`` joints, with ``pull`` (toward the rest
    pose) in the null space of the rows."""
    dq = np.zeros(len(free))
    Jf = J[:, free]
    pull_f = pull[free]
    if not res.size:
        dq[free] = pull_f
        return dq
    A = Jf @ Jf.T + damping * np.eye(len(res))
    step = -Jf.T @ np.linalg.solve(A, res)
    N = np.eye(int(free.sum())) - Jf.T @ np.linalg.solve(A, Jf)
    dq[free] = step + N @ pull_f
    return dq


@dataclass(frozen=True)
class IKSettings:
    """How :func:`solve_ik` iterates. ``goal_slack`` (a fraction of each goal tolerance, < 1):
    the goals only need to come within that much of their tolerance, leaving the rest of it
    to the collision and attitude terms (else the goals are driven to a tenth of it).
    ``push_out``: how far beyond their bounds the collision and attitude hinges push (m, and
    sin / cos)."""

    max_iterations: int = 150
    damping: float = 1e-3
    rest_gain: float = 0.05  # the pull toward the rest pose, in the rows' null space
    goal_slack: float = 0.0
    push_out: float = 0.01


def solve_ik(
    ev: ChainEvaluator,
    q0: np.ndarray,
    *,
    q_rest: np.ndarray | None = None,
    include_goals: bool = True,
    collision: bool = True,
    attitude: AttitudeExcess | None = None,
    settings: IKSettings = IKSettings(),
) -> IKResult:
    """Levenberg-Marquardt on [chain; goals / tol; collision hinges; attitude hinges], clamped
    to the limits. ``attitude`` (the attitude terms the path keeps, at its last waypoint) pushes
    the solution inside them: without it a goal state can be clear of obstacles and still one
    the path cannot end at."""
    s = settings
    max_iterations, damping, rest_gain = s.max_iterations, s.damping, s.rest_gain
    goal_slack, push_out = s.goal_slack, s.push_out
    vkc = ev.vkc
    lo, hi = ev.problem.bounds()
    lo, hi = lo[: vkc.nq], hi[: vkc.nq]
    q = np.clip(np.array(q0, dtype=float), lo, hi)
    rest = q.copy() if q_rest is None else np.asarray(q_rest, dtype=float)
    tol = ev.problem.goal_tolerance()
    band = ev.problem.goal_band()
    region = band if band.size and np.any(band > 0.0) else None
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
            done = _goal_rows(ev, q, tol, goal_slack, blocks_r, blocks_J, region) and done
        done = _hinge_rows(ev, collision, attitude, push_out, blocks_r, blocks_J) and done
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
        dq = _step(J, res, hi > lo, damping, gain * (rest - q))
        norm = float(np.max(np.abs(dq)))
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
    excess = float(np.sum(attitude(ev.data, False)[0])) if attitude is not None else 0.0
    chain_err = float(np.max(np.abs(h))) if h.size else 0.0
    return IKResult(q, goal_err, chain_err, float(margin), it, excess)
