"""``report.html``: one self-contained page per run (plots and pictures linked beside it)."""

from __future__ import annotations

import html
from pathlib import Path
from typing import Any

from uamkit.io import write_text_atomic

_STYLE = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 1100px; color: #222; }
table { border-collapse: collapse; margin: 1em 0; } td, th { border: 1px solid #ccc; padding: 4px 8px; }
th { background: #f3f3f3; } .ok { color: #197a1f; font-weight: bold; } .bad { color: #b00020; font-weight: bold; }
img { max-width: 100%; border: 1px solid #ddd; margin: 4px 0; } .frames img { width: 32%; }
"""


def _cls(ok: bool) -> str:
    return "ok" if ok else "bad"


def write_report(
    out: Path,
    summary: dict[str, Any],
    scenario_description: str,
    figures: list[Path],
    keyframes: list[Path],
    animation: Path | None,
    step_names: list[str],
    replay: Path | None = None,
) -> Path:
    """Write ``out/report.html`` from the summary and the files beside it."""
    e = html.escape
    parts = [
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
        f"<title>uamkit report: {e(summary.get('scenario', ''))}</title><style>{_STYLE}</style></head><body>",
        f"<h1>{e(summary.get('scenario', ''))}</h1><p>{e(scenario_description)}</p>",
        f"<p>Overall: <span class='{_cls(bool(summary.get('success')))}'>"
        f"{'success' if summary.get('success') else 'failure'}</span></p>",
        *_task_planner_section(summary.get("task_planner")),
        *_plan_section(summary.get("plan", {})),
    ]
    if summary.get("sim") is not None:
        parts += _sim_section(summary["sim"])
    parts += _media_section(figures, keyframes, animation, step_names, replay)
    parts.append(
        "<p>Data: <a href='summary.json'>summary.json</a>, <a href='plan.json'>plan.json</a>, "
        "timeseries.npz</p></body></html>"
    )
    return write_text_atomic(out / "report.html", "\n".join(parts))


def _task_planner_section(tasks: dict[str, Any] | None) -> list[str]:
    """A goal-level task: the task planner's rounds (its sequence, where it failed, what it
    learnt) and the time of each planner."""
    if not tasks:
        return []
    e = html.escape
    rows = []
    for r in tasks.get("rounds", []):
        failed = r.get("failed_step")
        outcome = (
            "planned"
            if failed is None and not r.get("error")
            else f"step {failed + 1} failed"
            if failed is not None
            else e(str(r.get("error")))
        )
        rows.append(
            f"<tr><td>{r['index'] + 1}</td><td>{e(' '.join(r['actions'])) or '-'}</td>"
            f"<td>{len(r['steps'])} ({r['reused_steps']} as before)</td><td>{outcome}</td>"
            f"<td>{e(r.get('learnt') or '')}</td><td>{r['task_planning_time_s']:.2f}</td>"
            f"<td>{r['motion_planning_time_s']:.2f}</td></tr>"
        )
    return [
        "<h2>Task planner</h2>",
        "<p>Sequence found: " + (e(" → ".join(tasks.get("sequence", []))) or "none") + "</p>",
        "<table><tr><th>round</th><th>symbolic plan</th><th>steps</th><th>outcome</th>"
        "<th>learnt</th><th>task planning (s)</th><th>motion planning (s)</th></tr>"
        + "".join(rows)
        + "</table>",
    ]


def _plan_section(plan: dict[str, Any]) -> list[str]:
    """The steps: status, how each came to plan, time, iterations, clearance."""
    e = html.escape
    rows = []
    for s in plan.get("steps", []):
        clear = s.get("min_clearance_m")
        rows.append(
            f"<tr><td>{e(s['name'])}</td><td>{e(s['action'])}</td>"
            f"<td class='{_cls(s['success'])}'>{'ok' if s['success'] else 'failed'}</td>"
            f"<td>{e(s.get('strategy', ''))}</td>"
            f"<td>{s['planning_time_s']:.2f}</td><td>{s['iterations']}</td>"
            f"<td>{'-' if clear is None else f'{1000 * max(clear, 0.0):.1f}'}</td></tr>"
        )
    parts = [
        "<h2>Plan</h2>",
        f"<p>planned in {plan.get('planning_time_s', 0.0):.2f} s</p>",
        "<table><tr><th>step</th><th>action</th><th>status</th><th>planned</th>"
        "<th>planning time (s)</th><th>iterations</th><th>min clearance (mm)</th></tr>"
        + "".join(rows)
        + "</table>",
    ]
    if "failed_step" in plan:
        parts.append(
            f"<p class='bad'>failed at step {plan['failed_step']['index'] + 1}: "
            f"{e(str(plan['failed_step']['error']))}</p>"
        )
    return parts


def _sim_section(sim: dict[str, Any]) -> list[str]:
    """The flight's tracking and its task checks."""
    e = html.escape
    parts = [
        "<h2>Closed-loop simulation</h2>",
        "<table><tr><th>simulated (s)</th><th>real-time factor</th><th>position RMSE (mm)</th>"
        "<th>max position error (mm)</th><th>attitude RMSE (deg)</th><th>arm RMSE (rad)</th>"
        "<th>rotors saturated (%)</th></tr>",
        f"<tr><td>{sim['duration_s']:.1f}</td><td>{sim['real_time_factor']:.1f}</td>"
        f"<td>{1000 * sim['position_rmse_m']:.1f}</td><td>{1000 * sim['max_position_error_m']:.1f}</td>"
        f"<td>{sim['attitude_rmse_deg']:.2f}</td><td>{sim['arm_rmse_rad']:.3f}</td>"
        f"<td>{100 * sim['saturation_fraction']:.1f}</td></tr></table>",
        "<h3>Task checks (measured in the simulator)</h3><table><tr><th>check</th><th>passed</th>"
        "<th>value</th><th>tolerance</th></tr>",
    ]
    for c in sim["task_checks"]:
        parts.append(
            f"<tr><td>{e(c['name'])}</td><td class='{_cls(c['passed'])}'>"
            f"{'yes' if c['passed'] else 'no'}</td><td>{c['value']:.4f}</td><td>{c['tolerance']:g}</td></tr>"
        )
    parts.append("</table>")
    if not sim.get("stable", True):
        parts.append("<p class='bad'>The flight became unstable and was stopped.</p>")
    return parts


def _media_section(
    figures: list[Path],
    keyframes: list[Path],
    animation: Path | None,
    step_names: list[str],
    replay: Path | None,
) -> list[str]:
    """The replay's link, the keyframes, the animation and the plots."""
    e = html.escape
    parts = []
    if replay is not None:
        parts.append(
            f"<h2>3D replay</h2><p><a href='{e(replay.name)}'>Open the interactive 3D replay</a> "
            "(plays offline: the platform, arm and objects as simulated, the planned path in blue).</p>"
        )
    if keyframes:
        parts.append("<h2>Keyframes (end of each step)</h2><div class='frames'>")
        for k, p in enumerate(keyframes):
            name = step_names[k] if k < len(step_names) else p.stem
            parts.append(
                f"<figure style='display:inline-block;width:32%;margin:0'><img src='{e(p.name)}' alt='{e(name)}'>"
                f"<figcaption>{k + 1}. {e(name)}</figcaption></figure>"
            )
        parts.append("</div>")
    if animation is not None:
        parts.append(f"<h2>Animation</h2><img src='{e(animation.name)}' alt='the whole run'>")
    pngs = [p for p in figures if p.suffix == ".png"]
    if pngs:
        parts.append("<h2>Plots</h2>")
        for p in pngs:
            parts.append(
                f"<p><a href='{e(p.with_suffix('.svg').name)}'><img src='{e(p.name)}' alt='{e(p.stem)}'></a></p>"
            )
    return parts
