"""``uamkit simulate PLAN_DIR --out DIR`` and ``uamkit run SCENARIO --out DIR``."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path
from typing import Any

from uamkit.cli.flags import add_record_flag, add_setting_flags
from uamkit.cli.plan import progress, say_task_planner
from uamkit.errors import ParameterError, ScenarioError
from uamkit.pipeline import (
    SimulatedFlight,
    load_plan_and_scenario,
    plan_task,
    prepare_out,
    simulate_plan,
    write_flight_results,
    write_plan_results,
)
from uamkit.plan import Plan
from uamkit.scenario import Scenario, load_scenario
from uamkit.sim.config import SimConfig
from uamkit.sim.disturbances import (
    PRESET_DESCRIPTIONS,
    PRESETS,
    Faults,
    Interaction,
    RotorFault,
    Wind,
)
from uamkit.tasks.runner import TaskPlan
from uamkit.typed_config import setting_flag

FLAGS = ("allocator", "seed", "delay_s")  # the [sim] settings the command line overrides
# the settings of [sim]'s disturbance tables the command line overrides, by table
WORLD_FLAGS = {
    "wind": (Wind, ("mean_m_s", "turbulence")),
    "interaction": (Interaction, ("enabled",)),
    "faults": (Faults, ("mocap_dropout_rate",)),
}


def _sim_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", type=Path, required=True, help="output folder")
    add_setting_flags(p, SimConfig, FLAGS, "the scenario's [sim], else the paper's")
    p.add_argument(
        "--no-noise", action="store_true", help="no measurement, IMU or communication noise"
    )
    w = p.add_argument_group("the world it is flown in (over the scenario's [sim] tables)")
    w.add_argument(
        "--preset",
        "--world",  # the old name, kept for a release
        dest="preset",
        choices=tuple(PRESETS),
        default=None,
        help="a disturbance preset's noise, delay and disturbances (--world: its old name): "
        # argparse formats help with %: the descriptions' percentages are escaped
        + "; ".join(f"{k}: {v}" for k, v in PRESET_DESCRIPTIONS.items()).replace("%", "%%"),
    )
    for table, (cls, names) in WORLD_FLAGS.items():
        add_setting_flags(w, cls, names, f"the scenario's [sim.{table}]", prefix=f"{table}.")
    add_record_flag(
        w, RotorFault, "--rotor-fault", "rotor_fault", "a rotor fault of [[sim.faults.rotors]]"
    )


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``run`` and ``simulate``."""
    p = sub.add_parser("run", help="plan a scenario and fly it in the closed-loop simulator")
    p.add_argument("scenario", type=Path, help="scenario file, or a shipped scenario's name")
    _sim_args(p)
    p.set_defaults(func=run)
    s = sub.add_parser("simulate", help="fly a saved plan (a folder written by `uamkit plan`)")
    s.add_argument("plan", type=Path, help="plan folder (or its plan.json)")
    _sim_args(s)
    s.set_defaults(func=simulate)


def sim_config(args: argparse.Namespace, scenario: Scenario) -> SimConfig:
    """The scenario's [sim] settings with the command line's over them."""
    kw: dict[str, object] = {
        name: getattr(args, name) for name in FLAGS if getattr(args, name, None) is not None
    }
    if args.no_noise:
        kw |= {k: 0.0 for k in SimConfig.__dataclass_fields__ if "noise" in k}
    try:
        base = _world(args, scenario.sim)
        return dataclasses.replace(base, **kw)  # type: ignore[arg-type]
    except ParameterError as exc:
        flag = {name: setting_flag(SimConfig, name) for name in FLAGS}.get(exc.field, exc.field)
        raise ScenarioError(f"{flag}: got {exc.value!r}, expected {exc.expected}") from None


