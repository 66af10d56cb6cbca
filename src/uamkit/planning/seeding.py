"""Seeds of the sequential convex solver: IK solutions of the goals (from the start, a rigid
guess and seeded perturbations), straight lines to them within the step limits, and detours
over or around obstacles for free flight; every seed projected on the chain manifold."""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from uamkit.models.platform import VIRTUAL_BASE_JOINTS
from uamkit.planning.gimbal import FUNNEL_FRACTION
from uamkit.planning.goals import AxisGoal, JointGoal, PoseGoal, PositionGoal, RegionGoal
from uamkit.planning.ik import IKResult, solve_ik
from uamkit.planning.problem import TrajOptProblem
from uamkit.planning.scp import SequentialConvexSolver
from uamkit.spatial import matrix_to_xyz_intrinsic, rot_x, rot_y, rot_z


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
        seeds += _upright_first(solver, qg)
    return [(name, _project_on_chain(solver, X)) for name, X in seeds]


UPRIGHT_LIFTS_M = (0.0, 0.3)


def _upright_first(solver: SequentialConvexSolver, qg: np.ndarray) -> list[tuple[str, np.ndarray]]:
    """Where the start is tilted beyond the step's ``max_tilt_rad`` (it must come back within
    it by the funnel's end): seeds that first turn to the goal's attitude and arm near where
    they start (in place, or lifted by ``UPRIGHT_LIFTS_M``), then fly to the goal. The straight
    and detour seeds turn along the whole way, and where the start is deep in a container the
    funnel then asks for the turn where the container is."""
    p = solver.p
    o = p.options
    if o.max_tilt_rad is None or p.vkc.joint_names[:6] != VIRTUAL_BASE_JOINTS:
        return []
    a = p.start[3:6]
    R = rot_x(a[0]) @ rot_y(a[1]) @ rot_z(a[2])  # the virtual base's R_x R_y R_z
    tilt = float(np.arccos(np.clip(R[2, 2], -1.0, 1.0)))
    if tilt <= o.max_tilt_rad:
        return []
    lo, hi = solver.lo[: p.n], solver.hi[: p.n]
    k = max(1, round(FUNNEL_FRACTION * (p.T - 1)))
    out = []
    for lift in UPRIGHT_LIFTS_M:
        via = qg.copy()
        via[:3] = p.start[:3] + np.array([0.0, 0.0, lift])
        via = _within_steps(p, p.start, np.clip(via, lo, hi), k)
        end = _within_steps(p, via, qg, p.T - 1 - k)
        first = _interpolate(p.start, via, k + 1)[:-1]
        out.append((f"upright{lift}", np.vstack([first, _interpolate(via, end, p.T - k)])))
    return out


def region_point(goal: RegionGoal, X_WF: pin.SE3) -> pin.SE3:
    """The pose in ``goal``'s regions nearest to ``X_WF`` (in the region nearest to it, each
    coordinate clipped to its interval)."""
    region = goal.nearest_region(X_WF)
    return region.pose(region.nearest(X_WF))


def _region_target(
    goal: RegionGoal, rng: np.random.Generator, slack: float, tolerance: np.ndarray
) -> pin.SE3:
    """A target pose drawn in one of ``goal``'s regions (uniformly; with ``slack``, each
    coordinate narrower than its tolerance moved within that share of it)."""
    region = goal.regions[int(rng.integers(len(goal.regions)))]
    return region.pose(region.sample(rng, np.maximum(region.half_width, slack * tolerance)))


def _rigid_guess(problem: TrajOptProblem) -> np.ndarray | None:
    """The start state with the virtual base moved so that the first pose goal's frame lands on
    its goal with the arm unchanged, turned only halfway from the start attitude."""
    goal = next((g for g in problem.goals if isinstance(g, PoseGoal | RegionGoal)), None)
    vkc = problem.vkc
    if goal is None or vkc.chain_constraints or vkc.joint_names[:6] != VIRTUAL_BASE_JOINTS:
        return None
    X_WB = vkc.frame_pose(problem.start, "base_link")
    X_WF = vkc.frame_pose(problem.start, goal.frame)
    X_BF = X_WB.actInv(X_WF)
    X_W_goal = goal.X_W_goal if isinstance(goal, PoseGoal) else region_point(goal, X_WF)
    X_WB_goal = X_W_goal * X_BF.inverse()
    R_half = X_WB.rotation @ pin.exp3(0.5 * pin.log3(X_WB.rotation.T @ X_WB_goal.rotation))
    q = problem.start.copy()
    q[:3] = X_WB_goal.translation
    q[3:6] = matrix_to_xyz_intrinsic(R_half)
    return q


