"""``report.html`` of a campaign: success against every varied parameter, the tracking errors'
histograms, the failure breakdown, and links to every failed trial's scenario file."""

from __future__ import annotations

import html
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from uamkit.campaign.stats import wilson
from uamkit.io import write_text_atomic

if TYPE_CHECKING:
    from uamkit.campaign.spec import CampaignSpec

BINS = 5


def _save(fig: Any, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def _by_parameter(rows: list[dict[str, Any]], out: Path) -> Path | None:
    """Success rate (Wilson 95 % bars) in quantile bins of each varied parameter."""
    names = [k for k in rows[0] if k.startswith("p:") and isinstance(rows[0][k], int | float)]
    if not names:
        return None
    cols = 3
    fig, axes = plt.subplots(
        math.ceil(len(names) / cols),
        cols,
        figsize=(12, 2.6 * math.ceil(len(names) / cols)),
        squeeze=False,
    )
    ok = np.array([bool(r["success"]) for r in rows])
    for ax, name in zip(axes.ravel(), names, strict=False):
        x = np.array([r[name] if r[name] is not None else np.nan for r in rows], dtype=float)
        edges = np.unique(np.nanquantile(x, np.linspace(0, 1, BINS + 1)))
        if len(edges) < 2:
            edges = np.array([np.nanmin(x), np.nanmin(x) + 1e-9])
        idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, len(edges) - 2)
        mids, rates, lo, hi = [], [], [], []
        for b in range(len(edges) - 1):
            sel = idx == b
            n, s = int(sel.sum()), int(ok[sel].sum())
            if not n:
                continue
            a, c = wilson(s, n)
            mids.append(0.5 * (edges[b] + edges[b + 1]))
            rates.append(s / n)
            lo.append(max(0.0, s / n - a))
            hi.append(max(0.0, c - s / n))
        ax.errorbar(mids, rates, yerr=[lo, hi], fmt="o-", capsize=3)
        ax.set_ylim(-0.05, 1.05)
        ax.set_title(name[2:], fontsize=9)
        ax.set_ylabel("success")
    for ax in axes.ravel()[len(names) :]:
        ax.axis("off")
    return _save(fig, out / "success_by_parameter.png")


def _errors(rows: list[dict[str, Any]], out: Path) -> Path | None:
    flown = [r for r in rows if r.get("position_rmse_m") is not None]
    if not flown:
        return None
    fig, axes = plt.subplots(1, 4, figsize=(16, 3))
    for ax, key, scale, label in (
        (axes[0], "position_rmse_m", 1000, "position RMSE (mm)"),
        (axes[1], "attitude_rmse_deg", 1, "attitude RMSE (deg)"),
        (axes[2], "max_position_error_m", 1000, "largest position error (mm)"),
        (axes[3], "min_clearance_m", 1000, "closest approach to the scene (mm)"),
    ):
        v = np.array([r[key] * scale for r in flown if r.get(key) is not None])
        ax.hist(v[np.isfinite(v)], bins=20)
        ax.set_xlabel(label)
        ax.set_ylabel("trials")
    return _save(fig, out / "errors.png")


def _failures(summary: dict[str, Any], out: Path) -> Path | None:
    cats = summary["failures"]
    if not cats:
        return None
    fig, ax = plt.subplots(figsize=(8, 0.5 + 0.4 * len(cats)))
    ax.barh(list(cats), [c["successes"] for c in cats.values()])
    ax.invert_yaxis()
    ax.set_xlabel("failed trials")
    return _save(fig, out / "failures.png")


def _rate(r: dict[str, Any]) -> str:
    if r["rate"] is None:
        return "-"
    lo, hi = r["ci95"]
    return f"{100 * r['rate']:.1f} % ({r['successes']} of {r['trials']}; 95 % CI {100 * lo:.1f}-{100 * hi:.1f} %)"


def _goal_level(goals: dict[str, Any] | None) -> list[str]:
    """A goal-level family: the steps of the sequences found and each planner's time."""
    if not goals:
        return []

    def fmt(v: float | None, unit: str = " s") -> str:
        return "-" if v is None else f"{v:.2f}{unit}"

    steps = ", ".join(f"{k} steps: {v}" for k, v in goals["steps"].items()) or "-"
    share = goals["task_over_motion_median"]
    return [
        "<h2>Task planner</h2><table><tr><th>what</th><th>value</th></tr>",
        f"<tr><td>sequences found (planned trials)</td><td>{html.escape(steps)}</td></tr>",
        f"<tr><td>task planning, median</td><td>{fmt(goals['task_planning_s_median'])}</td></tr>",
        f"<tr><td>motion planning, median</td><td>{fmt(goals['motion_planning_s_median'])}</td></tr>",
        "<tr><td>task over motion planning, median</td><td>"
        + ("-" if share is None else f"{100 * share:.1f} %")
        + "</td></tr>",
        f"<tr><td>rounds that learnt from a motion</td><td>{goals['feedback_rounds']} "
        f"(in {goals['trials_with_feedback']} of {goals['trials']} trials)</td></tr></table>",
    ]


