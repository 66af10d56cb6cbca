"""One trial: draw its instance, plan it, fly it (mode ``fly``), and say what happened as one
flat record (a row of ``trials.parquet``). A trial never raises: whatever goes wrong is
recorded, with a category, as the trial's outcome."""

from __future__ import annotations

import time
import traceback
from typing import Any

from uamkit.campaign.families import Instance
from uamkit.campaign.spec import spec_from_doc
from uamkit.errors import UamkitError
from uamkit.pipeline import plan_task, simulate_plan
from uamkit.scenario import parse_scenario
from uamkit.sim.config import SimConfig

QUIET = {k: 0.0 for k in SimConfig.__dataclass_fields__ if "noise" in k}


def instance_scenario(
    inst: Instance, conditions: dict[str, Any], noise_seed: int
) -> dict[str, Any]:
    """The trial as a plain scenario (what ``failures/trial_NNNN.toml`` holds): the drawn
    instance with its conditions in ``[sim]``, so that ``uamkit run`` flies exactly this trial."""
    raw = dict(inst.raw)
    sim = dict(raw.get("sim", {}))
    sim.update(seed=noise_seed, allocator=conditions["allocator"])
    sim["preset"] = conditions.get("world", "paper")
    if conditions.get("delay_s") is not None:
        sim["delay_s"] = conditions["delay_s"]
    if not conditions["noise"]:
        sim.update(QUIET)
    raw["sim"] = sim
    return raw


def _empty(trial: int) -> dict[str, Any]:
    return {
        "trial": trial,
        "noise_seed": None,
        "redraws": None,
        "success": False,
        "plan_success": False,
        "failed_step": None,
        "failed_step_name": None,
        "plan_failure": None,
        "plan_error": None,
        "flown": False,
        "flight_success": None,
        "flight_failure": None,
        "failing_check": None,
        "position_rmse_m": None,
        "attitude_rmse_deg": None,
        "max_position_error_m": None,
        "min_clearance_m": None,
        "saturation_fraction": None,
        "planning_time_s": None,
        "backtracks": None,
        "flight_wall_s": None,
        "error": None,
    }


def _fly(row: dict[str, Any], scenario: Any, task_plan: Any) -> None:
    t0 = time.perf_counter()
    flight = simulate_plan(task_plan, scenario)
    m = flight.summary
    row.update(
        flown=True,
        flight_success=flight.success,
        position_rmse_m=m["position_rmse_m"],
        attitude_rmse_deg=m["attitude_rmse_deg"],
        max_position_error_m=m["max_position_error_m"],
        min_clearance_m=m["clearance"]["min_m"],
        saturation_fraction=m["saturation_fraction"],
        flight_wall_s=time.perf_counter() - t0,
    )
    if not m["stable"]:
        row["flight_failure"] = "unstable"
    else:
        failed = [c for c in m["task_checks"] if not c["passed"]]
        if failed:
            row.update(
                flight_failure=failed[0]["kind"] or "task check", failing_check=failed[0]["name"]
            )
    row["success"] = flight.success


def run_trial(doc: dict[str, Any], trial: int) -> dict[str, Any]:
    """Trial ``trial`` of the campaign whose spec document is ``doc``: its record."""
    row = _empty(trial)
    try:
        spec = spec_from_doc(doc)
        inst, conditions, noise_seed = spec.instance(trial)
        row.update(noise_seed=noise_seed, redraws=inst.redraws)
        row.update({f"p:{k}": v for k, v in inst.params.items()})
        row.update({f"c:{k}": v for k, v in conditions.items()})
        scenario = parse_scenario(instance_scenario(inst, conditions, noise_seed))
        t0 = time.perf_counter()
        task_plan = plan_task(scenario)
        row["planning_time_s"] = time.perf_counter() - t0
        row["plan_success"] = task_plan.success
        row["backtracks"] = task_plan.backtracks
        failed = task_plan.failed_step
        if failed is not None:
            row.update(
                failed_step=failed.index,
                failed_step_name=failed.name,
                plan_failure=failed.failure,
                plan_error=(failed.error or "")[:2000],
            )
        elif spec.mode == "fly":
            _fly(row, scenario, task_plan)
        else:
            row["success"] = task_plan.success
    except UamkitError as exc:
        row.update(error=str(exc)[:2000], plan_failure=row["plan_failure"] or "invalid instance")
    except Exception as exc:  # a bug: recorded with its traceback, the campaign goes on
        row.update(error=f"{type(exc).__name__}: {exc}\n{traceback.format_exc(limit=8)}"[:4000])
        row["plan_failure"] = row["plan_failure"] or "crash"
    return row


__all__ = ["instance_scenario", "run_trial"]
