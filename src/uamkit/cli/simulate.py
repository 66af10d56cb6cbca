"""``uamkit simulate PLAN_DIR --out DIR`` and ``uamkit run SCENARIO --out DIR``."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

from uamkit.cli.plan import progress
from uamkit.errors import ScenarioError
from uamkit.io import write_json_atomic
from uamkit.sim.config import ALLOCATOR_NAMES, SimConfig
from uamkit.sim.loop import SimResult
from uamkit.sim.run import simulate_plan, write_timeseries
from uamkit.tasks.plan_io import load_plan, plan_document, write_plan
from uamkit.tasks.runner import plan_task, robot_platform
from uamkit.tasks.scenario import Scenario, load_scenario


def _sim_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument(
        "--allocator",
        choices=ALLOCATOR_NAMES,
        default=None,
        help="control allocation (default: the scenario's [sim] allocator, else nullspace)",
    )
    p.add_argument("--seed", type=int, default=None, help="noise seed (default: the scenario's)")
    p.add_argument(
        "--no-noise", action="store_true", help="no measurement, IMU or communication noise"
    )
    p.add_argument(
        "--delay",
        type=float,
        default=None,
        help="communication delay (s; default: the scenario's [sim] delay_s, else 0.02)",
    )


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``run`` and ``simulate``."""
    p = sub.add_parser("run", help="plan a scenario and fly it in the closed-loop simulator")
    p.add_argument("scenario", type=Path)
    _sim_args(p)
    p.set_defaults(func=run)
    s = sub.add_parser("simulate", help="fly a saved plan (a folder written by `uamkit plan`)")
    s.add_argument("plan", type=Path, help="plan folder (or its plan.json)")
    _sim_args(s)
    s.set_defaults(func=simulate)


def _config(args: argparse.Namespace, scenario: Scenario) -> SimConfig:
    """The scenario's [sim] settings with the command line's over them."""
    kw: dict[str, object] = {}
    if args.allocator is not None:
        kw["allocator"] = args.allocator
    if args.delay is not None:
        kw["delay_s"] = args.delay
    if args.seed is not None:
        kw["seed"] = args.seed
    if args.no_noise:
        kw |= {k: 0.0 for k in SimConfig.__dataclass_fields__ if "noise" in k}
    return dataclasses.replace(scenario.sim, **kw)  # type: ignore[arg-type]


def _fly(args: argparse.Namespace, scenario: Scenario, plan_doc: dict, summary: dict) -> int:
    return fly(args.out, scenario, plan_doc, summary, _config(args, scenario))


def fly(out: Path, scenario: Scenario, plan_doc: dict, summary: dict, config: SimConfig) -> int:
    """Simulate ``plan_doc``, write ``timeseries.npz`` and the ``sim`` part of ``summary.json``
    into ``out``, print the metrics; 0 if the task succeeded physically."""
    platform = robot_platform(scenario)
    result, sim = simulate_plan(platform, scenario, plan_doc, config, progress)
    write_timeseries(result, out / "timeseries.npz")
    summary = {
        **summary,
        "success": bool(summary.get("success", True)) and sim["success"],
        "sim": sim,
    }
    write_json_atomic(out / "summary.json", summary)
    print(
        f"simulated {sim['duration_s']:.1f} s in {sim['wall_time_s']:.1f} s ({sim['real_time_factor']:.1f}x real time)"
    )
    print(
        f"  position RMSE {1000 * sim['position_rmse_m']:.1f} mm (max {1000 * sim['max_position_error_m']:.1f}),"
        f" attitude RMSE {sim['attitude_rmse_deg']:.2f} deg, arm RMSE {sim['arm_rmse_rad']:.3f} rad,"
        f" rotors saturated {100 * sim['saturation_fraction']:.1f} %"
    )
    for c in sim["task_checks"]:
        print(
            f"  {'ok ' if c['passed'] else 'FAILED'} {c['name']}: {c['value']:.4f} (tolerance {c['tolerance']:g})"
        )
    if not sim["stable"]:
        print("  the flight became unstable (position error above 0.5 m); stopped", file=sys.stderr)
    report = write_visuals(out, scenario, summary, result)
    print(f"results: {out / 'summary.json'}, {out / 'timeseries.npz'}")
    print(f"report: {report}")
    return 0 if summary["success"] else 1


def write_visuals(out: Path, scenario: Scenario, summary: dict, result: SimResult) -> Path:
    """Plots, keyframes, the animation and ``report.html``; returns the report's path."""
    from uamkit.viz.plots import load_timeseries, plot_run
    from uamkit.viz.render import render_animation, render_keyframes
    from uamkit.viz.replay import write_replay
    from uamkit.viz.report import write_report

    ts = load_timeseries(out / "timeseries.npz")
    figures = plot_run(ts, out, scenario.name)
    replay = write_replay(result, ts["reference"][:, :3], out / "replay.html")
    try:
        keyframes = render_keyframes(result, out)
        animation = render_animation(result, out / "run.gif", every=2) if result.frames else None
    except Exception as exc:
        print(
            f"  no pictures: offscreen rendering failed ({exc}); set MUJOCO_GL=egl or osmesa",
            file=sys.stderr,
        )
        keyframes, animation = [], None
    return write_report(
        out,
        summary,
        scenario.description,
        figures,
        keyframes,
        animation,
        list(result.segments),
        replay,
    )


def run(args: argparse.Namespace) -> int:
    """Plan, then simulate."""
    scenario = load_scenario(args.scenario)
    _config(args, scenario)  # validate before planning
    plan = plan_task(scenario, progress)
    summary_path = write_plan(plan, args.out)
    summary = json.loads(summary_path.read_text())
    if not plan.success:
        failed = plan.failed_step
        print(
            f"planning failed at step {failed.index + 1 if failed else '?'}: {failed.error if failed else ''}",
            file=sys.stderr,
        )
        return 1
    print(f"planned {len(plan.steps)} steps in {plan.planning_time_s:.2f} s")
    return _fly(args, scenario, json.loads(json.dumps(plan_document(plan))), summary)


def simulate(args: argparse.Namespace) -> int:
    """Simulate a saved plan."""
    doc = load_plan(args.plan)
    if not doc.get("scenario_file"):
        raise ScenarioError(f"{args.plan}: the plan does not name its scenario file")
    scenario = load_scenario(doc["scenario_file"])
    folder = args.plan if args.plan.is_dir() else args.plan.parent
    summary_file = folder / "summary.json"
    summary = (
        json.loads(summary_file.read_text())
        if summary_file.is_file()
        else {"scenario": scenario.name}
    )
    return _fly(args, scenario, doc, summary)
