"""One trial: draw its instance, plan it, fly it (mode ``fly``), and say what happened as one
flat record (a row of ``trials.parquet``). A trial never raises: whatever goes wrong is
recorded, with a category, as the trial's outcome.

An instance the platform cannot do is not a trial of the planner: where planning fails and the
reach search (:func:`uamkit.planning.reach.goal_reach`) finds no goal state for the failed
step from any of the starts and ways it was tried (none clear of obstacles and within the
attitude limits among many thousands sampled), the instance is drawn again (``[campaign]
redraw_out_of_reach``, on by default), at most :data:`MAX_OUT_OF_REACH` times. The record
counts them (``out_of_reach``) and says why (``out_of_reach_why``); ``out_of_reach/`` in the
campaign's folder holds each as a scenario file. A failure whose goal the search does reach
stays a failure: only a search that finds nothing redraws.

The sequence planner itself answers a step whose goal is out of reach however the steps before
it are done ("out of reach", after a short search: :mod:`uamkit.tasks.reach`); the trial
checks each such answer with the full search (``reach_confirmed``): one the full search
refutes is recorded as ``out of reach, refuted`` (the planner's failure, not the platform's),
and is never drawn again."""

from __future__ import annotations

import time
import traceback
from typing import Any

from uamkit.campaign.families import Instance
from uamkit.campaign.spec import spec_from_doc
from uamkit.errors import UamkitError
from uamkit.pipeline import plan_task, simulate_plan
from uamkit.planning.reach import GoalReach, goal_reach
from uamkit.scenario import parse_scenario
from uamkit.sim.config import SimConfig
from uamkit.tasks.runner import OUT_OF_REACH

QUIET = {k: 0.0 for k in SimConfig.__dataclass_fields__ if "noise" in k}
MAX_OUT_OF_REACH = 5  # instances drawn again for one trial at most


def instance_scenario(
    inst: Instance, conditions: dict[str, Any], noise_seed: int
) -> dict[str, Any]:
    """The trial as a plain scenario (what ``failures/trial_NNNN.toml`` holds): the drawn
    instance with its conditions in ``[sim]``, so that ``uamkit run`` flies exactly this trial."""
    raw = dict(inst.raw)
    sim = dict(raw.get("sim", {}))
    sim.update(seed=noise_seed, allocator=conditions["allocator"])
    sim["preset"] = conditions.get("preset", conditions.get("world", "paper"))  # older records
    if conditions.get("delay_s") is not None:
        sim["delay_s"] = conditions["delay_s"]
    if not conditions["noise"]:
        sim.update(QUIET)
    sim.update({k: v for k, v in conditions.items() if k.startswith("replan_")})
    raw["sim"] = sim
    return raw


def _empty(trial: int) -> dict[str, Any]:
    return {
        "trial": trial,
        "noise_seed": None,
        "redraws": None,
        "ruled_out": None,  # of the redraws, those the family's rules excluded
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
        "replans_used": None,  # replanning in flight's replans spliced in (0: none, or off)
        "out_of_reach": None,
        "out_of_reach_why": None,
        "out_of_reach_s": None,
        "reach_confirmed": None,  # a planner's "out of reach": whether the full search agrees
        "steps": None,  # the task's steps
        # a goal-level task: the task planner's time, the motions', its rounds that learnt
        "task_planning_s": None,
        "motion_planning_s": None,
        "feedback_rounds": None,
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
        replans_used=m["replanning"].get("used", 0),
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


def out_of_reach(task_plan: Any) -> list[GoalReach] | None:
    """Where the failed step's goal is out of reach from every try (each problem it failed
    on, see :attr:`uamkit.tasks.runner.StepResult.problems`): the verdicts; else None (it
    planned, the search reaches a goal state from some try, or it does not apply: a try whose
    goals were made from where the robot was, as a retreat's, is no verdict on the task)."""
    failed = task_plan.failed_step
    if failed is None or not failed.problems:
        return None
    if any(p.goals_from_start for p in failed.problems):  # a retreat: its goal was a choice
        return None
    verdicts = []
    for problem in failed.problems:
        verdict = goal_reach(problem)
        if verdict.reachable is not False:
            return None
        verdicts.append(verdict)
    return verdicts


def _said_out_of_reach(task_plan: Any) -> bool:
    """Whether the sequence planner answered the failed step as out of reach."""
    failed = task_plan.failed_step
    return failed is not None and failed.failure == OUT_OF_REACH


def _why(task_plan: Any, verdicts: list[GoalReach]) -> str:
    failed = task_plan.failed_step
    tries = f", {len(verdicts)} tries" if len(verdicts) > 1 else ""
    return f"step {failed.index + 1} ('{failed.name}'{tries}): {verdicts[0].summary()}"


def run_trial(doc: dict[str, Any], trial: int) -> dict[str, Any]:
    """Trial ``trial`` of the campaign whose spec document is ``doc``: its record."""
    row = _empty(trial)
    try:
        spec = spec_from_doc(doc)
        dropped: list[str] = []
        t_first = time.perf_counter()
        for skip in range(MAX_OUT_OF_REACH + 1):
            inst, conditions, noise_seed = spec.instance(trial, skip)
            row.update(noise_seed=noise_seed, redraws=inst.redraws, ruled_out=inst.ruled_out)
            row.update({f"p:{k}": v for k, v in inst.params.items()})
            row.update({f"c:{k}": v for k, v in conditions.items()})
            scenario = parse_scenario(instance_scenario(inst, conditions, noise_seed))
            t0 = time.perf_counter()
            task_plan = plan_task(scenario)
            row["planning_time_s"] = time.perf_counter() - t0
            verdicts = None
            said_no = _said_out_of_reach(task_plan)
            if said_no or (spec.redraw_out_of_reach and skip < MAX_OUT_OF_REACH):
                verdicts = out_of_reach(task_plan)
            row["reach_confirmed"] = (verdicts is not None) if said_no else None
            if verdicts is None or not spec.redraw_out_of_reach or skip >= MAX_OUT_OF_REACH:
                break
            dropped.append(_why(task_plan, verdicts))
        row.update(out_of_reach=len(dropped), out_of_reach_why=" | ".join(dropped) or None)
        if dropped:  # the instances drawn again: their planning and reach searches
            row["out_of_reach_s"] = t0 - t_first
        row["plan_success"] = task_plan.success
        row["steps"] = len(scenario.task.steps) or len(task_plan.steps)
        if task_plan.rounds:
            row.update(
                task_planning_s=sum(r.task_planning_time_s for r in task_plan.rounds),
                motion_planning_s=sum(r.motion_planning_time_s for r in task_plan.rounds),
                feedback_rounds=sum(1 for r in task_plan.rounds if r.learnt),
            )
        row["backtracks"] = task_plan.backtracks
        failed = task_plan.failed_step
        if failed is not None:
            refuted = row["reach_confirmed"] is False
            row.update(
                failed_step=failed.index,
                failed_step_name=failed.name,
                plan_failure=f"{failed.failure}, refuted" if refuted else failed.failure,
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


__all__ = ["MAX_OUT_OF_REACH", "instance_scenario", "out_of_reach", "run_trial"]
