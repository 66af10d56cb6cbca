"""Plan and fly each of the paper's tasks and make the documentation's gallery from the flights.

    python examples/gallery.py [DOCS_DIR] [TASK ...]     # make gallery (DOCS_DIR: docs)

For each task (default: drawer, cabinet, lightbulb) it plans the shipped scenario, flies it in
the closed-loop simulator with the scenario's own settings (the paper's rates, noise and
delay), and writes into ``DOCS_DIR/gallery/TASK/``: ``keyframes.png`` (the world at the end of
each step, in a grid, each labelled with its step), ``dof.png`` and ``errors.png`` (the
flight's plots) and ``replay.html`` (the interactive 3D replay); then ``DOCS_DIR/gallery.md``,
the page that shows them, with each task's figures and the version and hardware that made them.
"""

from __future__ import annotations

import json
import shutil
import sys
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

import uamkit
from uamkit.io import provenance_line

TASKS = ("drawer", "cabinet", "lightbulb")
COPIED = ("dof.png", "errors.png", "replay.html")


def keyframe_grid(frames: list[Path], labels: list[str], out: Path, columns: int = 3) -> Path:
    """The keyframes in a grid of ``columns``, each with its label, saved at ``out`` (PNG)."""
    rows = -(-len(frames) // columns)
    fig, axes = plt.subplots(rows, columns, figsize=(3.2 * columns, 2.55 * rows), squeeze=False)
    for ax in axes.flat:
        ax.axis("off")
    for ax, frame, label in zip(axes.flat, frames, labels, strict=False):
        ax.imshow(plt.imread(frame))
        ax.set_title(label, fontsize=8)
    fig.tight_layout(pad=0.3)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out


def fly_task(name: str, work: Path, gallery: Path) -> dict[str, object]:
    """Plan and fly one task; its pictures into ``gallery/NAME``; its figures."""
    scenario = uamkit.load_scenario(name)
    task_plan = uamkit.plan_task(scenario)
    if not task_plan.success:
        raise SystemExit(f"{name}: planning failed: {task_plan.failed_step.error}")
    run = work / name
    uamkit.write_plan_results(task_plan, run)
    summary = json.loads((run / "summary.json").read_text())
    flight = uamkit.simulate_plan(task_plan.plan, scenario, scenario.sim)
    uamkit.write_flight_results(run, flight, summary, scenario)
    target = gallery / name
    target.mkdir(parents=True, exist_ok=True)
    labels = [f"{k + 1}. {step.name}" for k, step in enumerate(task_plan.plan.steps)]
    frames = sorted(run.glob("keyframe_*.png"))
    keyframe_grid(frames, labels[: len(frames)], target / "keyframes.png")
    for file in COPIED:
        shutil.copy(run / file, target / file)
    m = flight.summary
    return {
        "name": name,
        "description": scenario.description,
        "steps": len(task_plan.plan.steps),
        "planning_s": task_plan.planning_time_s,
        "success": flight.success,
        "position_rmse_mm": 1000 * m["position_rmse_m"],
        "attitude_rmse_deg": m["attitude_rmse_deg"],
        "duration_s": m["duration_s"],
    }


def gallery_page(tasks: list[dict[str, object]]) -> str:
    """The gallery page for the flown ``tasks``."""
    out = [
        "# Gallery",
        "",
        "The paper's three tasks (Secs. VI-VII), each planned from its shipped scenario and flown in",
        "the closed-loop simulator with the paper's rates, noise and delay in the default world.",
        f"Made by `make gallery` (`examples/gallery.py`) with {provenance_line()}; a replay",
        "opens in the browser (drag to turn, the bar below to play).",
        "",
    ]
    for t in tasks:
        name = t["name"]
        out += [
            f"## {name}",
            "",
            f"{t['description']}",
            "",
            f"{t['steps']} steps planned in {t['planning_s']:.1f} s, "
            f"{t['duration_s']:.0f} s of flight; flown: "
            f"{'success' if t['success'] else 'FAILED'}, position RMSE "
            f"{t['position_rmse_mm']:.1f} mm, attitude RMSE {t['attitude_rmse_deg']:.2f} deg. "
            f"[3D replay](gallery/{name}/replay.html){{target=_blank}}",
            "",
            f"![{name}: the world at the end of each step](gallery/{name}/keyframes.png)",
            "",
            f"![{name}: the degrees of freedom, planned and flown](gallery/{name}/dof.png)",
            "",
        ]
    return "\n".join(out)


def main(docs: Path = Path("docs"), tasks: tuple[str, ...] = TASKS) -> int:
    gallery = docs / "gallery"
    with tempfile.TemporaryDirectory() as tmp:
        flown = []
        for name in tasks:
            print(f"{name}: planning and flying", flush=True)
            flown.append(fly_task(name, Path(tmp), gallery))
    page = docs / "gallery.md"
    page.write_text(gallery_page(flown) + "\n")
    print(f"wrote {page} and {gallery}/")
    return 0 if all(t["success"] for t in flown) else 1


if __name__ == "__main__":
    args = sys.argv[1:]
    sys.exit(main(Path(args[0]) if args else Path("docs"), tuple(args[1:]) or TASKS))