ARM_SAMPLES = 40  # arm configurations tried per goal orientation by the goal sampler
# for a region goal, each with its own point of the region: a region (a shelf, a handle's
# length) holds many more goal states than a point, and most of them may be out of reach
REGION_SAMPLES = 400
FREE_YAWS = 8  # headings tried about the vertical where the goal leaves the yaw free
GOAL_CANDIDATES = 6  # the sampler's best candidates that IK then polishes


def _goal_rotations(
    problem: TrajOptProblem, X_start: pin.SE3
) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """(frame, target position, target rotations) of the first frame goal: a pose goal's own
    rotation; for a position goal, its frame's rotation at the start turned about the
    vertical to every heading (kept upright where an axis goal asks for it)."""
    pose = next((g for g in problem.goals if isinstance(g, PoseGoal)), None)
    if pose is not None:
        return [(pose.frame, pose.X_W_goal.translation, pose.X_W_goal.rotation[None])]
    pos = next((g for g in problem.goals if isinstance(g, PositionGoal)), None)
    if pos is None:
        return []
    upright = any(isinstance(g, AxisGoal) and g.frame == pos.frame for g in problem.goals)
    R0 = np.eye(3) if upright else X_start.rotation
    yaws = 2 * np.pi * np.arange(FREE_YAWS) / FREE_YAWS
    rotations = np.array([pin.rpy.rpyToMatrix(0.0, 0.0, y) @ R0 for y in yaws])
    return [(pos.frame, np.asarray(pos.p_W_goal, dtype=float), rotations)]


@dataclass(frozen=True, eq=False)
class FrameTargets:
    """What a goal state must put where (:func:`frame_targets`)."""

    frame: str
    position: np.ndarray  # (3,) world
    rotations: np.ndarray  # (k, 3, 3): any of them
    values: dict[int, float]  # joint (column) -> value
    tolerance: np.ndarray  # (6,) of the frame's pose residual log6(X_target^-1 X)
    value_tolerance: dict[int, float]
    # a region goal: targets are drawn in its regions (the first: ``position`` and
    # ``rotations[0]``, the point nearest to where the frame starts)
    region: RegionGoal | None = None


def frame_targets(problem: TrajOptProblem) -> FrameTargets | None:
    """What a goal state must put where. Free flight: the first frame goal's target (see
    :func:`_goal_rotations`). A closed chain (an articulated object held): its one closure
    frame at its original pose, with the object's joints at the values the step's joint goals
    give. None where the chain has several closures, or no frame goal."""
    vkc = problem.vkc
    if vkc.joint_names[:6] != VIRTUAL_BASE_JOINTS or not problem.goals:
        return None
    if not vkc.chain_constraints:
        if not any(isinstance(g, FRAME_GOALS) for g in problem.goals):
            return None
        X_start = vkc.frame_pose(problem.start, _first_frame(problem))
        first = next(g for g in problem.goals if isinstance(g, FRAME_GOALS))
        if isinstance(first, RegionGoal):
            X = region_point(first, X_start)
            tol = np.maximum(first.regions[0].half_width, first.point_tolerance())
            return FrameTargets(first.frame, X.translation, X.rotation[None], {}, tol, {}, first)
        targets = _goal_rotations(problem, X_start)
        if not targets:
            return None
        frame, p, rotations = targets[0]
        goal = next(g for g in problem.goals if isinstance(g, PoseGoal | PositionGoal))
        tol = np.zeros(6)
        tol[:3] = goal.tolerance()[:3]
        if isinstance(goal, PoseGoal):
            tol[3:] = goal.rotation_tolerance_rad
        return FrameTargets(frame, p, rotations, {}, tol, {})
    if len(vkc.chain_constraints) != 1 or not all(isinstance(g, JointGoal) for g in problem.goals):
        return None
    fid, X = vkc.chain_constraints[0]
    joint_goals = [g for g in problem.goals if isinstance(g, JointGoal)]
    values = {vkc.index(j): v for g in joint_goals for j, v in g.values.items()}
    tols = {vkc.index(j): g.tolerance_value for g in joint_goals for j in g.values}
    name = vkc.model.frames[fid].name
    return FrameTargets(name, X.translation, X.rotation[None], values, np.zeros(6), tols)


