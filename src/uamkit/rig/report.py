"""What a real-time flight reports: its clock, its watchdog's events and its tracking (the
simulator's metrics, :func:`uamkit.sim.metrics.tracking_errors`), and the simulator's plots of
the rows it logged while flying the plan.

A flight's rows (:meth:`uamkit.rig.fly.RigFlight`): ``t`` (plan time, s), ``ref`` and ``state``
(K x n planning joints, the virtual base first, the gripper last; the body's attitude as
intrinsic x-y-z angles), ``cmd`` (K x 12: the generators' thrusts, alpha, beta), ``seg`` (the
segment index) and ``attitude_error`` (the angle of R_ref^T R, rad).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from uamkit.sim.metrics import tracking_errors

# watchdog events that end a flight as planned
ENDS = ("plan done", "motors cut")


def flight_metrics(
    rows: dict[str, np.ndarray],
    timing: Sequence[tuple[float, float]],
    skipped: int,
    events: list[dict[str, Any]],
    dt: float,
) -> dict[str, Any]:
    """``success`` (the plan completed, nothing tripped, landed) and the ``flight`` entry of
    ``summary.json``: the clock per tick (``timing``: how late each tick started and how long
    it worked, s; ``skipped`` ticks that could not start by their deadline), the watchdog's
    ``events`` and the tracking over the rows logged while flying the plan."""
    late = np.array([t[0] for t in timing])
    completed = any(e["event"] == "plan done" for e in events)
    tripped = [e for e in events if e["event"] not in ENDS]
    flight: dict[str, Any] = {
        "completed_plan": completed,
        "landed": any(e["detail"] == "landed" for e in events),
        "watchdog_events": events,
        "ticks": len(late),
        "deadline_miss_share": float((np.sum(late > dt) + skipped) / max(len(late) + skipped, 1)),
        "ticks_skipped": skipped,
        "jitter_ms": float(1000 * np.std(late)) if len(late) else 0.0,
        "max_late_ms": float(1000 * np.max(late)) if len(late) else 0.0,
        "work_ms_mean": float(1000 * np.mean([t[1] for t in timing])) if len(timing) else 0.0,
    }
    if len(rows["t"]):
        flight |= tracking_errors(
            _position_error(rows), rows["attitude_error"], rows["ref"], rows["state"]
        )
    success = completed and not tripped and flight["landed"]
    return {"success": success, "flight": flight}


def _position_error(rows: dict[str, np.ndarray]) -> np.ndarray:
    return np.linalg.norm(rows["ref"][:, :3] - rows["state"][:, :3], axis=1)


def plot_flight(rows: dict[str, np.ndarray], out: Path, title: str) -> None:
    """The simulator's plots (:func:`uamkit.viz.plots.plot_run`) of a flight's rows, the
    commanded gimbal angles standing in for the measured ones."""
    from uamkit.viz.plots import plot_run

    cmd = rows["cmd"]
    ts = {
        "t": rows["t"],
        "reference": rows["ref"],
        "state": rows["state"],
        "position_error": _position_error(rows),
        "attitude_error": rows["attitude_error"],
        "thrust_cmd": cmd[:, 0:4],
        "alpha_cmd": cmd[:, 4:8],
        "beta_cmd": cmd[:, 8:12],
        "alpha": cmd[:, 4:8],
        "beta": cmd[:, 8:12],
        "segment": rows["seg"],
    }
    plot_run(ts, out, title=title)


class FlightRows:
    """The rows a flight logs while it flies the plan (the module's docstring says what
    each is), one a tick."""

    KEYS = ("t", "ref", "state", "cmd", "seg", "attitude_error")

    def __init__(self) -> None:
        self.rows: dict[str, list[Any]] = {k: [] for k in self.KEYS}

    def add(self, t: float, refs: Any, commands: Any, state: np.ndarray, attitude_error: float):
        """The tick at plan time ``t`` that followed row ``commands.row`` of ``refs``."""
        k, cmd = commands.row, commands.allocation.command
        r = self.rows
        r["t"].append(t)
        r["ref"].append(refs.q[k])
        r["state"].append(state)
        r["cmd"].append(np.r_[cmd.thrust, cmd.alpha, cmd.beta])
        r["seg"].append(int(refs.segment[k]))
        r["attitude_error"].append(attitude_error)

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: np.array(v) for k, v in self.rows.items()}
