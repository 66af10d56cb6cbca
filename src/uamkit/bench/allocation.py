"""``uamkit bench allocation``: every allocator on the three shipped tasks in one world (default
the paper's, downwash interaction on), over noise seeds: successes, tracking, the share of
thrust lost to downwash, and the allocator's cost per call inside the loop."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from uamkit.control.allocation import ALLOCATORS
from uamkit.pipeline import plan_task, simulate_plan
from uamkit.scenario import load_scenario
from uamkit.sim.config import SimConfig
from uamkit.sim.disturbances import PRESET_DESCRIPTIONS

TASKS = ("drawer", "cabinet", "lightbulb")


def run_allocation_benchmark(
    seeds: int = 6,
    preset: str = "paper",
    tasks: tuple[str, ...] = TASKS,
    allocators: tuple[str, ...] = tuple(ALLOCATORS),
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Plan each task once, fly it with every allocator on seeds 0..seeds-1 in the disturbance
    ``preset``."""
    out: dict[str, Any] = {
        "benchmark": "allocation",
        "preset": preset,
        "preset_description": PRESET_DESCRIPTIONS[preset],
        "seeds": list(range(seeds)),
        "allocators": {a: {} for a in allocators},
    }
    for task in tasks:
        scenario = load_scenario(task)
        plan = plan_task(scenario)
        for alloc in allocators:
            rows = []
            for seed in range(seeds):
                cfg = SimConfig.preset(preset, seed=seed, allocator=alloc)
                s = simulate_plan(plan, scenario, cfg).summary
                rows.append(s)
                if progress is not None:
                    ok = "ok" if s["success"] else "FAILED"
                    progress(f"{task} {alloc} seed {seed}: {ok}")
            out["allocators"][alloc][task] = _entry(rows)
    out["lowest_interference"] = {
        task: min(allocators, key=lambda a: out["allocators"][a][task]["interference_loss_mean"])
        for task in tasks
    }
    return out


def _entry(rows: list[dict[str, Any]]) -> dict[str, Any]:
    def mean(key: str) -> float:
        return float(np.mean([r[key] for r in rows]))

    return {
        "successes": sum(bool(r["success"]) for r in rows),
        "runs": len(rows),
        "position_rmse_m": mean("position_rmse_m"),
        "attitude_rmse_deg": mean("attitude_rmse_deg"),
        "interference_loss_mean": mean("interference_loss_mean"),
        "interference_loss_max": float(max(r["interference_loss_max"] for r in rows)),
        "us_per_call": mean("allocator_us_per_call"),
        "failed_seeds": [i for i, r in enumerate(rows) if not r["success"]],
    }


def format_allocation_benchmark(report: dict[str, Any]) -> str:
    """A table: one line per allocator and task."""
    lines = [
        f"allocation benchmark, preset '{report['preset']}' ({report['preset_description']}), "
        f"seeds 0-{len(report['seeds']) - 1}",
        f"{'allocator':<14}{'task':<11}{'success':>9}{'pos RMSE':>11}{'att RMSE':>10}"
        f"{'loss mean':>11}{'loss max':>10}{'us/call':>9}",
    ]
    for alloc, tasks in report["allocators"].items():
        for task, e in tasks.items():
            lines.append(
                f"{alloc:<14}{task:<11}{e['successes']:>4} / {e['runs']:<2}"
                f"{1000 * e['position_rmse_m']:>8.1f} mm{e['attitude_rmse_deg']:>6.2f} deg"
                f"{100 * e['interference_loss_mean']:>9.2f} %{100 * e['interference_loss_max']:>8.1f} %"
                f"{e['us_per_call']:>9.0f}"
            )
    lowest = ", ".join(f"{t}: {a}" for t, a in report["lowest_interference"].items())
    lines.append(f"lowest interference loss: {lowest}")
    return "\n".join(lines)


__all__ = ["TASKS", "format_allocation_benchmark", "run_allocation_benchmark"]
