"""Golden plans: the shipped tasks' plans and one flight's summary per task, stored in
``tests/golden/`` and compared field by field, so that a change to the planner, the controllers
or the simulator that alters what the shipped tasks do fails a test.

When a change is meant to alter them, regenerate the files and commit them with the change:

    make golden          # or: .venv/bin/python tests/golden.py --write

The fingerprints leave out what depends on the machine (planning and wall times, real time
factors, the allocator's microseconds per call, the scenario file's absolute path); everything
else is kept: every waypoint and time stamp, the gripper events, the attachments, the objects'
final poses, the segment statistics, the flight's tracking, clearance and task checks.
"""

from __future__ import annotations

import argparse
import gzip
import json
import math
import os
import sys
from pathlib import Path
from typing import Any

GOLDEN_DIR = Path(__file__).parent / "golden"
TASKS = ("drawer", "cabinet", "lightbulb")
DIGITS = 10  # significant digits kept of each number
# numbers agree when within this of each other (relative, or absolute: metres, radians,
# seconds, newtons): the same code on two CPUs differs in the last bits of its linear algebra
# (numpy's and the solvers' kernels are chosen by the CPU's vector extensions: AVX-512 or
# not), and the planner's iterations and the closed loop carry that to about 1e-6 m and rad
# in the waypoints and the final state (measured between two such CPUs); a change meant or
# not moves them by far more
RTOL, ATOL = 1e-5, 1e-5
# keys whose values depend on the machine, not the results: times on the wall clock, and the
# scenario file's absolute path (the checkout's place)
MACHINE_KEYS = frozenset(
    {
        "planning_time_s",
        "wall_time_s",
        "real_time_factor",
        "allocator_us_per_call",
        "scenario_file",
    }
)


def _round(x: float) -> float:
    if x == 0 or not math.isfinite(x):
        return x
    return float(f"{x:.{DIGITS - 1}e}")


def fingerprint(doc: Any) -> Any:
    """``doc`` (a JSON-like tree) without the machine-dependent keys, its numbers rounded."""
    if isinstance(doc, dict):
        return {k: fingerprint(v) for k, v in doc.items() if k not in MACHINE_KEYS}
    if isinstance(doc, list | tuple):
        return [fingerprint(v) for v in doc]
    if isinstance(doc, bool) or doc is None or isinstance(doc, str):
        return doc
    if isinstance(doc, int):
        return doc
    if isinstance(doc, float):
        return _round(doc)
    if hasattr(doc, "tolist"):  # numpy scalars and arrays
        return fingerprint(doc.tolist())
    raise TypeError(f"cannot fingerprint {type(doc).__name__}")


def differences(expected: Any, actual: Any, where: str = "") -> list[str]:
    """Where ``actual`` differs from ``expected`` (numbers within RTOL / ATOL agree)."""
    here = where or "<root>"
    if isinstance(expected, dict) and isinstance(actual, dict):
        out = [f"{where}.{k}: missing" for k in expected if k not in actual]
        out += [f"{where}.{k}: not in the golden file" for k in actual if k not in expected]
        for k in expected.keys() & actual.keys():
            out += differences(expected[k], actual[k], f"{where}.{k}")
        return out
    if isinstance(expected, list) and isinstance(actual, list):
        if len(expected) != len(actual):
            return [f"{here}: length {len(actual)}, golden {len(expected)}"]
        out = []
        for i, (e, a) in enumerate(zip(expected, actual, strict=True)):
            out += differences(e, a, f"{where}[{i}]")
        return out
    numbers = (int, float)
    if (
        isinstance(expected, numbers)
        and isinstance(actual, numbers)
        and not isinstance(expected, bool)
        and not isinstance(actual, bool)
    ):
        if math.isnan(expected) and math.isnan(actual):
            return []
        if math.isclose(expected, actual, rel_tol=RTOL, abs_tol=ATOL):
            return []
        return [f"{here}: {actual!r}, golden {expected!r}"]
    return [] if expected == actual else [f"{here}: {actual!r}, golden {expected!r}"]


def plan_fingerprint(plan: Any) -> Any:
    """A plan's golden form: its JSON document (the plan contract), fingerprinted."""
    from uamkit.plan.io import plan_to_dict

    return fingerprint(plan_to_dict(plan))


def golden_document(plan: Any, flight_summary: dict[str, Any], result: Any) -> dict[str, Any]:
    """What is stored for one task: its plan, the ``sim`` entry of one flight's summary and
    the world's state (MuJoCo qpos) where that flight ended."""
    return {
        "plan": plan_fingerprint(plan),
        "flight": fingerprint(flight_summary),
        "final_qpos": fingerprint(result.final_qpos),
    }


def path_of(task: str) -> Path:
    return GOLDEN_DIR / f"{task}.json.gz"


def read(task: str) -> dict[str, Any]:
    with gzip.open(path_of(task), "rt", encoding="utf-8") as f:
        return json.load(f)


def write(task: str, doc: dict[str, Any]) -> Path:
    GOLDEN_DIR.mkdir(parents=True, exist_ok=True)
    path = path_of(task)
    tmp = path.with_suffix(".tmp")
    # mtime 0: the same document gives the same bytes
    with open(tmp, "wb") as raw, gzip.GzipFile(fileobj=raw, mode="wb", mtime=0) as f:
        f.write(json.dumps(doc, indent=0, sort_keys=True).encode())
    os.replace(tmp, path)
    return path


def plan_and_fly(task: str) -> tuple[Any, Any, dict[str, Any]]:
    """Plan the shipped task and fly it with its scenario's simulation settings: the task plan,
    the simulator's result and the ``sim`` entry of ``summary.json``."""
    from uamkit.pipeline import plan_task
    from uamkit.scenario import load_scenario, scenario_path
    from uamkit.sim.run import fly_plan
    from uamkit.tasks.runner import robot_platform

    scenario = load_scenario(scenario_path(task))
    planned = plan_task(scenario)
    if not planned.plan.success:
        raise SystemExit(f"{task}: the shipped task did not plan; nothing written")
    result, summary = fly_plan(
        robot_platform(scenario.task), scenario.world, planned.plan, scenario.sim
    )
    return planned, result, summary


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--write", action="store_true", help="regenerate the golden files")
    parser.add_argument("tasks", nargs="*", help=f"some of {', '.join(TASKS)} (default: all)")
    args = parser.parse_args(argv)
    unknown = sorted(set(args.tasks) - set(TASKS))
    if unknown:
        parser.error(f"unknown task {', '.join(unknown)}; the shipped ones: {', '.join(TASKS)}")
    failed = 0
    for task in args.tasks or TASKS:
        planned, result, summary = plan_and_fly(task)
        doc = golden_document(planned.plan, summary, result)
        if args.write:
            print(f"{task}: wrote {write(task, doc)}")
            continue
        diff = differences(read(task), doc)
        failed += bool(diff)
        print(f"{task}: " + ("as golden" if not diff else f"{len(diff)} differences"))
        for line in diff[:20]:
            print(f"  {line}")
    return 1 if failed else 0


if __name__ == "__main__":
    os.environ.setdefault("MUJOCO_GL", "egl")
    sys.exit(main())
