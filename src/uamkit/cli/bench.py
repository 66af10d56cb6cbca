"""``uamkit bench``: the shipped benchmarks (planning, whole tasks, closed-loop simulation)."""

from __future__ import annotations

import argparse
import functools
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from uamkit.bench.planning import format_planning_benchmark, run_planning_benchmark
from uamkit.bench.problems import PROBLEMS
from uamkit.bench.task import DEFAULT, format_task_benchmark, run_task_benchmark
from uamkit.io import provenance, provenance_line
from uamkit.peer.trajopt import COLLISION_EVALUATORS


def _progress(msg: str) -> None:
    """A progress line on standard error (the report goes to standard output), on a terminal
    or not: a benchmark run in the background says where it is in its log."""
    print(msg, file=sys.stderr, flush=True)


def _show(
    args: argparse.Namespace, report: dict[str, Any], text: Callable[[dict[str, Any]], str]
) -> None:
    """The report as JSON (``--json``) or as text, with what it was measured with."""
    made_with = report.get("made_with") or getattr(args, "made_with", None) or provenance()
    report = {**report, "made_with": made_with}
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(text(report))
        print(f"measured with {provenance_line(report['made_with'])}")


def register(sub: argparse._SubParsersAction) -> None:
    """Add the sub-command to the CLI."""
    p = sub.add_parser("bench", help="run a shipped benchmark")
    which = p.add_subparsers(dest="benchmark", required=True, metavar="BENCHMARK")
    for add in (_planning, _replan, _inflight, _task, _meshes, _sim, _allocation, _campaign):
        add(which)
    for parser in which.choices.values():
        parser.set_defaults(func=_started(parser.get_default("func")))


def _started(run: Callable[[argparse.Namespace], int]) -> Callable[[argparse.Namespace], int]:
    """``run`` with what it is measured with taken as it starts (a commit made while a long
    benchmark runs is not the one it ran)."""

    @functools.wraps(run)
    def call(args: argparse.Namespace) -> int:
        args.made_with = provenance()
        return run(args)

    return call


def _planning(which: argparse._SubParsersAction) -> None:
    pp = which.add_parser(
        "planning", help="VKC planner on the fixed drawer, door and reach problems"
    )
    pp.add_argument("--json", action="store_true", help="print the results as JSON")
    pp.add_argument("--repeats", type=int, default=5, help="runs per problem (default 5)")
    pp.add_argument("--waypoints", type=int, default=30, help="waypoints per problem (default 30)")
    pp.add_argument(
        "--scaling", default="15,30,60", help="waypoint counts of the scaling run ('' for none)"
    )
    pp.add_argument(
        "--problems",
        default=",".join(PROBLEMS),
        help=f"comma-separated subset of {', '.join(PROBLEMS)}",
    )
    pp.add_argument(
        "--peer",
        choices=("trajopt",),
        default=None,
        help="also run C++ TrajOpt on the same problems, alternating (needs the [peer] extra)",
    )
    pp.add_argument(
        "--safety-distance",
        type=float,
        default=None,
        metavar="M",
        help="safety distance of every problem in metres (default 0.02)",
    )
    pp.add_argument(
        "--collision-evaluator",
        choices=COLLISION_EVALUATORS,
        default="discrete_continuous",
        help="TrajOpt's collision term between waypoints (with --peer; default discrete_continuous)",
    )
    pp.set_defaults(func=run_planning)


def _replan(which: argparse._SubParsersAction) -> None:
    pr = which.add_parser(
        "replan", help="a warm replan of the rest of a motion against planning it cold"
    )
    pr.add_argument("--repeats", type=int, default=5, help="cold plans per problem (default 5)")
    pr.add_argument("--cuts", type=int, default=20, help="replans per problem (default 20)")
    pr.add_argument(
        "--push",
        type=float,
        default=0.02,
        metavar="M",
        help="the free-flying start pushed up to this far in x, y and z (default 0.02 m)",
    )
    pr.add_argument("--seed", type=int, default=0, help="where the cuts and pushes fall")
    pr.add_argument("--json", action="store_true", help="print the results as JSON")
    pr.set_defaults(func=run_replan)


