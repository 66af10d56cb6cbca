"""``uamkit bench meshes``: a cabinet as datasets publish it (meshes, a concave carcass, a thin
bar handle, parts overlapping at rest, no inertias: :mod:`uamkit.bench.dataset_cabinet`)
against the same cabinet built from boxes: how its meshes were decomposed (parts, how far
each stands out of its mesh, against the bound), and the five-step task's planning time on
each (median of runs; the target: the meshes within 2x the boxes)."""

from __future__ import annotations

import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from uamkit.bench.dataset_cabinet import write_task
from uamkit.models import meshes
from uamkit.pipeline import plan_task
from uamkit.scenario import load_scenario

TARGET_RATIO = 2.0  # the mesh model's planning time over the boxes' at most


def run_mesh_benchmark(
    repeats: int = 3, progress: Callable[[str], None] | None = None
) -> dict[str, Any]:
    """Write both cabinets, decompose the meshes, plan the task ``repeats`` times on each."""
    say = progress or (lambda _m: None)
    with tempfile.TemporaryDirectory(prefix="uamkit-bench-meshes-") as tmp:
        rows: dict[str, dict[str, Any]] = {}
        for boxes in (False, True):
            scenario = load_scenario(write_task(Path(tmp), boxes=boxes))
            times, ok = [], True
            for k in range(repeats):
                say(f"{scenario.name}: run {k + 1}/{repeats}")
                t0 = time.perf_counter()
                ok &= plan_task(scenario).success
                times.append(time.perf_counter() - t0)
            rows["boxes" if boxes else "meshes"] = {
                "scenario": scenario.name,
                "planned": ok,
                "median_s": statistics.median(times),
                "min_s": min(times),
                "max_s": max(times),
            }
        parts: list[dict[str, Any]] = [
            {
                "mesh": Path(path).name,
                "parts": len(d.parts),
                "error_m": d.error_m,
                "bound_m": bound,
                "how": d.how,
            }
            for (path, _scale, bound), d in meshes.DECOMPOSED.items()
            if Path(path).is_relative_to(tmp)
        ]
    ratio = rows["meshes"]["median_s"] / rows["boxes"]["median_s"]
    success = (
        all(r["planned"] for r in rows.values())
        and ratio <= TARGET_RATIO
        and all(p["error_m"] <= p["bound_m"] for p in parts)
    )
    return {"repeats": repeats, "models": rows, "meshes": parts, "ratio": ratio, "success": success}


def format_mesh_benchmark(report: dict[str, Any]) -> str:
    """The report as text."""
    lines = ["mesh decomposition (each part stands out of its mesh by at most its error):"]
    for p in report["meshes"]:
        lines.append(
            f"  {p['mesh']:<12} {p['parts']:>3} parts, error {1000 * p['error_m']:.2f} mm "
            f"(bound {1000 * p['bound_m']:.1f} mm; {p['how']})"
        )
    lines.append(f"planning the five-step task (median of {report['repeats']}):")
    for kind, r in report["models"].items():
        lines.append(
            f"  {kind:<7} {r['median_s']:.2f} s ({r['min_s']:.2f}-{r['max_s']:.2f})"
            f"{'' if r['planned'] else '  FAILED'}"
        )
    lines.append(
        f"meshes over boxes: {report['ratio']:.2f}x (target <= {TARGET_RATIO:g}x): "
        + ("met" if report["success"] else "NOT met")
    )
    return "\n".join(lines)


__all__ = ["TARGET_RATIO", "format_mesh_benchmark", "run_mesh_benchmark"]