def _redraws(summary: dict[str, Any]) -> str:
    ruled = summary.get("ruled_out")
    by_rules = f", {ruled} of them by the family's rules" if ruled else ""
    return f"{summary['redraws']} instances drawn again (not sensible{by_rules})"


def write_report(
    out: Path, spec: CampaignSpec, rows: list[dict[str, Any]], summary: dict[str, Any]
) -> Path:
    """Write ``out/report.html`` (and its pictures) from the records and the summary."""
    e = html.escape
    figures = [
        f
        for f in (_by_parameter(rows, out), _errors(rows, out), _failures(summary, out))
        if rows and f
    ]
    lines = [
        "<!doctype html><html><head><meta charset='utf-8'>",
        f"<title>uamkit campaign: {e(spec.name)}</title>",
        "<style>body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto}"
        "td,th{border:1px solid #ccc;padding:3px 8px}table{border-collapse:collapse}"
        "img{max-width:100%}</style></head><body>",
        f"<h1>Campaign {e(spec.name)}</h1>",
        f"<p>{summary['trials']} trials, mode <b>{e(spec.mode)}</b>, seed {spec.seed}"
        + (f", family <b>{e(spec.family)}</b>" if spec.family else "")
        + f"; {_redraws(summary)}; "
        + f"{summary.get('planned_after_backtrack', 0)} planned after backtracking.</p>",
        "<table><tr><th>rate</th><th>value</th></tr>",
        f"<tr><td>success</td><td>{_rate(summary['success'])}</td></tr>",
        f"<tr><td>planning</td><td>{_rate(summary['planning'])}</td></tr>",
    ]
    if "flight_given_plan" in summary:
        lines.append(
            f"<tr><td>flight, given a plan</td><td>{_rate(summary['flight_given_plan'])}</td></tr>"
        )
    lines.append("</table>")
    lines += _goal_level(summary.get("goal_level"))
    lines.append("<h2>Failures</h2><table><tr><th>category</th><th>share of trials</th></tr>")
    lines += [
        f"<tr><td>{e(k)}</td><td>{_rate(v)}</td></tr>" for k, v in summary["failures"].items()
    ]
    lines.append(
        "</table><h2>Steps that failed</h2><table><tr><th>step</th><th>share of trials</th></tr>"
    )
    lines += [
        f"<tr><td>{e(k)}</td><td>{_rate(v)}</td></tr>" for k, v in summary["failed_steps"].items()
    ]
    lines.append("</table>")
    lines += [f"<p><img src='{e(f.name)}' alt='{e(f.stem)}'></p>" for f in figures]
    lines.append(
        "<h2>Failed trials</h2><p>Each file is a plain scenario that reproduces the trial.</p><ul>"
    )
    for r in rows:
        if not r["success"]:
            why = r["plan_failure"] or r["flight_failure"] or "error"
            step = (
                f" at step {r['failed_step'] + 1} ({e(str(r['failed_step_name']))})"
                if r["failed_step"] is not None
                else ""
            )
            name = f"failures/trial_{int(r['trial']):04d}.toml"
            lines.append(
                f"<li><a href='{name}'>trial {int(r['trial'])}</a>: {e(str(why))}{step}</li>"
            )
    lines.append("</ul>")
    reach = summary.get("out_of_reach") or {}
    if reach.get("instances"):
        lines.append(
            f"<h2>Instances out of reach, drawn again</h2><p>{reach['instances']} instance(s) for "
            f"{reach['trials']} trial(s): a step failed and the reach search found no goal state "
            "for it (clear of obstacles, within the attitude limits). Counted as failures, the "
            f"planning rate would be {_rate(reach['planning_of_all_drawn'])}. Each file is a "
            "plain scenario of the instance.</p><ul>"
        )
        for r in rows:
            reasons = (r.get("out_of_reach_why") or "").split(" | ")
            for k in range(int(r.get("out_of_reach") or 0)):
                name = f"out_of_reach/trial_{int(r['trial']):04d}_draw_{k}.toml"
                why = reasons[k] if k < len(reasons) else ""
                lines.append(
                    f"<li><a href='{name}'>trial {int(r['trial'])}, instance {k + 1}</a>: {e(why)}</li>"
                )
        lines.append("</ul>")
    lines.append("</body></html>")
    return write_text_atomic(out / "report.html", "\n".join(lines) + "\n")
