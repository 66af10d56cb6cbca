"""``uamkit plan SCENARIO --out DIR``: plan every step of a scenario, write the plan."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from uamkit.pipeline import plan_task, prepare_out, write_plan_results
from uamkit.scenario import load_scenario
from uamkit.tasks.runner import TaskPlan

EXIT_FAILED = 1


def progress(msg: str) -> None:
    """Progress lines on a terminal; quiet otherwise."""
    if sys.stderr.isatty():
        print(msg, file=sys.stderr, flush=True)


def say_task_planner(plan: TaskPlan) -> None:
    """A goal-level task: each round of the task planner, in a line."""
    for r in plan.rounds:
        outcome = (
            f"step {r.failed_step + 1} failed; learnt: {r.learnt or 'nothing'}"
            if r.failed_step is not None
            else (r.error or "planned")
        )
        print(
            f"task plan {r.index + 1}: {len(r.steps)} steps ({r.reused_steps} as before), "
            f"{r.task_planning_time_s:.2f} s task planning, {r.motion_planning_time_s:.2f} s "
            f"motion planning: {outcome}"
        )


def register(sub: argparse._SubParsersAction) -> None:
    """Add the sub-command to the CLI."""
    p = sub.add_parser("plan", help="plan a scenario (TOML) step by step")
    p.add_argument(
        "scenario", type=Path, help="scenario file, or a shipped scenario's name (e.g. drawer)"
    )
    p.add_argument(
        "--out", type=Path, required=True, help="output folder (plan.json, summary.json)"
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Plan; exit 0 only if every step was planned and verified."""
    scenario = load_scenario(args.scenario)
    prepare_out(args.out)  # refuse a bad --out before planning
    plan = plan_task(scenario, progress)
    summary = write_plan_results(plan, args.out)
    say_task_planner(plan)
    for s in plan.steps:
        mark = "ok " if s.success else "FAILED"
        clear = f"{s.min_clearance_m * 1000:6.1f} mm" if s.segments else "      -"
        print(
            f"{mark:>6} step {s.index + 1}: {s.name:<48} {s.planning_time_s:6.2f} s  clearance {clear}"
        )
    if plan.success:
        print(
            f"planned '{scenario.name}' in {plan.planning_time_s:.2f} s: {args.out / 'plan.json'}, {summary}"
        )
        return 0
    failed = plan.failed_step
    print(
        f"planning '{scenario.name}' failed at step {failed.index + 1 if failed else '?'}"
        f" ({failed.name if failed else ''}): {failed.error if failed else ''}",
        file=sys.stderr,
    )
    print(f"summary (success: false): {summary}", file=sys.stderr)
    return EXIT_FAILED