def _world(args: argparse.Namespace, cfg: SimConfig) -> SimConfig:
    """The world flags over ``cfg``: a preset first, then each disturbance table's flags (a
    named turbulence replaces a W20 of the scenario's), the rotor faults added."""
    given = vars(args)
    if given.get("preset") is not None:
        preset = SimConfig.preset(given["preset"])
        keep = {"physics_hz", "remote_hz", "onboard_hz", "arm_hz", "mocap_hz", "allocator"}
        keep |= {"hold_s", "stop_error_m", "seed", "grasp_compensation"}
        cfg = dataclasses.replace(preset, **{k: getattr(cfg, k) for k in keep})
    tables = {}
    for table, (_cls, names) in WORLD_FLAGS.items():
        kw = {n: given[f"{table}.{n}"] for n in names if given.get(f"{table}.{n}") is not None}
        if table == "wind" and "turbulence" in kw:
            kw["turbulence_w20_m_s"] = 0.0
        tables[table] = dataclasses.replace(getattr(cfg, table), **kw)
    rotors = (*tables["faults"].rotors, *given.get("rotor_fault", ()))
    tables["faults"] = dataclasses.replace(tables["faults"], rotors=rotors)
    return dataclasses.replace(cfg, **tables)


def print_flight(flight: SimulatedFlight) -> None:
    """The flight's metrics and task checks, on standard output."""
    sim = flight.summary
    print(
        f"simulated {sim['duration_s']:.1f} s in {sim['wall_time_s']:.1f} s ({sim['real_time_factor']:.1f}x real time)"
    )
    print(
        f"  position RMSE {1000 * sim['position_rmse_m']:.1f} mm (max {1000 * sim['max_position_error_m']:.1f}),"
        f" attitude RMSE {sim['attitude_rmse_deg']:.2f} deg, arm RMSE {sim['arm_rmse_rad']:.3f} rad,"
        f" rotors saturated {100 * sim['saturation_fraction']:.1f} %"
    )
    print(
        f"  allocation '{sim['allocator']}': thrust lost to downwash"
        f" {100 * sim['interference_loss_mean']:.2f} % on average,"
        f" {100 * sim['interference_loss_max']:.1f} % at most"
    )
    for c in sim["task_checks"]:
        print(
            f"  {'ok ' if c['passed'] else 'FAILED'} {c['name']}: {c['value']:.4f} (tolerance {c['tolerance']:g})"
        )
    if not sim["stable"]:
        limit = flight.config.stop_error_m
        print(
            f"  the flight became unstable (position error above {limit:g} m); stopped",
            file=sys.stderr,
        )


def fly(
    out: Path,
    scenario: Scenario,
    plan: Plan | TaskPlan,
    summary: dict[str, Any],
    config: SimConfig,
) -> int:
    """Fly ``plan``, write its results into ``out``, print the metrics; 0 if the task
    succeeded physically. A task plan just made holds each segment's planning problem, so that
    its flight can replan (``replan_hz``); a saved plan is flown as made."""
    flight = simulate_plan(plan, scenario, config, progress=progress)
    print_flight(flight)
    full, report = write_flight_results(out, flight, summary, scenario)
    print(f"results: {out / 'summary.json'}, {out / 'timeseries.npz'}")
    print(f"report: {report}")
    return 0 if full["success"] else 1


def run(args: argparse.Namespace) -> int:
    """Plan, then simulate."""
    scenario = load_scenario(args.scenario)
    config = sim_config(args, scenario)  # validate before planning
    prepare_out(args.out)
    plan = plan_task(scenario, progress)
    summary_path = write_plan_results(plan, args.out)
    summary = json.loads(summary_path.read_text())
    say_task_planner(plan)
    if not plan.success:
        failed = plan.failed_step
        print(
            f"planning failed at step {failed.index + 1 if failed else '?'}: {failed.error if failed else ''}",
            file=sys.stderr,
        )
        return 1
    if not plan.steps:
        print("every goal holds already: nothing to plan or fly")
        return 0
    print(f"planned {len(plan.steps)} steps in {plan.planning_time_s:.2f} s")
    return fly(args.out, scenario, plan, summary, config)


def simulate(args: argparse.Namespace) -> int:
    """Simulate a saved plan."""
    plan, scenario, summary = load_plan_and_scenario(args.plan)
    config = sim_config(args, scenario)
    prepare_out(args.out)
    return fly(args.out, scenario, plan, summary or {"scenario": scenario.name}, config)
