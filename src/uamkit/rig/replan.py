"""Replanning beside the rig's loop: a worker process that solves the replans the loop asks
for, so that no replan runs inside a tick of the 100 Hz loop.

The loop keeps the policy (:class:`uamkit.sim.replanning.Replanner`: when to replan, the
margin, the splice and its timing, what is late) and hands each replan to a
:class:`RemoteSolver`, which sends it over a pipe to a process of its own (started with
``spawn``, at a lower priority than the loop) and answers the loop's polls without waiting.
The worker needs each segment's planning problem, which a saved plan does not hold: it plans
the plan's scenario again (planning is deterministic) and checks that what it planned is the
plan being flown, waypoint for waypoint, before it says it is ready; where it is not, or the
scenario does not plan, the pre-flight check says so and the platform is not armed.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import time
from collections.abc import Iterator, Sequence
from multiprocessing.connection import Connection
from typing import Any

import numpy as np

from uamkit.plan import Plan
from uamkit.rig.config import RigError
from uamkit.sim.replanning import LocalSolver, RestAnswer, RestJob, solve_rest

READY_TIMEOUT_S = 180.0  # the worker plans the scenario again before it is ready
WAYPOINT_TOLERANCE = 1e-4  # the plan planned again agrees with the one flown (m, rad)
WORKER_NICE = 19  # the worker's priority below the loop's
WARM_UP_FROM = 5  # the warm-up replan starts at this waypoint of the first segment that replans


def _waypoints(plan: Plan) -> list[np.ndarray]:
    return [np.asarray(seg.waypoints, dtype=float) for step in plan.steps for seg in step.segments]


def plans_alike(flown: Sequence[np.ndarray], again: Sequence[np.ndarray]) -> str | None:
    """Where the plan planned again differs from the one flown (a sentence), else None."""
    if len(flown) != len(again):
        return f"{len(again)} segments planned again, {len(flown)} flown"
    for k, (a, b) in enumerate(zip(flown, again, strict=True)):
        if a.shape != b.shape:
            return f"segment {k}: {len(b)} waypoints planned again, {len(a)} flown"
        gap = float(np.max(np.abs(a - b))) if a.size else 0.0
        if gap > WAYPOINT_TOLERANCE:
            return f"segment {k}: waypoints {gap:.2g} apart (more than {WAYPOINT_TOLERANCE:g})"
    return None


def _prepare(scenario_file: str, flown: list[np.ndarray]) -> tuple[list, str]:
    """The segments' planning problems, by planning ``scenario_file`` again, and an error
    sentence ("" where ready)."""
    from uamkit.pipeline import plan_task, planning_problems
    from uamkit.scenario import load_scenario

    task_plan = plan_task(load_scenario(scenario_file))
    if not task_plan.success:
        return [], f"the scenario '{scenario_file}' no longer plans"
    differs = plans_alike(flown, _waypoints(task_plan.plan))
    if differs is not None:
        return [], (
            f"the scenario '{scenario_file}' now plans otherwise than the plan flown ({differs});"
            " plan it again, or fly with replan_hz = 0"
        )
    problems = list(planning_problems(task_plan))
    _warm_up(problems, flown)
    return problems, ""


def _warm_up(problems: list, flown: list[np.ndarray]) -> None:
    """One replan solved before the worker says it is ready, so that what runs once (imports,
    compiled kernels, the solver's first set-up) is not paid in flight."""
    for k, (problem, W) in enumerate(zip(problems, flown, strict=True)):
        if problem is not None and len(W) > WARM_UP_FROM + 1:
            safety = float(problem.options.safety_distance_m)
            job = RestJob(
                0, k, W[WARM_UP_FROM], W, float(WARM_UP_FROM), len(W) - WARM_UP_FROM, safety
            )
            solve_rest(problem, job)
            return


def _worker(conn: Connection, scenario_file: str, flown: list[np.ndarray], n_robot: int) -> None:
    """The worker process: plan again, say ready (or why not), then answer jobs until told to
    stop (None) or the pipe closes."""
    with contextlib.suppress(OSError):
        os.nice(WORKER_NICE)
    try:
        problems, error = _prepare(scenario_file, flown)
    except Exception as exc:
        problems, error = [], f"{type(exc).__name__}: {exc}"
    if error:
        conn.send(("error", error))
        return
    local = LocalSolver(problems, n_robot)  # what the simulator solves with, here on a pipe
    conn.send(("ready", local.replannable, local.safety_m))
    while True:
        try:
            job = conn.recv()
        except (EOFError, OSError):
            return
        if job is None:
            return
        try:
            local.submit(job)
            answer = local.poll()
        except Exception as exc:
            answer = RestAnswer(job.id, None, 0, 0.0, f"the replanner failed: {exc}"[:200])
        conn.send(answer)


# the linear algebra libraries' threads, one each in the worker: their spinning threads would
# take the cores the loop (and on the twin's machine, the plant) run on
THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


@contextlib.contextmanager
def _single_threaded() -> Iterator[None]:
    """The environment a process started within inherits: one thread per linear-algebra
    library (this process's own are as they were once it returns)."""
    before = {k: os.environ.get(k) for k in THREAD_VARIABLES}
    os.environ.update(dict.fromkeys(THREAD_VARIABLES, "1"))
    try:
        yield
    finally:
        for k, v in before.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


class RemoteSolver:
    """A :class:`~uamkit.sim.replanning.RestSolver` in a worker process of its own (see the
    module). Started at once (the worker plans while the links connect); :meth:`ready` waits
    for it; :meth:`close` stops it."""

    def __init__(self, plan: Plan):
        if not plan.scenario_file:
            raise RigError("replanning needs the plan's scenario file; the plan names none")
        ctx = multiprocessing.get_context("spawn")
        self.conn, child = ctx.Pipe()
        n_robot = len(plan.robot_joints)
        args = (child, str(plan.scenario_file), _waypoints(plan), n_robot)
        self.process = ctx.Process(target=_worker, args=args, daemon=True, name="uamkit-replan")
        with _single_threaded():
            self.process.start()
        child.close()
        self.replannable: list[bool] = []
        self.safety_m: list[float] = []
        self.current: int | None = None
        self.out: set[int] = set()  # the jobs sent and not yet answered
        self.t_ready: float | None = None

    def ready(self, timeout_s: float = READY_TIMEOUT_S) -> str | None:
        """Wait for the worker: None once ready, else why it is not (an error or the time)."""
        t0 = time.monotonic()
        try:
            if not self.conn.poll(timeout_s):
                return f"the replanner was not ready after {timeout_s:.0f} s"
            message: Any = self.conn.recv()
        except (EOFError, OSError):
            return (
                "the replanner's process ended before it was ready (it is started with "
                "'spawn': a script that flies needs its code under `if __name__ == '__main__':`)"
            )
        if message[0] == "error":
            return str(message[1])
        _, self.replannable, self.safety_m = message
        self.t_ready = time.monotonic() - t0
        return None

    def submit(self, job: RestJob) -> None:
        self.current = job.id
        self.out.add(job.id)
        self.conn.send(job)

    def poll(self) -> RestAnswer | None:
        """The answer to the last job submitted, if it has come (older ones are dropped)."""
        found = None
        try:
            while self.conn.poll():
                answer = self.conn.recv()
                if not isinstance(answer, RestAnswer):
                    continue
                self.out.discard(answer.id)
                if answer.id == self.current:
                    self.current, found = None, answer
        except (EOFError, OSError):
            self.out.clear()  # the worker is gone: nothing will come
        return found

    def busy(self) -> bool:
        """Whether the worker is still solving a job (the replanner asks only while it awaits
        none; an answer read here is of a job it gave up as late, and is dropped)."""
        if self.out:
            self.poll()  # asked with no job awaited: an answer now is one given up as late
        return bool(self.out)

    def close(self) -> None:
        """Stop the worker (told first, then ended)."""
        with contextlib.suppress(OSError, ValueError):
            self.conn.send(None)
        self.process.join(timeout=2.0)
        if self.process.is_alive():
            self.process.terminate()
            self.process.join(timeout=2.0)
        self.conn.close()


__all__ = ["READY_TIMEOUT_S", "RemoteSolver", "plans_alike"]
