"""The application's pipeline: plan a scenario, fly a plan, write the results.

The CLI, the demo, the benchmarks and user scripts all go through these functions::

    import uamkit
    scenario = uamkit.load_scenario("drawer")          # a shipped name or a file path
    task_plan = uamkit.plan_task(scenario)               # every step planned and verified
    flight = uamkit.simulate_plan(task_plan, scenario)   # flown in the closed loop
    print(flight.success, flight.summary["position_rmse_m"])

Results folders hold ``plan.json`` (the plan contract), ``summary.json`` (planning per step and,
after a flight, the ``sim`` metrics and task checks), ``timeseries.npz`` and the pictures.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from uamkit.errors import UamkitError, renamed
from uamkit.io import write_json_atomic, write_text_atomic
from uamkit.models.platform import PlatformModel, default_platform
from uamkit.models.scene import SceneSpec
from uamkit.plan import Plan, read_plan, write_plan_json
from uamkit.scenario import Scenario, load_scenario
from uamkit.sim.config import SimConfig
from uamkit.tasks.runner import TaskPlan, robot_platform
from uamkit.tasks.runner import plan_steps as _plan_steps
from uamkit.tasks.steps import TaskSpec

if TYPE_CHECKING:  # the simulator (MuJoCo, compiled kernels) loads only to fly
    from uamkit.sim.loop import SimResult

Progress = Callable[[str], None]


class OutputError(UamkitError):
    """A results folder cannot be used (a file is in the way, or it cannot be written)."""


def prepare_out(out: str | Path) -> Path:
    """The results folder, created if missing; refuses a path that is a file or unwritable."""
    p = Path(out)
    if p.exists() and not p.is_dir():
        raise OutputError(f"--out {p}: is a file, not a folder; name a folder for the results")
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"--out {p}: cannot create the folder ({exc.strerror})") from None
    probe = p / ".uamkit-write-test"
    try:
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise OutputError(f"--out {p}: cannot write there ({exc.strerror})") from None
    return p


def plan_task(task: Scenario | TaskSpec | str | Path, progress: Progress | None = None) -> TaskPlan:
    """Plan every step of a scenario (an object, a file path or a shipped name) or a task.
    A failed step stops the task; the result says which and why (it is not raised)."""
    if isinstance(task, str | Path):
        task = load_scenario(task)
    spec = task.task if isinstance(task, Scenario) else task
    if spec.goals is not None:  # the steps found by the task planner
        from uamkit.tasks.task_planner import plan_goals

        return plan_goals(spec, progress)
    return _plan_steps(spec, progress)


def summary_document(plan: Plan) -> dict[str, Any]:
    """The planning part of ``summary.json``."""

    def step(s: Any) -> dict[str, Any]:
        out: dict[str, Any] = {
            "name": s.name,
            "action": s.action,
            "success": s.success,
            "planning_time_s": s.planning_time_s,
            "iterations": s.iterations,
            "min_clearance_m": s.min_clearance_m if s.segments else None,
            "max_constraint_violation": s.max_violation,
            "segments": len(s.segments),
        }
        if s.strategy:
            out["strategy"] = s.strategy  # how it came to plan: as given, or the cure
            out["rounds"] = [seg.stats.round for seg in s.segments]  # the planner's, per motion
        if s.error:
            out["error"] = s.error
        return out

    doc: dict[str, Any] = {
        "scenario": plan.scenario,
        "success": plan.success,
        "plan": {
            "success": plan.success,
            "planning_time_s": plan.planning_time_s,
            "steps": [step(s) for s in plan.steps],
        },
    }
    failed = plan.failed_step
    if failed is not None:
        doc["plan"]["failed_step"] = {
            "index": failed.index,
            "name": failed.name,
            "error": failed.error,
            "category": failed.failure,
        }
    elif not plan.success:
        doc["plan"]["failed_step"] = {
            "index": len(plan.steps),
            "name": None,
            "error": "not all steps planned",
        }
    return doc


def task_planner_document(plan: TaskPlan) -> dict[str, Any] | None:
    """The ``task_planner`` part of ``summary.json`` (a goal-level task): the sequence found,
    each round (its symbolic plan, its steps, where it failed and what was learnt) and the
    time of each planner; None for a task given step by step."""
    if not plan.rounds:
        return None
    rounds = [r.to_dict() for r in plan.rounds]
    return {
        "sequence": [s.name for s in plan.steps] if plan.success else [],
        "rounds": rounds,
        "feedback_rounds": sum(1 for r in plan.rounds if r.learnt),
        "task_planning_time_s": sum(r.task_planning_time_s for r in plan.rounds),
        "motion_planning_time_s": sum(r.motion_planning_time_s for r in plan.rounds),
    }


def write_plan_results(plan: Plan | TaskPlan, out: str | Path) -> Path:
    """Write ``plan.json`` (on success only; a stale one is removed) and ``summary.json``;
    for a goal-level task also the task planner's last PDDL problem (``task.pddl``, with
    its domain ``domain.pddl``)."""
    p = plan.plan if isinstance(plan, TaskPlan) else plan
    folder = prepare_out(out)
    if p.success:
        write_plan_json(p, folder / "plan.json")
    else:
        (folder / "plan.json").unlink(missing_ok=True)
    doc = summary_document(p)
    tasks = task_planner_document(plan) if isinstance(plan, TaskPlan) else None
    if tasks is not None and isinstance(plan, TaskPlan):
        doc["task_planner"] = tasks
        from uamkit.tasks.symbolic import DOMAIN

        write_text_atomic(folder / "domain.pddl", DOMAIN)
        write_text_atomic(folder / "task.pddl", plan.rounds[-1].problem)
    return write_json_atomic(folder / "summary.json", doc)


@dataclass(frozen=True, eq=False)
class SimulatedFlight:
    """A plan flown in the closed-loop simulator (``Flight`` before 0.2)."""

    plan: Plan
    result: SimResult
    summary: dict[str, Any]  # the ``sim`` entry of summary.json
    config: SimConfig

    @property
    def success(self) -> bool:
        """Stable, and every task check passed."""
        return bool(self.summary["success"])


def simulate_plan(
    plan: Plan | TaskPlan,
    scenario: Scenario | SceneSpec,
    config: SimConfig | None = None,
    *,
    platform: PlatformModel | None = None,
    progress: Progress | None = None,
) -> SimulatedFlight:
    """Fly ``plan`` in the world of ``scenario`` (or a world description). ``config``: the
    closed loop's settings (default: the scenario's ``[sim]``, else the paper's)."""
    p = plan.plan if isinstance(plan, TaskPlan) else plan
    if not p.success:
        raise UamkitError(f"the plan of '{p.scenario}' did not succeed; it cannot be flown")
    if not p.steps:
        raise UamkitError(
            f"the plan of '{p.scenario}' has no steps (every goal held): nothing to fly"
        )
    if isinstance(scenario, Scenario):
        world, cfg = scenario.world, config or scenario.sim
        platform = platform or robot_platform(scenario.task)
    else:
        world, cfg = scenario, config or SimConfig()
        platform = platform or (plan.platform if isinstance(plan, TaskPlan) else default_platform())
    from uamkit.sim.run import fly_plan

    problems = planning_problems(plan) if isinstance(plan, TaskPlan) else None
    result, summary = fly_plan(platform, world, p, cfg, progress, problems)
    return SimulatedFlight(p, result, summary, cfg)


