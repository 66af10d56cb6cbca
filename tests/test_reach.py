"""The reach search: the goal state it finds passes the independent verifier, a goal inside a
wall is out of reach with the wall named, a held door's goal state closes the chain, and the
IK's attitude and goal-slack terms do what they say."""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from uamkit.bench.problems import PROBLEMS
from uamkit.models.platform import TCP_FRAME
from uamkit.planning.gimbal import generator_twist
from uamkit.planning.goals import PoseGoal
from uamkit.planning.ik import IKSettings, solve_ik
from uamkit.planning.problem import PlannerOptions
from uamkit.planning.reach import goal_reach
from uamkit.planning.scp import SequentialConvexSolver
from uamkit.planning.seeding import exact_goal_states
from uamkit.planning.solver import verify_problem

SAMPLES = 3000  # enough for these problems, few enough for a test


def _held_still(problem, q):
    """The goal state as a trajectory that ends there (start at it too: only the end's
    constraints matter to the verifier then)."""
    return dataclasses.replace(problem, start=q.copy()), np.vstack([q, q])


@pytest.mark.parametrize("name", ["reach_over_wall", "drawer"])
def test_the_goal_state_found_passes_the_independent_verifier(name):
    problem = PROBLEMS[name](None)
    verdict = goal_reach(problem, samples=SAMPLES)
    assert verdict.reachable is True and verdict.state is not None
    p, X = _held_still(problem, verdict.state)
    report = verify_problem(p, X)
    assert report.ok, report.summary()


def test_a_goal_inside_a_wall_is_out_of_reach_with_the_wall_named():
    problem = PROBLEMS["reach_over_wall"](None)
    X = pin.SE3(np.eye(3), np.array([0.5, 0.0, 0.6]))  # the wall's centre (0.1 m thick)
    inside = dataclasses.replace(problem, goals=(PoseGoal(TCP_FRAME, X, 0.005, 0.03),))
    verdict = goal_reach(inside, samples=SAMPLES)
    assert verdict.reachable is False and verdict.state is None
    assert verdict.blocked_by is not None and "wall" in verdict.blocked_by[:2]
    assert "no goal state is clear" in verdict.summary() and "wall" in verdict.summary()


def test_exact_goal_states_meet_the_goal_and_the_chain():
    """Free flight: the frame on its target (within the slack asked for); a held drawer: the
    chain closed and the drawer at its goal value, by construction."""
    for name, slack in (("reach_over_wall", 0.0), ("reach_over_wall", 0.9), ("drawer", 0.0)):
        problem = PROBLEMS[name](None)
        solver = SequentialConvexSolver(problem)
        states = exact_goal_states(solver, np.random.default_rng(1), 200, slack=slack)
        assert len(states) > 20
        tol = problem.goal_tolerance()
        lo, hi = problem.bounds()
        used = 0.0
        for q in states:
            solver.ev.at(q, jacobians=False)
            r = np.abs(solver.ev.goals(q))
            assert np.all(r <= (slack + 1e-6) * tol + 1e-9), (name, slack, r)
            if solver.ev.n_chain:
                assert np.max(np.abs(solver.ev.chain())) < 1e-9
            assert np.all(q >= lo[: problem.n] - 1e-9) and np.all(q <= hi[: problem.n] + 1e-9)
            used = max(used, float(np.max(r / tol)))
        if slack:  # the slack is used, not just allowed
            assert used > 0.5


def test_the_ik_attitude_term_brings_a_goal_state_inside_the_twist_limit():
    """A goal state beyond a twist limit (the limit set below what it has): IK with the
    attitude term ends within it and still on the goal; without it, it stays beyond."""
    base = PROBLEMS["reach_over_wall"](None)
    solver0 = SequentialConvexSolver(base)
    q = exact_goal_states(solver0, np.random.default_rng(2), 10)[5]
    solver0.ev.at(q, jacobians=False)
    twist = float(np.max(np.arcsin(np.abs(generator_twist(base.vkc).values(solver0.ev.data)))))
    options = dataclasses.replace(base.options, max_generator_twist_rad=twist - 0.15)
    problem = dataclasses.replace(base, options=options)
    solver = SequentialConvexSolver(problem)
    solver.ev.at(q, jacobians=False)
    t = solver.T - 1
    assert solver.attitude_violation(solver.ev.data, t) > 0.01  # starts beyond the limit

    def attitude(data, jacobians):
        return solver.attitude_excess(data, t, jacobians)

    with_term = solve_ik(solver.ev, q, q_rest=q, attitude=attitude, collision=False)
    assert with_term.converged and with_term.attitude_excess <= 1e-6
    solver.ev.at(with_term.q, jacobians=False)
    assert solver.attitude_violation(solver.ev.data, t) <= 1e-6
    without = solve_ik(solver.ev, q, q_rest=q, collision=False)
    solver.ev.at(without.q, jacobians=False)
    assert solver.attitude_violation(solver.ev.data, t) > 0.01


