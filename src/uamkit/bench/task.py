"""``uamkit bench task``: whole-task planning time of the shipped scenarios (median of runs)."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from uamkit.pipeline import plan_task
from uamkit.scenario import load_scenario, scenario_path

SHIPPED = ("drawer", "cabinet", "lightbulb")
REFERENCE = "drawer"  # times are also given over the shipped drawer task's


def run_task_benchmark(
    paths: Sequence[Path | str], repeats: int = 3, progress: Callable[[str], None] | None = None
) -> dict[str, Any]:
    """Plan each scenario ``repeats`` times; per scenario the median, min and max wall time,
    and the median over the shipped drawer task's (planned too where it is not among
    ``paths``: the reference every time is given against, so that machines compare)."""
    say = progress or (lambda _m: None)
    rows: list[dict[str, Any]] = []
    names = [load_scenario(p).name for p in paths]
    reference = [] if REFERENCE in names else [REFERENCE]
    for path in [*paths, *reference]:
        scenario = load_scenario(path)
        path = scenario_path(path)
        times, ok, steps = [], True, 0
        for k in range(repeats):
            say(f"{scenario.name}: run {k + 1}/{repeats}")
            t0 = time.perf_counter()
            plan = plan_task(scenario)
            times.append(time.perf_counter() - t0)
            ok = ok and plan.success
            steps = len(plan.steps)
        rows.append(
            {
                "scenario": scenario.name,
                "file": str(path),
                "steps": steps,
                "success": ok,
                "runs": repeats,
                "median_s": statistics.median(times),
                "min_s": min(times),
                "max_s": max(times),
            }
        )
    drawer = float(next(r for r in rows if r["scenario"] == REFERENCE)["median_s"])
    for r in rows:
        r["over_drawer"] = float(r["median_s"]) / drawer
    return {"benchmark": "task", "scenarios": rows[: len(paths)], "drawer_median_s": drawer}


def format_task_benchmark(report: dict[str, Any]) -> str:
    """Plain-text table of :func:`run_task_benchmark`."""
    lines = [
        "whole-task planning benchmark",
        f"{'scenario':<14}{'steps':>6}{'ok':>5}{'median s':>10}{'min s':>8}{'max s':>8}"
        f"{'x drawer':>10}",
    ]
    for r in report["scenarios"]:
        lines.append(
            f"{r['scenario']:<14}{r['steps']:>6}{'yes' if r['success'] else 'NO':>5}"
            f"{r['median_s']:>10.2f}{r['min_s']:>8.2f}{r['max_s']:>8.2f}"
            f"{r['over_drawer']:>10.2f}"
        )
    lines.append(
        f"(x drawer: the median over the shipped drawer task's, {report['drawer_median_s']:.2f} s)"
    )
    return "\n".join(lines)
