"""``uamkit demo``: the headline run of ``make demo``.

Writes the generated platform models, plans the paper's drawer task (Sec. VII), flies it in the
closed-loop simulator, and says where the results are.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from uamkit.cli.plan import progress
from uamkit.cli.simulate import fly
from uamkit.dynamics.summary import model_summary
from uamkit.io import write_json_atomic, write_text_atomic
from uamkit.models.mjcf import platform_mjcf
from uamkit.models.platform import default_platform
from uamkit.pipeline import plan_task, prepare_out, write_plan_results
from uamkit.scenario import load_scenario


def register(sub: argparse._SubParsersAction) -> None:
    """Add the sub-command to the CLI."""
    p = sub.add_parser(
        "demo", help="run the headline demo (the drawer task) and say where the results are"
    )
    p.add_argument("--out", type=Path, default=Path("results/demo"), help="output folder")
    p.add_argument(
        "--scenario",
        type=Path,
        default=None,
        help="scenario file or shipped name to run (default: drawer)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Write the model files, plan the scenario, print where everything is."""
    out: Path = prepare_out(args.out)
    scenario = load_scenario(args.scenario or "drawer")
    platform = default_platform()
    summary = model_summary(platform)
    print(
        f"platform '{summary['name']}': {summary['total_mass_kg']:.2f} kg, {summary['motor_count']} motors, "
        f"thrust-to-weight {summary['thrust_to_weight']:.2f}"
    )
    write_text_atomic(out / "model" / "uam.urdf", platform.urdf)
    write_text_atomic(out / "model" / "uam.xml", platform_mjcf(platform.params))
    write_json_atomic(out / "model" / "model.json", summary)
    print(f"planning '{scenario.name}': {scenario.description}")
    plan = plan_task(scenario, progress)
    write_plan_results(plan, out)
    for s in plan.steps:
        status = "ok" if s.success else "FAILED"
        print(
            f"  {status:>6}  {s.index + 1}. {s.name:<48} {s.planning_time_s:5.2f} s, "
            f"clearance {1000 * max(s.min_clearance_m, 0.0):5.1f} mm"
        )
    where = out.resolve()
    if not plan.success:
        print(f"the plan failed; see {where / 'summary.json'}", file=sys.stderr)
        return 1
    print(
        f"\nplanned all {len(plan.steps)} steps in {plan.planning_time_s:.2f} s; flying it in the simulator"
    )
    summary = json.loads((out / "summary.json").read_text())
    code = fly(out, scenario, plan.plan, summary, scenario.sim)
    print(f"\nresults in {where}:")
    print("  plan.json        every step's waypoints, timing and attachments")
    print("  summary.json     planning (per step) and simulation metrics, task checks")
    print("  timeseries.npz   reference, state, generator commands and rotor thrusts over time")
    print("  *.png, *.svg     plots; keyframe_NN.png, run.gif: pictures; replay.html: 3D replay")
    print("  model/           the generated URDF (Pinocchio) and MJCF (MuJoCo) of the platform")
    print(f"\nreport: {where / 'report.html'}")
    return code
