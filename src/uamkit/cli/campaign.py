"""``uamkit campaign SPEC --out DIR``: run a Monte-Carlo campaign over a task family."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from uamkit.campaign.spec import load_spec
from uamkit.errors import ScenarioError

EXIT_INTERRUPTED = 130


def register(sub: argparse._SubParsersAction) -> None:
    """Add the sub-command to the CLI."""
    p = sub.add_parser(
        "campaign",
        help="run many randomized trials of a task family (or a scenario with [vary]) on Dask",
    )
    p.add_argument("spec", help="campaign spec (TOML), or a family: drawer, cabinet, lightbulb")
    p.add_argument(
        "--out", type=Path, required=True, help="results folder (resumes a campaign there)"
    )
    p.add_argument("--trials", type=int, default=None, help="number of trials (over the spec's)")
    p.add_argument("--mode", choices=("plan", "fly"), default=None, help="plan only, or also fly")
    p.add_argument("--seed", type=int, default=None, help="campaign seed (over the spec's)")
    p.add_argument(
        "--obstacles",
        type=int,
        default=None,
        help="extra boxes in every instance of a family (over the spec's; default 0)",
    )
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        "--workers",
        type=int,
        default=2,
        help="local Dask worker processes on 127.0.0.1, one thread each (0: run in this process)",
    )
    where.add_argument(
        "--scheduler", default=None, metavar="tcp://HOST:PORT", help="an existing Dask scheduler"
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the missing trials; exit 0 when the campaign finished (whatever its success rate)."""
    from uamkit.campaign.run import run_campaign, terminal_progress

    if args.workers < 0:
        raise ScenarioError(f"--workers: expected 0 or more, got {args.workers}")
    if args.trials is not None and args.trials < 1:
        raise ScenarioError(f"--trials: expected 1 or more, got {args.trials}")
    if args.seed is not None and args.seed < 0:
        raise ScenarioError(f"--seed: expected 0 or more, got {args.seed}")
    spec = load_spec(args.spec, args.trials, args.mode, args.seed, args.obstacles)
    update, stop = terminal_progress()
    try:
        result = run_campaign(
            spec, args.out, workers=args.workers, scheduler=args.scheduler, progress=update
        )
    except KeyboardInterrupt:
        stop()
        print(
            f"interrupted; every finished trial is kept in {args.out}: run the same command "
            "again to finish the rest",
            file=sys.stderr,
        )
        return EXIT_INTERRUPTED
    stop()
    s = result.summary
    ok, plan = s["success"], s["planning"]
    print(
        f"campaign '{spec.name}': {s['trials']} trials ({result.ran} run now, {result.wall_s:.0f} s)"
    )
    print(
        f"  success {100 * ok['rate']:.1f} % (95 % CI {100 * ok['ci95'][0]:.1f}-{100 * ok['ci95'][1]:.1f}), "
        f"planning {100 * plan['rate']:.1f} % (95 % CI {100 * plan['ci95'][0]:.1f}-{100 * plan['ci95'][1]:.1f})"
    )
    for name, r in list(s["failures"].items())[:6]:
        print(f"  {r['successes']:4d} x {name}")
    reach = s.get("out_of_reach") or {}
    if reach.get("instances"):
        all_drawn = reach["planning_of_all_drawn"]
        print(
            f"  {reach['instances']} instance(s) out of reach drawn again "
            f"(see out_of_reach/; planning {100 * all_drawn['rate']:.1f} % counting them)"
        )
    print(f"results: {result.out / 'trials.parquet'}, {result.out / 'campaign.json'}")
    print(f"report: {result.out / 'report.html'}")
    return 0