def run_replan(args: argparse.Namespace) -> int:
    """Run the replan benchmark; exit 1 if a replan from the trajectory itself (an
    articulated problem's, not pushed) did not verify. A pushed start can end inside the
    safety distance, where no replan verifies: those are counted, not an error."""
    from uamkit.bench.replan import format_replan_benchmark, run_replan_benchmark

    report = run_replan_benchmark(args.repeats, args.cuts, args.push, args.seed, _progress)
    _show(args, report, format_replan_benchmark)
    on_path = [r for r in report["rows"] if r["pushed_m"] == 0.0]
    return 0 if all(r["verified"] == r["replans"] for r in on_path) else 1


def _inflight(which: argparse._SubParsersAction) -> None:
    pi = which.add_parser(
        "inflight",
        help="the shipped tasks flown with and without replanning in flight, side by side",
    )
    pi.add_argument(
        "--presets",
        default="paper,moderate,turbulent,severe",
        help="disturbance presets, comma-separated (default paper,moderate,turbulent,severe)",
    )
    pi.add_argument("--seeds", type=int, default=12, help="seeds 0..N-1 (default 12)")
    pi.add_argument(
        "--replan-hz", type=float, default=5.0, help="the replanning rate (default 5 Hz)"
    )
    pi.add_argument("--tasks", default="drawer,cabinet,lightbulb", help="tasks, comma-separated")
    pi.add_argument(
        "--widen-margin",
        type=float,
        default=0.0,
        metavar="M",
        help="plan with every step's safety distance M metres wider (default 0)",
    )
    pi.add_argument(
        "--world-margin",
        type=float,
        default=0.0,
        metavar="M",
        help="plan every step with the world's margin M (world_margin_m: free flights and "
        "carries M metres wider where their ends allow; default 0)",
    )
    pi.add_argument(
        "--clearance-trigger",
        type=float,
        default=0.0,
        metavar="M",
        help="the flights that replan also replan at once where measured more than M metres "
        "inside the plan's clearance (replan_clearance_m; default 0: off)",
    )
    pi.add_argument("--json", action="store_true", help="print the results as JSON")
    pi.set_defaults(func=run_inflight)


def run_inflight(args: argparse.Namespace) -> int:
    """Run the in-flight replanning benchmark (exit 0: it measures, it does not judge)."""
    from uamkit.bench.inflight import Margins, format_inflight_benchmark, run_inflight_benchmark

    presets = tuple(p for p in args.presets.split(",") if p)
    tasks = tuple(t for t in args.tasks.split(",") if t)
    report = run_inflight_benchmark(
        presets,
        args.seeds,
        args.replan_hz,
        tasks,
        _progress,
        Margins(args.widen_margin, args.world_margin, args.clearance_trigger),
    )
    _show(args, report, format_inflight_benchmark)
    return 0


def _task(which: argparse._SubParsersAction) -> None:
    pt = which.add_parser(
        "task", help="whole-task planning time of scenarios (default: the shipped ones)"
    )
    pt.add_argument(
        "scenarios",
        nargs="*",
        type=Path,
        help="scenario files (default: drawer, cabinet, lightbulb and the shipped "
        "cabinet_out_of_reach, which is to be answered 'out of reach')",
    )
    pt.add_argument("--repeats", type=int, default=3, help="runs per scenario (default 3)")
    pt.add_argument("--json", action="store_true", help="print the results as JSON")
    pt.set_defaults(func=run_task)


def _meshes(which: argparse._SubParsersAction) -> None:
    pm = which.add_parser(
        "meshes",
        help="a dataset-style mesh cabinet against the same from boxes: decomposition, planning",
    )
    pm.add_argument("--repeats", type=int, default=3, help="runs per model (default 3)")
    pm.add_argument("--json", action="store_true", help="print the results as JSON")
    pm.set_defaults(func=run_meshes)


