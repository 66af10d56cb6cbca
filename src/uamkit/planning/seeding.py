"""Seeds of the sequential convex solver: IK solutions of the goals (from the start, a rigid
guess and seeded perturbations), straight lines to them within the step limits, and detours
over or around obstacles for free flight; every seed projected on the chain manifold."""

from __future__ import annotations

import time

import numpy as np
import pinocchio as pin

from uamkit.models.platform import VIRTUAL_BASE_JOINTS
from uamkit.planning.goals import PoseGoal
from uamkit.planning.ik import IKResult, solve_ik
from uamkit.planning.problem import TrajOptProblem
from uamkit.planning.scp import SequentialConvexSolver
from uamkit.spatial import matrix_to_xyz_intrinsic


def _interpolate(start: np.ndarray, goal: np.ndarray, T: int) -> np.ndarray:
    s = np.linspace(0.0, 1.0, T)[:, None]
    return (1 - s) * start + s * goal


def _within_steps(
    problem: TrajOptProblem, start: np.ndarray, goal: np.ndarray, steps: int
) -> np.ndarray:
    """``goal``, pulled toward ``start`` so that ``steps`` equal steps respect eq. (8)."""
    delta = goal - start
    reach = steps * problem.max_step()
    with np.errstate(divide="ignore"):
        f = np.min(np.where(np.abs(delta) > 1e-12, reach / np.abs(delta), np.inf))
    return start + min(1.0, 0.999 * float(f)) * delta


def _project_on_chain(solver: SequentialConvexSolver, X: np.ndarray) -> np.ndarray:
    """Close the chain at every waypoint with a few minimum-norm Gauss-Newton steps."""
    ev = solver.ev
    if not ev.n_chain:
        return X
    lo, hi = solver.lo[: solver.n], solver.hi[: solver.n]
    out = X.copy()
    for t in range(1, len(X)):
        q = out[t].copy()
        for _ in range(10):
            ev.at(q, jacobians=True)
            h, J = ev.chain(), ev.chain_jacobian()
            if np.max(np.abs(h)) < 1e-6:
                break
            q = np.clip(q - np.linalg.pinv(J) @ h, lo, hi)
        out[t] = q
    return out


def _via(start: np.ndarray, via: np.ndarray, goal: np.ndarray, T: int) -> np.ndarray:
    half = T // 2
    return np.vstack([_interpolate(start, via, half + 1)[:-1], _interpolate(via, goal, T - half)])


DETOURS_M = (
    (0.0, 0.0, 1.0),
    (0.0, 0.0, 2.0),
    (0.0, 1.0, 0.0),
    (0.0, -1.0, 0.0),
    (1.0, 0.0, 0.0),
    (-1.0, 0.0, 0.0),
)


def _seeds(
    solver: SequentialConvexSolver, q_goals: list[np.ndarray]
) -> list[tuple[str, np.ndarray]]:
    """Candidate initial trajectories: straight lines to each IK goal, and detours through a
    via point whose base position is shifted (up, sideways, back) by the ``DETOURS_M``."""
    p = solver.p
    lo, hi = solver.lo[: p.n], solver.hi[: p.n]
    seeds = []
    for k, qg in enumerate(q_goals):
        seeds.append(
            (f"line{k}", _interpolate(p.start, _within_steps(p, p.start, qg, p.T - 1), p.T))
        )
    qg = q_goals[0]
    if not solver.ev.n_chain:  # a free flight: detours for the virtual base position
        half = p.T // 2
        for d in DETOURS_M:
            via = 0.5 * (p.start + qg)
            via[:3] += d
            via = _within_steps(p, p.start, np.clip(via, lo, hi), half)
            end = _within_steps(p, via, qg, p.T - 1 - half)
            seeds.append((f"via{d}", _via(p.start, via, end, p.T)))
    return [(name, _project_on_chain(solver, X)) for name, X in seeds]


def _rigid_guess(problem: TrajOptProblem) -> np.ndarray | None:
    """The start state with the virtual base moved so that the first pose goal's frame lands on
    its goal with the arm unchanged, turned only halfway from the start attitude."""
    goal = next((g for g in problem.goals if isinstance(g, PoseGoal)), None)
    vkc = problem.vkc
    if goal is None or vkc.chain_constraints or vkc.joint_names[:6] != VIRTUAL_BASE_JOINTS:
        return None
    X_WB = vkc.frame_pose(problem.start, "base_link")
    X_BF = X_WB.actInv(vkc.frame_pose(problem.start, goal.frame))
    X_WB_goal = goal.X_W_goal * X_BF.inverse()
    R_half = X_WB.rotation @ pin.exp3(0.5 * pin.log3(X_WB.rotation.T @ X_WB_goal.rotation))
    q = problem.start.copy()
    q[:3] = X_WB_goal.translation
    q[3:6] = matrix_to_xyz_intrinsic(R_half)
    return q


def _goal_states(solver: SequentialConvexSolver, rng: np.random.Generator) -> list[IKResult]:
    """IK solutions of the goals: from the start, then (if that fails) from the rigid guess and
    from perturbed starts; converged ones first."""
    p = solver.p
    if not p.goals:
        return [IKResult(p.start.copy(), 0.0, 0.0, np.inf, 0)]
    lo, hi = solver.lo[: p.n], solver.hi[: p.n]
    t0 = time.perf_counter()
    starts = [p.start]
    guess = _rigid_guess(p)
    if guess is not None:
        starts.append(np.clip(guess, lo, hi))
    span = np.minimum(hi - lo, 1.0)
    for k in range(2):
        starts.append(np.clip(p.start + rng.uniform(-0.5, 0.5, p.n) * span * 0.3 * (k + 1), lo, hi))
    found = []
    for q0 in starts:
        ik = solve_ik(solver.ev, q0, q_rest=p.start)
        found.append(ik)
        if ik.converged and ik.min_distance_margin >= 0:
            break
    solver.stats.ik_s += time.perf_counter() - t0
    found.sort(key=lambda ik: (not (ik.converged and ik.min_distance_margin >= 0), ik.goal_error))
    return found


def ordered_seeds(
    solver: SequentialConvexSolver,
) -> tuple[list[IKResult], list[tuple[str, np.ndarray]]]:
    """The goal states and the seeds in the order :func:`plan` tries them: the straight line
    first unless it is badly in collision, else by initial violation (detours first)."""
    problem = solver.p
    t0 = time.perf_counter()
    goal_states = _goal_states(solver, np.random.default_rng(problem.options.seed))
    seeds = _seeds(solver, [ik.q for ik in goal_states])
    scored = seeds
    if len(seeds) > 1:
        solver.fractions = [[] for _ in range(problem.T)]  # score on the waypoints alone
        first_violation = solver.violation(seeds[0][1])
        if first_violation > 0.05 * problem.T:
            scored = sorted(seeds, key=lambda s: solver.violation(s[1]))
    solver.stats.seed_s = time.perf_counter() - t0
    return goal_states, scored


def initial_trajectory(problem: TrajOptProblem) -> np.ndarray:
    """The (T, n) seed :func:`plan` starts from (IK goal state, interpolated, chain closed),
    for handing the same start to another planner."""
    return ordered_seeds(SequentialConvexSolver(problem))[1][0][1].copy()