def exact_goal_states(
    solver: SequentialConvexSolver, rng: np.random.Generator, samples: int, slack: float = 0.0
) -> list[np.ndarray]:
    """Configurations that meet the goal exactly, built from ``samples`` sampled joint values
    (the first: the start's): for each, the virtual base that puts the goal's frame on its
    target (the base is free in 6 DoF, so every sample has one, per target rotation); those
    within the joint limits. For a closed chain the frame is its closure, so the chain is
    closed by construction. ``slack`` (a fraction of the goal's tolerances): each sample's
    target moved at random within that much of them instead. Empty where
    :func:`frame_targets` has none."""
    p = solver.p
    vkc = p.vkc
    targets = frame_targets(p)
    if targets is None:
        return []
    lo, hi = solver.lo[: p.n], solver.hi[: p.n]
    values = targets.values
    fixed = {vkc.index(j) for j in p.fixed_joints if j in vkc.joint_names} | set(values)
    free = [k for k in range(6, p.n) if k not in fixed and hi[k] > lo[k]]
    set_at, set_to = list(values), np.array(list(values.values()))
    set_tol = np.array([targets.value_tolerance.get(k, 0.0) for k in set_at])
    draws = [p.start[free]] + [rng.uniform(lo[free], hi[free]) for _ in range(samples - 1)]
    out: list[np.ndarray] = []
    region = targets.region
    for i, q_free in enumerate(draws):
        q = p.start.copy()
        q[:6] = 0.0  # the base at the world origin: the frame's pose is then X_BF
        q[free] = q_free
        q[set_at] = set_to
        moved = pin.SE3.Identity()
        if region is not None:  # drawn in the region (the first: nearest to the start)
            aims = [
                pin.SE3(targets.rotations[0], targets.position)
                if i == 0
                else _region_target(region, rng, slack, targets.tolerance)
            ]
        else:
            if slack > 0.0:
                q[set_at] += rng.uniform(-1.0, 1.0, len(set_at)) * slack * set_tol
                moved = pin.exp6(rng.uniform(-1.0, 1.0, 6) * slack * targets.tolerance)
            aims = [pin.SE3(R, targets.position) for R in targets.rotations]
        X_BF = vkc.frame_pose(q, targets.frame)
        for aim in aims:
            X_WB = aim * moved * X_BF.inverse()
            q[:3] = X_WB.translation
            q[3:6] = matrix_to_xyz_intrinsic(X_WB.rotation)
            q[5] += 2 * np.pi * np.round((p.start[5] - q[5]) / (2 * np.pi))  # the nearest turn
            if np.any(q < lo - 1e-9) or np.any(q > hi + 1e-9):
                continue
            out.append(q.copy())
    return out


def goal_candidates(solver: SequentialConvexSolver, rng: np.random.Generator) -> list[np.ndarray]:
    """Goal configurations of a free-flying chain built from sampled arm configurations
    (:func:`exact_goal_states`), ranked by collision, the attitude limits and the distance
    from the start. IK then only polishes the best few."""
    if solver.p.vkc.chain_constraints:
        return []
    region = any(isinstance(g, RegionGoal) for g in solver.p.goals)
    n = REGION_SAMPLES if region else ARM_SAMPLES
    scored = [(_candidate_cost(solver, q), q) for q in exact_goal_states(solver, rng, n)]
    scored.sort(key=lambda c: c[0])
    solver.goal_samples = len(scored)
    if scored:
        solver.goal_blockers = blocking_pairs(solver, scored[0][1])
    return [q for _, q in scored[:GOAL_CANDIDATES]]


