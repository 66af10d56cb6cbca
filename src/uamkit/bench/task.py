"""``uamkit bench task``: whole-task planning time of the shipped scenarios (median of runs),
and how long the planner takes to say "out of reach" where a task asks for what the platform
cannot do (:data:`OUT_OF_REACH`, a scenario the benchmark ships)."""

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
# the cabinet task with the toy where the platform cannot reach: planned to be answered
OUT_OF_REACH = (
    Path(__file__).resolve().parents[1] / "assets" / "bench" / "cabinet_out_of_reach.toml"
)
DEFAULT = (*SHIPPED, str(OUT_OF_REACH))


def _outcome(plan: Any) -> str:
    """'planned', or the failed step's category (e.g. 'out of reach')."""
    failed = plan.failed_step
    return "planned" if failed is None else f"{failed.failure}"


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
        times, outcomes, steps = [], set(), 0
        for k in range(repeats):
            say(f"{scenario.name}: run {k + 1}/{repeats}")
            t0 = time.perf_counter()
            plan = plan_task(scenario)
            times.append(time.perf_counter() - t0)
            outcomes.add(_outcome(plan))
            steps = len(plan.steps)
        expected = "out of reach" if path.resolve() == OUT_OF_REACH else "planned"
        outcome = outcomes.pop() if len(outcomes) == 1 else "differs between runs"
        rows.append(
            {
                "scenario": scenario.name,
                "file": str(path),
                "steps": steps,
                "outcome": outcome,
                "expected": expected,
                "success": outcome == expected,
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
        f"{'scenario':<22}{'steps':>6}{'outcome':>14}{'median s':>10}{'min s':>8}{'max s':>8}"
        f"{'x drawer':>10}",
    ]
    for r in report["scenarios"]:
        outcome = r["outcome"] if r["success"] else f"{r['outcome']} (!)"
        lines.append(
            f"{r['scenario']:<22}{r['steps']:>6}{outcome:>14}"
            f"{r['median_s']:>10.2f}{r['min_s']:>8.2f}{r['max_s']:>8.2f}"
            f"{r['over_drawer']:>10.2f}"
        )
    lines.append(
        f"(x drawer: the median over the shipped drawer task's, {report['drawer_median_s']:.2f} s)"
    )
    lines.append(
        "((!): not the outcome expected: a shipped task plans, cabinet_out_of_reach is answered "
        "'out of reach')"
    )
    return "\n".join(lines)
