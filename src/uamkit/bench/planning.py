"""``uamkit bench planning``: the fixed VKC problems, timed over repeated runs.

Per problem: DoF, waypoints, success, median/min/max wall time, iterations, min clearance
(dense verifier), max constraint violation; and a scaling run over waypoint counts. Each run
builds nothing but the solver: the problem (chain, start state) is made once beforehand.
"""

from __future__ import annotations

import os
import platform as host
import statistics
import time
from collections.abc import Callable
from typing import Any

from uamkit.bench.problems import PROBLEMS, with_waypoints
from uamkit.errors import PlanningError
from uamkit.planning.problem import PlannerOptions
from uamkit.planning.solver import plan

Progress = Callable[[str], None]


def _run(
    make: Callable[[PlannerOptions | None], Any], options: PlannerOptions, repeats: int
) -> dict[str, Any]:
    problem = make(options)
    times, runs = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        try:
            result = plan(problem)
            ok, res = True, result
        except PlanningError as exc:
            ok, res = False, exc.result
        times.append(time.perf_counter() - t0)
        runs.append((ok, res))
    ok_all = all(ok for ok, _ in runs)
    last = runs[-1][1]
    return {
        "problem": problem.name,
        "dof": problem.n,
        "waypoints": problem.T,
        "success": ok_all,
        "runs": repeats,
        "median_s": statistics.median(times),
        "min_s": min(times),
        "max_s": max(times),
        "iterations": None if last is None else last.iterations,
        "attempts": None if last is None else last.attempts,
        "min_clearance_m": None if last is None else last.min_clearance_m,
        "max_violation": None if last is None else last.max_violation,
        "verified": ok_all and all(r.verification.ok for _, r in runs),
    }


def machine() -> dict[str, Any]:
    """The host a benchmark ran on."""
    return {"cpus": os.cpu_count(), "python": host.python_version(), "platform": host.platform()}


def run_planning_benchmark(
    repeats: int = 5,
    waypoints: int = 30,
    scaling: tuple[int, ...] = (15, 30, 60),
    scaling_repeats: int = 3,
    problems: tuple[str, ...] = tuple(PROBLEMS),
    progress: Progress | None = None,
) -> dict[str, Any]:
    """Run every problem ``repeats`` times at ``waypoints``, then each at the ``scaling`` counts."""
    say = progress or (lambda _msg: None)
    base = PlannerOptions(n_waypoints=waypoints)
    results = []
    for k, name in enumerate(problems):
        say(f"[{k + 1}/{len(problems)}] {name}: {repeats} runs at {waypoints} waypoints")
        results.append(_run(PROBLEMS[name], base, repeats))
    scaling_rows = []
    for name in problems:
        for n in scaling:
            say(f"scaling {name}: {n} waypoints")
            scaling_rows.append(_run(PROBLEMS[name], with_waypoints(base, n), scaling_repeats))
    return {
        "benchmark": "planning",
        "machine": machine(),
        "problems": results,
        "scaling": scaling_rows,
    }


def format_planning_benchmark(report: dict[str, Any]) -> str:
    """A plain-text table of :func:`run_planning_benchmark`."""
    head = f"{'problem':<18}{'DoF':>4}{'T':>4}{'ok':>4}{'median s':>10}{'min s':>8}{'max s':>8}{'iter':>6}{'clear mm':>10}{'viol':>9}"
    lines = ["VKC planning benchmark", head]

    def row(r: dict[str, Any]) -> str:
        clear = "-" if r["min_clearance_m"] is None else f"{1000 * r['min_clearance_m']:.1f}"
        viol = "-" if r["max_violation"] is None else f"{r['max_violation']:.1e}"
        return (
            f"{r['problem']:<18}{r['dof']:>4}{r['waypoints']:>4}{'yes' if r['success'] else 'NO':>4}"
            f"{r['median_s']:>10.3f}{r['min_s']:>8.3f}{r['max_s']:>8.3f}{r['iterations'] or 0:>6}{clear:>10}{viol:>9}"
        )

    lines += [row(r) for r in report["problems"]]
    lines += ["", "scaling (median of the runs)", head]
    lines += [row(r) for r in report["scaling"]]
    return "\n".join(lines)