def run_meshes(args: argparse.Namespace) -> int:
    """Run the mesh benchmark; exit 1 if a model does not plan, a mesh's parts stand out of
    it beyond the bound, or the meshes plan slower than the target."""
    from uamkit.bench.meshes import format_mesh_benchmark, run_mesh_benchmark
    from uamkit.errors import ParameterError

    if args.repeats < 1:
        raise ParameterError("--repeats", args.repeats, "at least 1")
    report = run_mesh_benchmark(args.repeats, _progress)
    _show(args, report, format_mesh_benchmark)
    return 0 if report["success"] else 1


def _sim(which: argparse._SubParsersAction) -> None:
    ps = which.add_parser(
        "sim", help="real-time factor of the drawer run and the allocator cost per call"
    )
    ps.add_argument(
        "scenario", nargs="?", type=Path, default=None, help="scenario (default: the drawer task)"
    )
    ps.add_argument(
        "--allocator",
        default=None,
        help="allocation method of the run (default: the scenario's [sim] allocator)",
    )
    ps.add_argument(
        "--repeats", type=int, default=3, help="runs to time (default 3; the median is reported)"
    )
    ps.add_argument("--json", action="store_true", help="print the results as JSON")
    ps.set_defaults(func=run_sim)


def _allocation(which: argparse._SubParsersAction) -> None:
    pa = which.add_parser(
        "allocation",
        help="every allocator on the three shipped tasks: successes, tracking, downwash loss",
    )
    pa.add_argument("--seeds", type=int, default=6, help="noise seeds 0..N-1 (default 6)")
    pa.add_argument(
        "--preset",
        "--world",  # the old name, kept for a release
        dest="preset",
        default="paper",
        help="disturbance preset: ideal, paper (default: downwash on), moderate, turbulent, "
        "severe (--world: its old name)",
    )
    pa.add_argument(
        "--allocators",
        default=None,
        metavar="A,B",
        help="comma-separated allocators to run (default: all)",
    )
    pa.add_argument("--json", action="store_true", help="print the results as JSON")
    pa.set_defaults(func=run_allocation_bench)


def _campaign(which: argparse._SubParsersAction) -> None:
    pc = which.add_parser(
        "campaign", help="trials per minute of a small campaign on 1 and 2 local Dask workers"
    )
    pc.add_argument("--family", default="lightbulb", help="task family (default lightbulb)")
    pc.add_argument("--trials", type=int, default=20, help="trials per run (default 20)")
    pc.add_argument("--mode", choices=("plan", "fly"), default="fly", help="default fly")
    pc.add_argument("--json", action="store_true", help="print the results as JSON")
    pc.set_defaults(func=run_campaign_bench)


def run_planning(args: argparse.Namespace) -> int:
    """Run the planning benchmark; exit 1 if any problem failed."""
    from uamkit.errors import ParameterError

    names = tuple(n for n in args.problems.split(",") if n)
    for n in names:
        if n not in PROBLEMS:
            raise ParameterError("--problems", n, f"one of {', '.join(PROBLEMS)}")
    if args.repeats < 1:
        raise ParameterError("--repeats", args.repeats, "at least 1")
    try:
        scaling = tuple(int(v) for v in args.scaling.split(",") if v)
    except ValueError:
        raise ParameterError(
            "--scaling", args.scaling, "comma-separated waypoint counts, e.g. 15,30,60"
        ) from None
    if any(n < 3 for n in scaling) or args.waypoints < 3:
        raise ParameterError(
            "--waypoints/--scaling", args.waypoints, "waypoint counts of at least 3"
        )
    if args.safety_distance is not None and not 0.0 <= args.safety_distance <= 0.2:
        raise ParameterError("--safety-distance", args.safety_distance, "metres in [0, 0.2]")
    scaling_repeats = max(1, min(3, args.repeats))
    if args.peer == "trajopt":
        return _run_peer(args, names, scaling, scaling_repeats)
    if args.safety_distance is not None:
        raise ParameterError("--safety-distance", args.safety_distance, "used with --peer only")
    report = run_planning_benchmark(
        args.repeats, args.waypoints, scaling, scaling_repeats, names, _progress
    )
    _show(args, report, format_planning_benchmark)
    return 0 if all(r["success"] for r in report["problems"] + report["scaling"]) else 1


