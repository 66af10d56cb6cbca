"""Simulate a plan and write its results: ``timeseries.npz`` and the ``sim`` part of
``summary.json``.

``timeseries.npz`` holds, at the remote-PC rate (100 Hz by default): ``t`` (s); ``reference``
and ``state`` (K x 10: base x, y, z in m, base roll, pitch, yaw in rad (R = Rx Ry Rz), arm joints
1-3 in rad, gripper half-opening in m); ``position_error`` (m) and ``attitude_error`` (rad);
per generator ``thrust_cmd`` (N), ``alpha_cmd``, ``beta_cmd``, ``alpha``, ``beta`` (rad);
``rotor_thrust`` (K x 16, N, after the motor lag and the plant's gains, faults and downwash
losses are applied to the rotor's force) and ``rotor_saturated`` (bool); ``interference_loss``
(K x 4: each generator's share of thrust lost to the others' jets), ``interference_share`` (K:
the share of all thrust lost), ``wind`` (K x 3, m/s, world frame); ``segment`` (index into
``segment_names``); ``joint_names``.
"""

from __future__ import annotations

import io
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from uamkit.io import write_bytes_atomic
from uamkit.models.platform import PlatformModel
from uamkit.models.scene import SceneSpec
from uamkit.plan import Plan
from uamkit.planning.problem import TrajOptProblem
from uamkit.sim.config import SimConfig
from uamkit.sim.loop import Progress, SimResult, Simulator
from uamkit.sim.metrics import measured_clearance, task_checks, tracking_metrics


def fly_plan(
    platform: PlatformModel,
    world: SceneSpec,
    plan: Plan,
    config: SimConfig,
    progress: Progress | None = None,
    problems: Sequence[TrajOptProblem | None] | None = None,
) -> tuple[SimResult, dict[str, Any]]:
    """Fly ``plan`` in ``world``; the result and the ``sim`` entry of ``summary.json``.
    ``problems`` (each segment's planning problem) let it replan in flight where ``config``
    asks for it."""
    t0 = time.perf_counter()
    result = Simulator(platform, world, plan, config, problems=problems).run(progress)
    clearance = measured_clearance(result)
    checks = task_checks(result, world, plan, clearance) if result.stable else []
    metrics = tracking_metrics(result)
    L = result.log
    success = result.stable and bool(checks) and all(c.passed for c in checks)
    summary = {
        "success": success,
        "duration_s": result.duration_s,
        "wall_time_s": time.perf_counter() - t0,
        "real_time_factor": result.real_time_factor,
        **metrics,
        "clearance": clearance.as_dict(),
        "task_checks": [c.as_dict() for c in checks],
        "stable": result.stable,
        "allocator": config.allocator,
        "allocator_us_per_call": result.allocator_us_per_call,
        "interference_loss_mean": float(np.mean(L.interference_share)) if len(L.t) else 0.0,
        "interference_loss_max": float(np.max(L.interference_share)) if len(L.t) else 0.0,
        "config": config.as_dict(),
        "realized": result.realized,
        "replanning": result.replanning,
    }
    return result, summary


def write_timeseries(result: SimResult, path: Path, joint_names: tuple[str, ...]) -> Path:
    """Save the log as ``timeseries.npz`` (atomically)."""
    L = result.log
    buf = io.BytesIO()
    np.savez_compressed(
        buf,
        **{k: getattr(L, k) for k in L.__dataclass_fields__},
        joint_names=np.array(joint_names),
        segment_names=np.array(result.segments),
    )
    return write_bytes_atomic(path, buf.getvalue())
