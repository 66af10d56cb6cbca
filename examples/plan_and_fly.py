"""Plan a shipped task and fly it in the closed-loop simulator, through the public API.

    python examples/plan_and_fly.py [SCENARIO] [OUT_DIR]

SCENARIO is a shipped scenario's name (drawer, cabinet, lightbulb) or a scenario file; the
results (plan.json, summary.json, timeseries.npz) go to OUT_DIR (default results/example).
"""

from __future__ import annotations

import sys
from pathlib import Path

import uamkit


def main(scenario_name: str = "drawer", out: Path = Path("results/example")) -> int:
    scenario = uamkit.load_scenario(scenario_name)
    task_plan = uamkit.plan_task(scenario)
    if not task_plan.success:
        print(f"planning failed: {task_plan.failed_step.error}", file=sys.stderr)
        return 1
    uamkit.write_plan_results(task_plan, out)
    plan = task_plan.plan  # the typed plan contract the simulator flies
    print(f"planned {len(plan.steps)} steps, {sum(1 for _ in plan.segments())} segments")
    for step in plan.steps:
        events = [f"{e.action} {e.object}" for s in step.segments for e in s.events]
        print(f"  {step.name}: {len(step.segments)} segment(s) {events}")
    config = uamkit.SimConfig(seed=1)  # the paper's rates, delay and noise, another noise seed
    flight = uamkit.simulate_plan(plan, scenario, config)
    m = flight.summary
    print(
        f"flown: success {flight.success}, position RMSE {1000 * m['position_rmse_m']:.1f} mm, "
        f"attitude RMSE {m['attitude_rmse_deg']:.2f} deg"
    )
    for check in m["task_checks"]:
        print(f"  {'ok' if check['passed'] else 'FAILED'} {check['name']}: {check['value']:.4f}")
    return 0 if flight.success else 1


if __name__ == "__main__":
    args = sys.argv[1:]
    sys.exit(main(*(args[:1] or ["drawer"]), *[Path(a) for a in args[1:2]]))
