"""``uamkit bench campaign``: throughput of the same small campaign on 1 and 2 local Dask
workers (trials per minute; the clusters' start-up and the workers' first imports excluded:
each worker is warmed up before the clock starts)."""

from __future__ import annotations

import time
from typing import Any

from uamkit.campaign.run import _distributed, dask_client, warm_up
from uamkit.campaign.spec import load_spec


def run_campaign_benchmark(
    family: str = "lightbulb",
    trials: int = 20,
    mode: str = "fly",
    workers: tuple[int, ...] = (1, 2),
) -> dict[str, Any]:
    """The same ``trials`` of ``family`` on each worker count; trials per minute and speedup."""
    spec = load_spec(family, trials=trials, mode=mode)
    rows: dict[int, dict[str, Any]] = {}
    outcomes: dict[int, list[bool]] = {}
    for k in workers:
        with dask_client(k, None) as client:
            client.run(warm_up)  # imports (and compiled kernels) before the clock starts
            t0 = time.perf_counter()
            done = sorted(_distributed(client, spec, list(range(trials))), key=lambda r: r["trial"])
            wall = time.perf_counter() - t0
        outcomes[k] = [bool(r["success"]) for r in done]
        rows[k] = {"workers": k, "wall_s": wall, "trials_per_min": 60.0 * trials / wall}
    first = workers[0]
    return {
        "benchmark": "campaign",
        "family": family,
        "mode": mode,
        "trials": trials,
        "runs": list(rows.values()),
        "trials_per_min_1_worker": rows[1]["trials_per_min"] if 1 in rows else None,
        "trials_per_min_2_workers": rows[2]["trials_per_min"] if 2 in rows else None,
        "speedup": rows[workers[-1]]["trials_per_min"] / rows[first]["trials_per_min"],
        "same_outcomes": all(outcomes[k] == outcomes[first] for k in workers),
    }


def format_campaign_benchmark(report: dict[str, Any]) -> str:
    """Plain-text lines of :func:`run_campaign_benchmark`."""
    lines = [
        f"campaign throughput: {report['trials']} trials of '{report['family']}' ({report['mode']})"
    ]
    for r in report["runs"]:
        lines.append(
            f"  {r['workers']} worker(s): {r['wall_s']:6.1f} s, {r['trials_per_min']:6.1f} trials/min"
        )
    same = "identical" if report["same_outcomes"] else "DIFFERENT"
    lines.append(
        f"  speedup {report['speedup']:.2f}x; outcomes per trial {same} across worker counts"
    )
    return "\n".join(lines)
