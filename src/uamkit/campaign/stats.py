"""Success rates with Wilson score intervals, overall, per failure category and per step."""

from __future__ import annotations

import math
from collections import Counter
from typing import Any

Z95 = 1.959963984540054  # the two-sided 95 % normal quantile


def wilson(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (lower, upper); (0, 1) for n = 0."""
    if n <= 0:
        return 0.0, 1.0
    p = successes / n
    d = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / d
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    # exactly 0 (1) where none (all) succeeded: the bound is the proportion itself there
    lo = 0.0 if successes <= 0 else max(0.0, centre - half)
    hi = 1.0 if successes >= n else min(1.0, centre + half)
    return lo, hi


def rate(successes: int, n: int) -> dict[str, Any]:
    """A rate with its interval, JSON-ready."""
    lo, hi = wilson(successes, n)
    return {
        "successes": successes,
        "trials": n,
        "rate": successes / n if n else None,
        "ci95": [lo, hi],
    }


def summarize(rows: list[dict[str, Any]], mode: str) -> dict[str, Any]:
    """What ``campaign.json`` reports over the trials' records."""
    n = len(rows)
    planned = sum(1 for r in rows if r["plan_success"])
    out: dict[str, Any] = {
        "trials": n,
        "success": rate(sum(1 for r in rows if r["success"]), n),
        "planning": rate(planned, n),
        "redraws": sum(r["redraws"] or 0 for r in rows),
        # of them, excluded by the family's rules (records of earlier versions have none)
        "ruled_out": sum(r.get("ruled_out") or 0 for r in rows),
        # planned only after a step was planned again toward another end state (see
        # uamkit.tasks.runner); records of earlier versions have no such column
        "planned_after_backtrack": sum(
            1 for r in rows if r["plan_success"] and (r.get("backtracks") or 0) > 0
        ),
    }
    # instances drawn again because a failed step's goal was out of reach (uamkit.campaign.trial)
    dropped = sum(r.get("out_of_reach") or 0 for r in rows)
    out["out_of_reach"] = {
        "instances": dropped,
        "trials": sum(1 for r in rows if (r.get("out_of_reach") or 0) > 0),
        # the planning rate had they been kept, as failures: every instance drawn
        "planning_of_all_drawn": rate(planned, n + dropped),
    }
    if mode == "fly":
        flown = [r for r in rows if r["flown"]]
        out["flight_given_plan"] = rate(sum(1 for r in flown if r["flight_success"]), len(flown))
    failures = Counter(
        (r["plan_failure"] and f"plan: {r['plan_failure']}")
        or (r["flight_failure"] and f"flight: {r['flight_failure']}")
        or ("error" if r["error"] else None)
        for r in rows
        if not r["success"]
    )
    out["failures"] = {k: rate(v, n) for k, v in sorted(failures.items(), key=lambda kv: -kv[1])}
    steps = Counter(r["failed_step_name"] for r in rows if r["failed_step_name"])
    out["failed_steps"] = {k: rate(v, n) for k, v in sorted(steps.items(), key=lambda kv: -kv[1])}
    reached: Counter[int] = Counter()
    # a planned trial got past every step of its task (records before ``steps`` was kept:
    # as many as any trial failed at)
    known = 1 + max((r["failed_step"] for r in rows if r["failed_step"] is not None), default=-1)
    for r in rows:  # how many trials got past each step
        n_steps: int = r.get("steps") or known
        last = r["failed_step"] if r["failed_step"] is not None else n_steps
        for k in range(last):
            reached[k] += 1
    out["per_step_planning"] = {
        str(k): rate(reached[k], reached[k] + sum(1 for r in rows if r["failed_step"] == k))
        for k in sorted(
            set(reached) | {r["failed_step"] for r in rows if r["failed_step"] is not None}
        )
    }
    metrics = [r["position_rmse_m"] for r in rows if r.get("position_rmse_m") is not None]
    if metrics:
        s = sorted(metrics)
        out["position_rmse_m"] = {"median": s[len(s) // 2], "max": s[-1]}
    goals = goal_level(rows)
    if goals is not None:
        out["goal_level"] = goals
    return out


def _median(values: list[float]) -> float:
    s = sorted(values)
    m = len(s) // 2
    return s[m] if len(s) % 2 else 0.5 * (s[m - 1] + s[m])


def goal_level(rows: list[dict[str, Any]]) -> dict[str, Any] | None:
    """A goal-level family's task planner (None for trials given step by step): the steps
    of the sequences found, the time of each planner (medians over the trials that
    planned), the share of the task planner's, and the rounds that learnt from a motion."""
    done = [r for r in rows if r.get("task_planning_s") is not None]
    if not done:
        return None
    planned = [r for r in done if r["plan_success"]]
    share = [
        r["task_planning_s"] / r["motion_planning_s"] for r in planned if r["motion_planning_s"]
    ]
    steps = Counter(r["steps"] for r in planned)
    return {
        "trials": len(done),
        "steps": {str(k): v for k, v in sorted(steps.items())},
        "task_planning_s_median": _median([r["task_planning_s"] for r in planned])
        if planned
        else None,
        "motion_planning_s_median": _median([r["motion_planning_s"] for r in planned])
        if planned
        else None,
        "task_over_motion_median": _median(share) if share else None,
        "feedback_rounds": sum(r["feedback_rounds"] or 0 for r in done),
        "trials_with_feedback": sum(1 for r in done if (r["feedback_rounds"] or 0) > 0),
    }
