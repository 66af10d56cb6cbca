"""``uamkit bench inflight``: the shipped tasks flown with and without replanning in flight
(:mod:`uamkit.sim.replanning`), in the same disturbance presets and on the same seeds, side by
side: successes, the clearance each flight kept, what failed, and what the replanner did.
``widen_m`` plans each task with every step's safety distance widened by that much first (a
task that then does not plan says at which step and why); ``world_m`` plans it with the
world's margin (``[planner] world_margin_m``: its free flights and carries that much wider
where their ends allow, :func:`uamkit.planning.margins.widen_plan`); ``clearance_m`` turns the
replanner's clearance trigger on in the flights that replan (``replan_clearance_m``)."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from uamkit.errors import ParameterError
from uamkit.pipeline import plan_task, simulate_plan
from uamkit.scenario import Scenario, load_scenario
from uamkit.sim.config import SimConfig
from uamkit.sim.disturbances import PRESETS

TASKS = ("drawer", "cabinet", "lightbulb")


def _failure(summary: dict[str, Any]) -> str:
    """What a failed flight failed on: the first failing task check's kind, or unstable."""
    if not summary["stable"]:
        return "unstable"
    failed = [c for c in summary["task_checks"] if not c["passed"]]
    return (failed[0]["kind"] or failed[0]["name"]) if failed else ""


def _flights(
    scenario: Scenario,
    plan: Any,
    presets: tuple[str, ...],
    seeds: int,
    hz: float,
    say: Callable,
    clearance_m: float = 0.0,
) -> dict[str, Any]:
    task = scenario.task.name
    out: dict[str, Any] = {}
    for preset in presets:
        rows: dict[str, list[dict[str, Any]]] = {"off": [], "on": []}
        for seed in range(seeds):
            base = SimConfig.preset(preset, seed=seed, allocator=scenario.sim.allocator)
            for mode, rate in (("off", 0.0), ("on", hz)):
                cfg = dataclasses.replace(
                    base, replan_hz=rate, replan_clearance_m=clearance_m if rate else 0.0
                )
                s = simulate_plan(plan, scenario, cfg)
                rows[mode].append(s.summary)
                verdict = "ok" if s.summary["success"] else _failure(s.summary)
                say(f"{task} {preset} seed {seed} replanning {mode}: {verdict}")
        out[preset] = {mode: _entry(r) for mode, r in rows.items()}
    return out


def widened(scenario: Scenario, widen_m: float, world_m: float = 0.0) -> Scenario:
    """``scenario`` with every step's safety distance (``[planner] safety_distance_m``) larger
    by ``widen_m`` and its world margin (``world_margin_m``) at ``world_m`` (0: as it was)."""
    if widen_m == 0.0 and world_m == 0.0:
        return scenario
    steps = []
    for s in scenario.task.steps:
        planner = dataclasses.replace(
            s.planner, safety_distance_m=s.planner.safety_distance_m + widen_m
        )
        if world_m:
            planner = dataclasses.replace(planner, world_margin_m=world_m)
        steps.append(dataclasses.replace(s, planner=planner))
    return dataclasses.replace(
        scenario, task=dataclasses.replace(scenario.task, steps=tuple(steps))
    )


def _entry(rows: list[dict[str, Any]]) -> dict[str, Any]:
    clear = [r["clearance"]["min_m"] for r in rows]
    used = [r["replanning"].get("used", 0) for r in rows]
    rejected = [r["replanning"].get("rejected", 0) for r in rows]
    by_clearance = [r["replanning"].get("clearance_triggered", 0) for r in rows]
    return {
        "successes": sum(bool(r["success"]) for r in rows),
        "runs": len(rows),
        "clearance_m_median": float(np.median(clear)),
        "clearance_m_min": float(np.min(clear)),
        "failures": {
            k: sum(1 for r in rows if not r["success"] and _failure(r) == k)
            for k in sorted({_failure(r) for r in rows if not r["success"]})
        },
        "failed_seeds": [i for i, r in enumerate(rows) if not r["success"]],
        "replans_used": int(np.sum(used)),
        "replans_rejected": int(np.sum(rejected)),
        "replans_by_clearance": int(np.sum(by_clearance)),
    }


