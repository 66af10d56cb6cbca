"""``uamkit bench planning --peer trajopt``: our planner and C++ TrajOpt on the same problems.

Each problem (chain, start state, goals, waypoints, weights, safety distance) is built once and
handed to both: TrajOpt gets the chain as the exported URDF + SRDF and our planner's seed
trajectory. The two planners alternate run by run (ours first on even runs, TrajOpt first on odd
ones) so that neither always runs on a warm cache. Both final trajectories are re-checked by our
independent verifier, which samples every interval and certifies the clearance of every pair in
between (bisecting where its motion bound cannot); the penetration column is the deepest signed
distance below zero that check found.
"""

from __future__ import annotations

import dataclasses
import statistics
import time
from typing import Any

from uamkit.bench.planning import Progress, machine
from uamkit.bench.problems import PROBLEMS, with_waypoints
from uamkit.errors import PlanningError
from uamkit.peer.trajopt import PACKAGE, TrajOptPeer
from uamkit.planning.problem import PlannerOptions, TrajOptProblem
from uamkit.planning.result import VerificationReport
from uamkit.planning.solver import initial_trajectory, plan, verify_problem


def _side(
    times: list[float], reports: list[VerificationReport], costs: list[float], its: list[Any]
) -> dict[str, Any]:
    clearance = min(r.min_clearance_m for r in reports)
    return {
        "median_s": statistics.median(times),
        "min_s": min(times),
        "max_s": max(times),
        "success": all(r.ok for r in reports),
        "cost": costs[-1],
        "min_clearance_m": clearance,
        "max_penetration_m": max(0.0, -clearance),
        "iterations": its[-1],
        "violations": len(reports[-1].violations),
        "worst": "" if reports[-1].ok else reports[-1].summary(),
    }


def compare(problem: TrajOptProblem, repeats: int, peer_options: dict[str, Any]) -> dict[str, Any]:
    """Run both planners ``repeats`` times each on ``problem``, alternating."""
    peer = TrajOptPeer(problem, **peer_options)
    seed = initial_trajectory(problem)
    ours: dict[str, list[Any]] = {"t": [], "r": [], "c": [], "i": []}
    theirs: dict[str, list[Any]] = {"t": [], "r": [], "c": [], "i": []}
    for run in range(repeats):
        order = ("ours", "peer") if run % 2 == 0 else ("peer", "ours")
        for who in order:
            if who == "ours":
                t0 = time.perf_counter()
                try:
                    result = plan(problem)
                except PlanningError as exc:
                    result = exc.result
                ours["t"].append(time.perf_counter() - t0)
                if result is None:  # no trajectory at all: judge the seed
                    ours["r"].append(verify_problem(problem, seed))
                    ours["c"].append(problem.cost(seed))
                    ours["i"].append(None)
                else:
                    ours["r"].append(result.verification)
                    ours["c"].append(result.cost)
                    ours["i"].append(result.iterations)
            else:
                res = peer.solve(seed)
                theirs["t"].append(res.solve_time_s)
                theirs["r"].append(verify_problem(problem, res.trajectory))
                theirs["c"].append(problem.cost(res.trajectory))
                theirs["i"].append(res.iterations)
    a = _side(ours["t"], ours["r"], ours["c"], ours["i"])
    b = _side(theirs["t"], theirs["r"], theirs["c"], theirs["i"])
    return {
        "problem": problem.name,
        "dof": problem.n,
        "waypoints": problem.T,
        "runs": repeats,
        "ours": a,
        "trajopt": b,
        "speedup": b["median_s"] / a["median_s"],
    }


def run_peer_benchmark(
    repeats: int = 5,
    waypoints: int = 30,
    scaling: tuple[int, ...] = (15, 30, 60),
    scaling_repeats: int = 3,
    problems: tuple[str, ...] = tuple(PROBLEMS),
    progress: Progress | None = None,
    safety_distance_m: float | None = None,
    collision_evaluator: str = "discrete_continuous",
) -> dict[str, Any]:
    """Both planners on every problem at ``waypoints``, then at the ``scaling`` counts."""
    say = progress or (lambda _msg: None)
    base = PlannerOptions(n_waypoints=waypoints)
    if safety_distance_m is not None:
        base = dataclasses.replace(base, safety_distance_m=safety_distance_m)
    peer_options = {"collision_evaluator": collision_evaluator}
    rows = []
    for k, name in enumerate(problems):
        say(f"[{k + 1}/{len(problems)}] {name}: {repeats} runs each at {waypoints} waypoints")
        rows.append(compare(PROBLEMS[name](base), repeats, peer_options))
    scaling_rows = []
    for name in problems:
        for n in scaling:
            say(f"scaling {name}: {n} waypoints")
            scaling_rows.append(
                compare(PROBLEMS[name](with_waypoints(base, n)), scaling_repeats, peer_options)
            )
    return {
        "benchmark": "planning-peer",
        "peer": {
            "name": "trajopt",
            "package": PACKAGE,
            "convex_solver": "OSQP",
            "collision_evaluator": collision_evaluator,
            "collision_margin_m": base.safety_distance_m + base.planning_buffer_m,
            "max_iterations": 500,
        },
        "safety_distance_m": base.safety_distance_m,
        "verify_substeps": base.verify_substeps,
        "machine": machine(),
        "problems": rows,
        "scaling": scaling_rows,
    }


def format_peer_benchmark(report: dict[str, Any]) -> str:
    """A plain-text table of :func:`run_peer_benchmark` (also used for the documentation)."""
    head = (
        f"{'problem':<16}{'DoF':>4}{'T':>4}{'ours s':>9}{'TrajOpt s':>10}{'ratio':>7}"
        f"{'ok':>8}{'cost':>14}{'clear mm':>13}{'pen mm':>11}{'iter':>9}"
    )

    def row(r: dict[str, Any]) -> str:
        a, b = r["ours"], r["trajopt"]
        ok = f"{'y' if a['success'] else 'N'}/{'y' if b['success'] else 'N'}"
        cost = f"{a['cost']:.2f}/{b['cost']:.2f}"
        clear = f"{1000 * a['min_clearance_m']:.1f}/{1000 * b['min_clearance_m']:.1f}"
        pen = f"{1000 * a['max_penetration_m']:.1f}/{1000 * b['max_penetration_m']:.1f}"
        its = f"{a['iterations'] if a['iterations'] is not None else '-'}/{b['iterations'] if b['iterations'] is not None else '-'}"
        return (
            f"{r['problem']:<16}{r['dof']:>4}{r['waypoints']:>4}{a['median_s']:>9.3f}"
            f"{b['median_s']:>10.3f}{r['speedup']:>6.1f}x{ok:>8}{cost:>14}{clear:>13}{pen:>11}{its:>9}"
        )

    p = report["peer"]
    lines = [
        f"uamkit vs TrajOpt ({p['package']}, {p['convex_solver']}, {p['collision_evaluator']}); "
        f"safety distance {1000 * report['safety_distance_m']:.0f} mm; pairs 'ours/TrajOpt'; "
        "ok = passes our dense verifier",
        head,
    ]
    lines += [row(r) for r in report["problems"]]
    lines += ["", "scaling (median of the runs)", head]
    lines += [row(r) for r in report["scaling"]]
    fails = [
        f"  {r['problem']} T={r['waypoints']} {who}: {r[who]['worst']}"
        for r in report["problems"] + report["scaling"]
        for who in ("ours", "trajopt")
        if not r[who]["success"]
    ]
    if fails:
        lines += ["", "not verified:", *fails]
    return "\n".join(lines)