def planning_problems(task_plan: TaskPlan) -> tuple[Any, ...]:
    """Each segment's planning problem, in the plan's order (what replanning in flight
    re-solves)."""
    return tuple(seg.problem for step in task_plan.steps for seg in step.segments)


def load_plan_and_scenario(path: str | Path) -> tuple[Plan, Scenario, dict[str, Any]]:
    """A saved plan (a folder or its plan.json), the scenario it names, and the folder's
    ``summary.json`` (or a minimal one)."""
    plan = read_plan(path)
    if not plan.scenario_file:
        raise UamkitError(f"{path}: the plan does not name its scenario file")
    scenario = load_scenario(plan.scenario_file)
    p = Path(path)
    summary_file = (p if p.is_dir() else p.parent) / "summary.json"
    try:
        summary = json.loads(summary_file.read_text()) if summary_file.is_file() else {}
    except (OSError, json.JSONDecodeError):
        summary = {}
    return plan, scenario, summary if isinstance(summary, dict) else {}


def write_flight_results(
    out: str | Path, flight: SimulatedFlight, summary: dict[str, Any], scenario: Scenario
) -> tuple[dict[str, Any], Path]:
    """Write ``timeseries.npz``, ``summary.json`` (``summary`` with the ``sim`` entry) and the
    pictures and report; returns the full summary and the report's path."""
    from uamkit.sim.run import write_timeseries

    folder = prepare_out(out)
    write_timeseries(flight.result, folder / "timeseries.npz", flight.plan.robot_joints)
    full = {
        **summary,
        "scenario": summary.get("scenario", flight.plan.scenario),
        "success": bool(summary.get("success", True)) and flight.success,
        "sim": flight.summary,
    }
    write_json_atomic(folder / "summary.json", full)
    report = write_visuals(folder, scenario, full, flight.result)
    return full, report


def write_visuals(
    out: Path, scenario: Scenario, summary: dict[str, Any], result: SimResult
) -> Path:
    """Plots, keyframes, the animation, the 3D replay and ``report.html``; the report's path."""
    from uamkit.viz.plots import load_timeseries, plot_run
    from uamkit.viz.render import render_animation, render_keyframes
    from uamkit.viz.replay import write_replay
    from uamkit.viz.report import write_report

    ts = load_timeseries(out / "timeseries.npz")
    figures = plot_run(ts, out, scenario.name)
    replay = write_replay(result, ts["reference"][:, :3], out / "replay.html")
    try:
        keyframes = render_keyframes(result, out)
        animation = render_animation(result, out / "run.gif", every=2) if result.frames else None
    except Exception as exc:  # no OpenGL here: the run's numbers still stand
        print(
            f"  no pictures: offscreen rendering failed ({exc}); set MUJOCO_GL=egl or osmesa",
            file=sys.stderr,
        )
        keyframes, animation = [], None
    return write_report(
        out,
        summary,
        scenario.description,
        figures,
        keyframes,
        animation,
        list(result.segments),
        replay,
    )


__all__ = [
    "OutputError",
    "SimulatedFlight",
    "load_plan_and_scenario",
    "plan_task",
    "prepare_out",
    "simulate_plan",
    "summary_document",
    "write_flight_results",
    "write_plan_results",
]


def __getattr__(name: str) -> Any:
    if name == "Flight":  # the name before 0.2
        return renamed(f"{__name__}.Flight", f"{__name__}.SimulatedFlight", SimulatedFlight)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