def blocking_pairs(solver: SequentialConvexSolver, q: np.ndarray) -> list[tuple[str, str, float]]:
    """The pairs closer than their bound at ``q``, deepest first: (link, link, shortfall m)."""
    ev = solver.ev
    ev.at(q, jacobians=False)
    rows = [r for r in ev.collisions(False, margin=0.0) if r.distance < r.bound]
    rows.sort(key=lambda r: r.distance - r.bound)
    return [(*ev.collision.pair_links[r.pair], float(r.bound - r.distance)) for r in rows]


FRAME_GOALS = (PoseGoal, PositionGoal, RegionGoal)


def _first_frame(problem: TrajOptProblem) -> str:
    return next(g.frame for g in problem.goals if isinstance(g, FRAME_GOALS))


def _candidate_cost(solver: SequentialConvexSolver, q: np.ndarray) -> float:
    """Penetration (heavily), the attitude terms' violation, then the distance from the start."""
    ev = solver.ev
    ev.at(q, jacobians=False)
    rows = ev.collisions(False, margin=0.0)
    penetration = sum(max(r.bound - r.distance, 0.0) for r in rows)
    attitude = solver.attitude_violation(ev.data, solver.T - 1) if solver.attitude else 0.0
    travel = float(np.linalg.norm(q[:3] - solver.p.start[:3])) + 0.3 * float(
        np.linalg.norm(q[3:] - solver.p.start[3:])
    )
    return 100.0 * penetration + 10.0 * attitude + 0.01 * travel


def _goal_states(solver: SequentialConvexSolver, rng: np.random.Generator) -> list[IKResult]:
    """IK solutions of the goals: from the start, then (if that fails) from the rigid guess,
    from perturbed starts and from the goal sampler's candidates; converged ones first."""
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
    else:  # none of those: sample goal configurations, and polish the best
        for q0 in goal_candidates(solver, rng):
            ik = solve_ik(solver.ev, q0, q_rest=q0)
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
    solver.stats.seed_s += time.perf_counter() - t0
    return goal_states, scored


DISTINCT_GOAL_RAD = 0.2  # another goal state: at least this far (joint space, max norm)
OTHER_GOALS = 3  # goal states of the second round


def other_goals(
    solver: SequentialConvexSolver, tried: list[IKResult], avoid: Sequence[np.ndarray]
) -> list[np.ndarray]:
    """Up to OTHER_GOALS goal states other than those ``tried`` and ``avoid``: the goal
    sampler's candidates (:func:`goal_candidates`, drawn with the next seed), polished by IK,
    kept where they converge clear of collision and differ from every state known."""
    p = solver.p
    t0 = time.perf_counter()
    rng = np.random.default_rng(p.options.seed + 1)
    goals: list[np.ndarray] = []
    for q0 in goal_candidates(solver, rng):
        ik = solve_ik(solver.ev, q0, q_rest=q0)
        if not (ik.converged and ik.min_distance_margin >= 0):
            continue
        known = [g.q for g in tried] + list(avoid) + goals
        if any(np.max(np.abs(ik.q - q)) < DISTINCT_GOAL_RAD for q in known):
            continue
        goals.append(ik.q)
        if len(goals) == OTHER_GOALS:
            break
    solver.stats.ik_s += time.perf_counter() - t0
    return goals


def other_goal_seeds(
    solver: SequentialConvexSolver, tried: list[IKResult]
) -> list[tuple[str, np.ndarray]]:
    """Seeds to goal states other than those ``tried`` (:func:`other_goals`): a straight line
    (and the upright-first seeds where they apply) to each. For the second round of
    :func:`uamkit.planning.solver.plan`: when every first attempt ends at the same blocked
    state, the trouble is the goal state, not the path."""
    p = solver.p
    seeds = []
    for k, qg in enumerate(other_goals(solver, tried, ())):
        seeds.append(
            (f"goal{k}", _interpolate(p.start, _within_steps(p, p.start, qg, p.T - 1), p.T))
        )
        seeds += [(f"goal{k}-{name}", X) for name, X in _upright_first(solver, qg)]
    return [(name, _project_on_chain(solver, X)) for name, X in seeds]


def initial_trajectory(problem: TrajOptProblem) -> np.ndarray:
    """The (T, n) seed :func:`plan` starts from (IK goal state, interpolated, chain closed),
    for handing the same start to another planner."""
    return ordered_seeds(SequentialConvexSolver(problem))[1][0][1].copy()
