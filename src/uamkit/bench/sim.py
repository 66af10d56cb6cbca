"""``uamkit bench sim``: real-time factor of a closed-loop run, and the cost of one allocator call."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from uamkit.control.allocation import ALLOCATORS
from uamkit.errors import ParameterError, UamkitError
from uamkit.models.params import default_params
from uamkit.pipeline import plan_task, simulate_plan
from uamkit.scenario import load_scenario
from uamkit.sim.config import SimConfig
from uamkit.sim.disturbances import Wind
from uamkit.sim.loop import Simulator, physics_only
from uamkit.tasks.runner import robot_platform


def allocator_cost(calls: int = 2000, seed: int = 0) -> dict[str, float]:
    """Median microseconds per call of every allocator on a slowly varying wrench sequence."""
    p = default_params()
    rng = np.random.default_rng(seed)
    weight = p.total_mass_kg * p.gravity_m_s2
    out = {}
    for name, cls in ALLOCATORS.items():
        alloc = cls(p)
        times = []
        for k in range(calls):
            u = np.array([0.5 * np.sin(k / 50), 0.3 * np.cos(k / 70), weight, 0.02, -0.01, 0.0])
            u += rng.normal(0, 0.05, 6)
            t0 = time.perf_counter()
            alloc.allocate(u, 0.01)
            times.append(time.perf_counter() - t0)
        out[name] = float(np.median(times) * 1e6)
    return out


def run_sim_benchmark(
    scenario_path: Path | str, allocator: str | None = None, repeats: int = 3
) -> dict[str, Any]:
    """Plan the scenario, fly it ``repeats`` times (the same seed: the same run, timed again),
    and time the allocators; the real-time factor is the median over the runs."""
    if repeats < 1:
        raise ParameterError("repeats", repeats, "at least 1")
    scenario = load_scenario(scenario_path)
    plan = plan_task(scenario)
    if not plan.success:
        return {
            "benchmark": "sim",
            "scenario": scenario.name,
            "success": False,
            "error": "planning failed",
        }
    config = scenario.sim if allocator is None else replace(scenario.sim, allocator=allocator)
    replay = _physics_replay(plan, scenario, config)
    # the same run with every disturbance on (the moderate world's mismatch, turbulent wind,
    # dropouts and jitter, with this config's downwash) and with all of them off
    on = replace(SimConfig.preset("moderate"), **_loop_fields(config))
    off = replace(
        config, interaction=replace(config.interaction, enabled=False), wind=Wind(drag=False)
    )
    runs, physics, t_on, t_off = [], [], [], []
    for _ in range(repeats):  # interleaved: each loop timing beside a physics-only timing
        runs.append(simulate_plan(plan, scenario, config).summary)
        physics.append(replay())
        t_on.append(_loop_time(simulate_plan(plan, scenario, on).summary))
        t_off.append(_loop_time(simulate_plan(plan, scenario, off).summary))
    sim = runs[0]
    loops = [r["duration_s"] / r["real_time_factor"] for r in runs]  # the loop alone
    ratios = [lp / p for lp, p in zip(loops, physics, strict=True)]
    factors = [r["real_time_factor"] for r in runs]
    return {
        "benchmark": "sim",
        "scenario": scenario.name,
        "success": all(r["success"] for r in runs),
        "duration_s": sim["duration_s"],
        "runs": repeats,
        "loop_time_s": sim["duration_s"] / statistics.median(factors),
        "real_time_factor": statistics.median(factors),
        "real_time_factor_min": min(factors),
        "real_time_factor_max": max(factors),
        "physics_only_s": statistics.median(physics),
        # the fastest loop over the fastest physics: on a shared machine the noise only adds
        # time, so each one's minimum is the best estimate of its cost (as Python's timeit
        # advises); the paired ratios' median and range are given beside it
        "overhead_ratio": min(loops) / min(physics),
        "overhead_ratio_median": statistics.median(ratios),
        "overhead_ratio_min": min(ratios),
        "overhead_ratio_max": max(ratios),
        "position_rmse_m": sim["position_rmse_m"],
        "attitude_rmse_deg": sim["attitude_rmse_deg"],
        "deterministic": all(r["position_rmse_m"] == sim["position_rmse_m"] for r in runs),
        "allocator": config.allocator,
        "allocator_us_per_call": allocator_cost(),
        "loop_s_per_s_disturbances_on": statistics.median(t_on),
        "loop_s_per_s_disturbances_off": statistics.median(t_off),
        # each disturbed run against the undisturbed one beside it (drift cancels)
        "disturbance_cost": statistics.median(a / b for a, b in zip(t_on, t_off, strict=True))
        - 1.0,
    }


def _loop_fields(config: SimConfig) -> dict[str, Any]:
    """The settings of ``config`` that are not the world's (rates, allocator, seed)."""
    keep = ("physics_hz", "remote_hz", "onboard_hz", "arm_hz", "mocap_hz", "allocator", "seed")
    return {k: getattr(config, k) for k in keep}


def _loop_time(summary: dict[str, Any]) -> float:
    """Seconds of loop per simulated second."""
    return summary["duration_s"] / summary["real_time_factor"] / max(summary["duration_s"], 1e-9)


def _physics_replay(plan: Any, scenario: Any, config: Any) -> Callable[[], float]:
    """A timer of the physics alone over the run's strides: the run flown once recording its
    actuator inputs and gripper events, then replayed on a fresh world without control."""
    platform = robot_platform(scenario.task)
    inputs = Simulator(platform, scenario.world, plan.plan, config).run(record_inputs=True).inputs
    if inputs is None:  # cannot happen: the run was asked to record them
        raise UamkitError("the simulated run recorded no actuator inputs")

    def timed() -> float:
        sim = Simulator(platform, scenario.world, plan.plan, config)
        return physics_only(sim, inputs)[0]

    return timed


def format_sim_benchmark(r: dict[str, Any]) -> str:
    """Plain text of :func:`run_sim_benchmark`."""
    if "real_time_factor" not in r:
        return f"sim benchmark: {r['scenario']}: {r.get('error')}"
    lines = [
        f"closed-loop simulation of '{r['scenario']}' ({r['allocator']} allocation)",
        f"  simulated {r['duration_s']:.1f} s in {r['loop_time_s']:.2f} s: {r['real_time_factor']:.1f}x real time"
        f" (median of {r['runs']}; {r['real_time_factor_min']:.1f}-{r['real_time_factor_max']:.1f}x)",
        f"  physics alone (the same strides and inputs, no control): {r['physics_only_s']:.2f} s;"
        f" loop / physics = {r['overhead_ratio']:.2f} (fastest of each; paired runs: median"
        f" {r['overhead_ratio_median']:.2f}, {r['overhead_ratio_min']:.2f}-"
        f"{r['overhead_ratio_max']:.2f})",
        f"  every disturbance on (the moderate world) costs {100 * r['disturbance_cost']:+.0f} %"
        f" over all off",
        f"  tracking: position RMSE {1000 * r['position_rmse_m']:.1f} mm, attitude RMSE {r['attitude_rmse_deg']:.2f} deg;"
        f" task {'succeeded' if r['success'] else 'FAILED'}",
        "  allocator cost (median per call):",
    ]
    lines += [f"    {k:<14} {v:7.0f} us" for k, v in r["allocator_us_per_call"].items()]
    return "\n".join(lines)
