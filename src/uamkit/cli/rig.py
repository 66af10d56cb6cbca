"""``uamkit fly PLAN_DIR --rig RIG.toml`` and ``uamkit twin SCENARIO_OR_PLAN --rig RIG.toml``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from uamkit.errors import UamkitError


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``fly`` and ``twin``."""
    f = sub.add_parser(
        "fly", help="fly a saved plan on a real platform (or its twin) through a rig file"
    )
    f.add_argument("plan", type=Path, help="plan folder (written by `uamkit plan` or `run`)")
    f.add_argument("--rig", required=True, help="rig file, or 'twin' for the shipped twin rig")
    f.add_argument("--out", type=Path, required=True, help="output folder (log, summary, plots)")
    f.add_argument("--allocator", default="downwash", help="control allocation (default: downwash)")
    _time_scale_argument(f)
    f.set_defaults(func=fly)
    t = sub.add_parser(
        "twin", help="serve the simulated plant in real time behind the rig's hardware links"
    )
    t.add_argument("source", type=Path, help="a plan folder, or a scenario (planned first)")
    t.add_argument("--rig", required=True, help="rig file, or 'twin' for the shipped twin rig")
    t.add_argument("--out", type=Path, required=True, help="output folder (twin_summary.json)")
    t.add_argument(
        "--preset",
        "--world",  # the old name, kept for a release
        dest="preset",
        default="paper",
        help="the plant's disturbance preset (default paper; --world: its old name)",
    )
    t.add_argument("--duration", type=float, default=None, help="stop after this much flight (s)")
    t.add_argument(
        "--exit-after-idle",
        type=float,
        default=None,
        metavar="S",
        help="stop S seconds after the last setpoint (once some arrived)",
    )
    t.add_argument(
        "--cut-mocap-at",
        type=float,
        default=None,
        metavar="S",
        help="stop streaming motion capture S seconds into the flight (a fault to test the "
        "watchdog)",
    )
    _time_scale_argument(t)
    t.set_defaults(func=twin)


def _time_scale_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--time-scale",
        type=float,
        default=None,
        metavar="S",
        help="the rig file's time_scale instead: the twin and the loop at S of real time "
        "(give both the same; twin links only)",
    )


def _load_rig(args: argparse.Namespace):
    """The rig file, with ``--time-scale`` in place of its own where given (checked again)."""
    import dataclasses

    from uamkit.rig.config import RigError, load_rig

    rig = load_rig(args.rig)
    if args.time_scale is None:
        return rig
    try:
        return dataclasses.replace(rig, time_scale=args.time_scale)
    except UamkitError as exc:
        raise RigError(f"--time-scale: {exc}") from None


def _plan_and_scenario(source: Path):
    from uamkit.pipeline import load_plan_and_scenario, plan_task
    from uamkit.scenario import load_scenario

    if source.is_dir() or source.suffix == ".json":
        plan, scenario, _ = load_plan_and_scenario(source)
        return plan, scenario
    scenario = load_scenario(source)
    task_plan = plan_task(scenario)
    if not task_plan.success:
        raise UamkitError(f"{source}: planning failed; nothing to serve")
    return task_plan.plan, scenario


def fly(args: argparse.Namespace) -> int:
    """Pre-flight, fly, land; exit 0 when the plan was flown to the end and landed."""
    from uamkit.pipeline import load_plan_and_scenario, prepare_out
    from uamkit.rig.fly import fly_plan
    from uamkit.sim.config import SimConfig
    from uamkit.tasks.runner import robot_platform

    SimConfig(allocator=args.allocator)  # validate
    rig = _load_rig(args)
    plan, scenario, _ = load_plan_and_scenario(args.plan)
    prepare_out(args.out)
    summary = fly_plan(
        robot_platform(scenario.task),
        plan,
        rig,
        args.out,
        args.allocator,
        _progress,
        world=scenario.world,
    )
    f = summary["flight"]
    print(
        f"flew '{plan.scenario}' on rig '{rig.name}': plan {'completed' if f['completed_plan'] else 'NOT completed'},"
        f" {'landed' if f['landed'] else 'NOT landed'}"
    )
    if "position_rmse_m" in f:
        print(
            f"  position RMSE {1000 * f['position_rmse_m']:.1f} mm (max {1000 * f['max_position_error_m']:.0f}),"
            f" attitude RMSE {f['attitude_rmse_deg']:.2f} deg"
        )
    print(
        f"  loop: {f['ticks']} ticks, {100 * f['deadline_miss_share']:.2f} % deadlines missed,"
        f" jitter {f['jitter_ms']:.2f} ms (worst {f['max_late_ms']:.1f} ms late)"
    )
    r = summary.get("replanning", {})
    if r.get("on"):
        print(
            f"  replanning: {r['used']} of {r['requested']} replans used ({r['late']} late,"
            f" {r['rejected']} rejected; compute median {1000 * r['compute_s_median']:.0f} ms)"
        )
    for e in f["watchdog_events"]:
        print(f"  {e['event']}: {e['detail']} -> {e['mode']}")
    print(f"results: {args.out.resolve()} (flight.mcap, summary.json, plots)")
    return 0 if summary["success"] else 1


def twin(args: argparse.Namespace) -> int:
    """Serve the twin until stopped; print its task checks (exit status 1 where one failed)."""
    from uamkit.pipeline import prepare_out
    from uamkit.rig.twin import Twin, run_twin
    from uamkit.sim.config import SimConfig
    from uamkit.sim.disturbances import PRESETS
    from uamkit.tasks.runner import robot_platform
    from uamkit.tasks.steps import PlaceStep

    if args.preset not in PRESETS:
        raise UamkitError(f"--preset: got {args.preset!r}, expected one of {', '.join(PRESETS)}")
    rig = _load_rig(args)
    plan, scenario = _plan_and_scenario(args.source)
    prepare_out(args.out)
    config = SimConfig.preset(args.preset, seed=scenario.sim.seed)

    def ready(tw) -> None:
        radios = ", ".join(rig.radios.uris)
        natnet = f"{rig.mocap.host}:{rig.mocap.command_port}"
        where = f"{radios}; servos on {rig.servos.port}; NatNet on {natnet}"
        pace = "" if rig.time_scale == 1.0 else f" (at {rig.time_scale:g} of real time)"
        print(f"twin of '{plan.scenario}' ready{pace}: {where}", flush=True)

    placements = [
        (st.object, st.into, st.into_link)
        for st in scenario.task.steps
        if isinstance(st, PlaceStep) and st.into is not None and st.into_link is not None
    ]
    platform = robot_platform(scenario.task)
    twin = Twin(platform, scenario.world, plan, rig, config, args.cut_mocap_at, placements)
    summary = run_twin(twin, args.out, args.duration, args.exit_after_idle, ready)
    for c in summary["task_checks"]:
        print(f"  {'ok ' if c['passed'] else 'FAILED'} {c['name']}: {c['value']:.4f}")
    print(
        f"twin: {summary['simulated_s']:.1f} s simulated, worst lag {1000 * summary['max_lag_s']:.1f} ms"
    )
    if not summary["success"]:
        failed = sum(not c["passed"] for c in summary["task_checks"])
        why = f"{failed} task check(s) failed" if failed else "no task checks were made"
        print(f"twin: {why} (see {args.out / 'twin_summary.json'})", file=sys.stderr)
        return 1
    return 0


def _progress(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)
