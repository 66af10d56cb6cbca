"""``uamkit bench replan``: how long a warm replan of the rest of a motion takes, against
planning that motion cold.

For each planning problem of ``uamkit bench planning``: the motion is planned cold (the
median over ``repeats``); then, at ``cuts`` points along it (a seeded draw of where), the rest
of the motion is re-optimized from there, at the problem's waypoints, warm-started from the
trajectory (:func:`uamkit.planning.solver.replan`, :func:`~uamkit.planning.solver.warm_seed`).
On the free-flying problem the state it starts from is pushed off the trajectory first (up to
``push_m`` in each of x, y and z, as a gust would); an articulated problem starts on it (its
chain holds the object, so a push moves the object with it, which the problem's closed chain
does not model). Each replan is verified as every plan is; the latencies' median and 99th
percentile are reported with their ratio to the cold plan (the aim: the 99th percentile within
a quarter of the cold plan).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from uamkit.bench.problems import PROBLEMS
from uamkit.errors import ParameterError, PlanningError
from uamkit.planning.solver import plan, replan, warm_seed

FREE_FLYING = ("reach_over_wall",)  # the problems whose start a push may move


def _state_at(X: np.ndarray, at: float) -> np.ndarray:
    k = np.arange(len(X))
    return np.array([np.interp(at, k, X[:, j]) for j in range(X.shape[1])])


def _problem(name: str, repeats: int, cuts: int, push_m: float, seed: int) -> dict[str, Any]:
    problem = PROBLEMS[name](None)
    cold = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = plan(problem)  # the same plan each time (planning is deterministic)
        cold.append(time.perf_counter() - t0)
    X = result.trajectory
    rng = np.random.default_rng(seed)
    latencies, iterations, failures = [], [], []
    for _ in range(cuts):
        at = float(rng.uniform(1.0, 0.7 * (len(X) - 1)))
        state = _state_at(X, at)
        if name in FREE_FLYING:
            state[:3] += rng.uniform(-push_m, push_m, 3)
        pushed = dataclasses.replace(problem, start=state)
        t0 = time.perf_counter()
        try:
            r = replan(pushed, warm_seed(X, state, at, problem.T))
            iterations.append(r.iterations)
        except PlanningError as exc:
            failures.append(str(exc).split(": ", 1)[-1][:160])
        latencies.append(time.perf_counter() - t0)
    cold_s = float(np.median(cold))
    p50, p99 = (float(np.percentile(latencies, q)) for q in (50, 99))
    return {
        "problem": name,
        "waypoints": problem.T,
        "cold_s": cold_s,
        "cold_iterations": result.iterations,
        "replans": cuts,
        "verified": cuts - len(failures),
        "replan_p50_s": p50,
        "replan_p99_s": p99,
        "p50_over_cold": p50 / cold_s,
        "p99_over_cold": p99 / cold_s,
        "iterations_median": float(np.median(iterations)) if iterations else None,
        "pushed_m": push_m if name in FREE_FLYING else 0.0,
        "failures": failures,
    }


def run_replan_benchmark(
    repeats: int = 5,
    cuts: int = 20,
    push_m: float = 0.02,
    seed: int = 0,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Every problem planned cold ``repeats`` times and replanned warm from ``cuts`` points."""
    if repeats < 1 or cuts < 1:
        raise ParameterError("--repeats/--cuts", (repeats, cuts), "at least 1 each")
    if not 0.0 <= push_m <= 0.1:
        raise ParameterError("--push", push_m, "a distance in [0, 0.1] m")
    rows = []
    for name in PROBLEMS:
        if progress is not None:
            progress(f"replan benchmark: {name}")
        rows.append(_problem(name, repeats, cuts, push_m, seed))
    return {"benchmark": "replan", "repeats": repeats, "cuts": cuts, "seed": seed, "rows": rows}


def format_replan_benchmark(report: dict[str, Any]) -> str:
    """A table: one line per problem."""
    lines = [
        f"replan benchmark: cold plan (median of {report['repeats']}) against {report['cuts']} "
        "warm replans of the rest of the motion",
        f"{'problem':<17}{'T':>4}{'cold s':>9}{'it':>4}{'p50 s':>9}{'p99 s':>9}"
        f"{'p50/cold':>10}{'p99/cold':>10}{'it':>5}{'verified':>10}{'push':>7}",
    ]
    for r in report["rows"]:
        it = "-" if r["iterations_median"] is None else f"{r['iterations_median']:g}"
        lines.append(
            f"{r['problem']:<17}{r['waypoints']:>4}{r['cold_s']:>9.3f}{r['cold_iterations']:>4}"
            f"{r['replan_p50_s']:>9.3f}{r['replan_p99_s']:>9.3f}{r['p50_over_cold']:>10.2f}"
            f"{r['p99_over_cold']:>10.2f}{it:>5}{r['verified']:>5}/{r['replans']:<4}"
            f"{1000 * r['pushed_m']:>5.0f}mm"
        )
        lines += [f"    not verified: {f}" for f in r["failures"][:3]]
    return "\n".join(lines)