def test_the_attitude_excess_gradient_matches_finite_differences():
    options = dataclasses.replace(PlannerOptions(), max_generator_twist_rad=0.3, max_tilt_rad=0.2)
    problem = dataclasses.replace(PROBLEMS["reach_over_wall"](None), options=options)
    solver = SequentialConvexSolver(problem)
    q = exact_goal_states(solver, np.random.default_rng(3), 1)[0]
    t = solver.T - 1
    solver.ev.at(q, jacobians=True)
    r, J = solver.attitude_excess(solver.ev.data, t)
    assert r.size and np.all(r > 0)
    eps = 1e-6
    for k in range(problem.n):
        dq = np.zeros(problem.n)
        dq[k] = eps
        solver.ev.at(q + dq, jacobians=False)
        r_plus = solver.attitude_excess(solver.ev.data, t, jacobians=False)[0]
        solver.ev.at(q - dq, jacobians=False)
        r_minus = solver.attitude_excess(solver.ev.data, t, jacobians=False)[0]
        np.testing.assert_allclose((r_plus - r_minus) / (2 * eps), J[:, k], atol=1e-5)


def test_goal_slack_leaves_a_goal_inside_its_band_where_it_is():
    """A state 0.8 of the tolerance off its goal: with a 0.9 slack the IK leaves it there
    (the rest of the tolerance is the clearance's); without, it drives it to a tenth."""
    base = PROBLEMS["reach_over_wall"](None)
    solver0 = SequentialConvexSolver(base)
    q = exact_goal_states(solver0, np.random.default_rng(4), 1)[0]
    goal = base.goals[0]
    shifted = goal.X_W_goal * pin.SE3(np.eye(3), np.array([0.8 * goal.position_tolerance_m, 0, 0]))
    problem = dataclasses.replace(base, goals=(dataclasses.replace(goal, X_W_goal=shifted),))
    solver = SequentialConvexSolver(problem)
    tol = problem.goal_tolerance()
    slack = solve_ik(solver.ev, q, q_rest=q, settings=IKSettings(goal_slack=0.9), collision=False)
    np.testing.assert_allclose(slack.q, q, atol=1e-12)
    tight = solve_ik(solver.ev, q, q_rest=q, collision=False)
    solver.ev.at(tight.q, jacobians=False)
    assert np.all(np.abs(solver.ev.goals(tight.q)) <= 0.1 * tol + 1e-9)
    assert np.max(np.abs(tight.q - q)) > 1e-4


def test_the_planners_third_round_plans_toward_the_state_the_search_finds(monkeypatch):
    """With the first two rounds made to fail (a seed that never leaves the start, no other
    goal state), the planner asks the reach search and plans to its goal state: verified, on
    the goal, every free joint within AVOID_PIN of that state."""
    import uamkit.planning.solver as solver_module
    from uamkit.planning.ik import IKResult

    problem = PROBLEMS["reach_over_wall"](None)
    real_seeds = solver_module.ordered_seeds

    def stuck(solver):  # the problem as posed only; the third round's own plan seeds as usual
        p = solver.p
        if p is not problem:
            return real_seeds(solver)
        return [IKResult(p.start.copy(), 99.0, 0.0, -1.0, 1)], [
            ("stay", np.tile(p.start, (p.T, 1)))
        ]

    monkeypatch.setattr(solver_module, "ordered_seeds", stuck)
    monkeypatch.setattr(solver_module, "other_goal_seeds", lambda solver, tried: [])
    with pytest.raises(Exception, match="failed"):  # without the third round
        solver_module.plan(problem, reach=False)
    result = solver_module.plan(problem)
    assert result.success
    assert verify_problem(problem, result.trajectory).ok
    state = goal_reach(problem).state
    free = [problem.vkc.index(j) for j in problem.vkc.joint_names if j not in problem.fixed_joints]
    end = result.trajectory[-1]
    assert np.max(np.abs(end[free] - state[free])) <= solver_module.AVOID_PIN + 1e-6