@dataclass(frozen=True)
class Margins:
    """The margins the tasks are planned and flown with (m; 0: as the scenario has them):
    every step's safety distance ``widen_m`` wider, its world margin (``world_margin_m``) at
    ``world_m``, and the replanner's clearance trigger (``replan_clearance_m``) at
    ``clearance_m`` in the flights that replan."""

    widen_m: float = 0.0
    world_m: float = 0.0
    clearance_m: float = 0.0

    def __post_init__(self) -> None:
        for flag, value in (
            ("--widen-margin", self.widen_m),
            ("--world-margin", self.world_m),
            ("--clearance-trigger", self.clearance_m),
        ):
            if not 0.0 <= value <= 0.1:
                raise ParameterError(flag, value, "a distance in [0, 0.1] m")


def run_inflight_benchmark(
    presets: tuple[str, ...] = ("paper", "moderate", "turbulent", "severe"),
    seeds: int = 12,
    hz: float = 5.0,
    tasks: tuple[str, ...] = TASKS,
    progress: Callable[[str], None] | None = None,
    margins: Margins = Margins(),
) -> dict[str, Any]:
    """Plan each task once (with the ``margins``' safety distance and world margin); fly it on
    seeds 0..seeds-1 in each preset, without replanning and with it at ``hz`` (and the
    clearance trigger of the ``margins``)."""
    unknown = [p for p in presets if p not in PRESETS]
    if unknown:
        raise ParameterError("--presets", unknown[0], f"presets of {', '.join(PRESETS)}")
    if seeds < 1 or not 0 < hz <= 50:
        raise ParameterError("--seeds/--replan-hz", (seeds, hz), "seeds >= 1, a rate in (0, 50]")
    widen_m, world_m, clearance_m = margins.widen_m, margins.world_m, margins.clearance_m
    say = progress or (lambda _m: None)
    report: dict[str, Any] = {
        "benchmark": "inflight",
        "presets": list(presets),
        "seeds": list(range(seeds)),
        "replan_hz": hz,
        "widen_margin_m": widen_m,
        "world_margin_m": world_m,
        "clearance_trigger_m": clearance_m,
        "tasks": {},
        "not_planned": {},
    }
    for task in tasks:
        scenario = widened(load_scenario(task), widen_m, world_m)
        plan = plan_task(scenario)
        if not plan.success:
            failed = plan.failed_step
            why = f"step '{failed.name}': {failed.error}" if failed else "no step planned"
            report["not_planned"][task] = why
            say(f"{task}: does not plan ({why})")
            continue
        report["tasks"][task] = _flights(scenario, plan, presets, seeds, hz, say, clearance_m)
    return report


def format_inflight_benchmark(report: dict[str, Any]) -> str:
    """A table: one line per task and preset, without and with replanning."""
    n = len(report["seeds"])
    widen = report.get("widen_margin_m", 0.0)
    wider = f", safety distances {1000 * widen:g} mm wider" if widen else ""
    world = report.get("world_margin_m", 0.0)
    if world:
        wider += f", the world's margin {1000 * world:g} mm"
    trigger = report.get("clearance_trigger_m", 0.0)
    if trigger:
        wider += f", the clearance trigger at {1000 * trigger:g} mm"
    lines = [
        f"in-flight replanning at {report['replan_hz']:g} Hz, seeds 0-{n - 1}{wider}: "
        "without | with",
        f"{'task':<11}{'preset':<10}{'ok':>6}{'clear mm':>10}  {'fails':<48}|"
        f"{'ok':>6}{'clear mm':>10}  {'fails':<48}{'replans':>9}",
    ]
    for task, by_preset in report["tasks"].items():
        for preset, e in by_preset.items():
            cells = []
            for mode in ("off", "on"):
                r = e[mode]
                fails = ", ".join(f"{k} {v}" for k, v in r["failures"].items()) or "-"
                cells.append(
                    f"{r['successes']:>3}/{r['runs']:<2}{1000 * r['clearance_m_median']:>10.1f}"
                    f"  {fails:<48}"
                )
            used = e["on"]["replans_used"]
            lines.append(f"{task:<11}{preset:<10}{cells[0]}|{cells[1]}{used:>9}")
    for task, why in report.get("not_planned", {}).items():
        lines.append(f"{task:<11}does not plan: {why}")
    return "\n".join(lines)