def _run_peer(
    args: argparse.Namespace, names: tuple[str, ...], scaling: tuple[int, ...], repeats: int
) -> int:
    """Our planner and TrajOpt side by side; exit 2 if TrajOpt is not installed, 1 if our
    planner failed a problem (TrajOpt failing is a result, not an error)."""
    from uamkit.peer.trajopt import INSTALL_HINT, trajopt_available

    if not trajopt_available():
        print(f"uamkit: error: {INSTALL_HINT}", file=sys.stderr)
        return 2
    from uamkit.bench.peer import format_peer_benchmark, run_peer_benchmark

    report = run_peer_benchmark(
        args.repeats,
        args.waypoints,
        scaling,
        repeats,
        names,
        _progress,
        safety_distance_m=args.safety_distance,
        collision_evaluator=args.collision_evaluator,
    )
    _show(args, report, format_peer_benchmark)
    return 0 if all(r["ours"]["success"] for r in report["problems"] + report["scaling"]) else 1


def run_task(args: argparse.Namespace) -> int:
    """Run the task benchmark; exit 1 if any scenario's outcome is not the expected one (a
    task that does not plan, an out-of-reach one not answered so)."""
    from uamkit.errors import ParameterError

    if args.repeats < 1:
        raise ParameterError("--repeats", args.repeats, "at least 1")
    paths = args.scenarios or list(DEFAULT)
    report = run_task_benchmark(paths, args.repeats, _progress)
    _show(args, report, format_task_benchmark)
    return 0 if all(r["success"] for r in report["scenarios"]) else 1


def run_sim(args: argparse.Namespace) -> int:
    """Run the simulation benchmark; exit 1 if the task failed."""
    from uamkit.bench.sim import format_sim_benchmark, run_sim_benchmark
    from uamkit.sim.config import SimConfig

    if args.allocator is not None:
        SimConfig(allocator=args.allocator)  # validate
    if args.repeats < 1:
        print(
            f"uamkit bench sim: error: --repeats must be at least 1, got {args.repeats}",
            file=sys.stderr,
        )
        return 2
    report = run_sim_benchmark(args.scenario or "drawer", args.allocator, args.repeats)
    _show(args, report, format_sim_benchmark)
    return 0 if report["success"] else 1


def run_allocation_bench(args: argparse.Namespace) -> int:
    """Run the allocation benchmark; exit 1 if any run failed."""
    from uamkit.bench.allocation import format_allocation_benchmark, run_allocation_benchmark
    from uamkit.errors import ParameterError
    from uamkit.sim.disturbances import PRESETS

    if args.seeds < 1:
        raise ParameterError("--seeds", args.seeds, "at least 1")
    if args.preset not in PRESETS:
        raise ParameterError("--preset", args.preset, f"one of {', '.join(PRESETS)}")
    from uamkit.control.allocation import ALLOCATORS

    names = tuple(ALLOCATORS) if args.allocators is None else tuple(args.allocators.split(","))
    for name in names:
        if name not in ALLOCATORS:
            raise ParameterError("--allocators", name, f"one of {', '.join(ALLOCATORS)}")
    report = run_allocation_benchmark(args.seeds, args.preset, allocators=names, progress=_progress)
    _show(args, report, format_allocation_benchmark)
    runs = [e for tasks in report["allocators"].values() for e in tasks.values()]
    return 0 if all(e["successes"] == e["runs"] for e in runs) else 1


def run_campaign_bench(args: argparse.Namespace) -> int:
    """Run the campaign throughput benchmark."""
    from uamkit.bench.campaign import format_campaign_benchmark, run_campaign_benchmark
    from uamkit.campaign.families import family
    from uamkit.errors import ParameterError

    family(args.family)  # validate
    if args.trials < 2:
        raise ParameterError("--trials", args.trials, "at least 2")
    report = run_campaign_benchmark(args.family, args.trials, args.mode)
    _show(args, report, format_campaign_benchmark)
    return 0
