"""A task built in code instead of a scenario file: a drawer cabinet placed at a yaw of 90
degrees, opened 0.2 m and closed again. Plans it and writes plan.json.

    python examples/task_in_code.py [OUT_DIR]
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import uamkit
from uamkit.assets import asset_path
from uamkit.models.urdf import load_urdf
from uamkit.spatial import se3
from uamkit.tasks.steps import ArticulateStep, GraspStep, ReleaseStep


def build_task() -> uamkit.TaskSpec:
    cabinet = uamkit.SceneObject(
        "cabinet",
        load_urdf(asset_path("objects", "drawer_cabinet", "model.urdf")),
        se3((0.0, 1.3, 0.6), (0.0, 0.0, math.pi / 2)),
        {"drawer_joint": 0.0},
    )
    options = uamkit.PlannerOptions(max_tilt_rad=0.8)  # every step plans near upright
    steps = (
        GraspStep(0, "grasp the handle", "cabinet", "handle_grasp", planner=options),
        ArticulateStep(1, "open the drawer", "cabinet", "drawer_joint", 0.2, planner=options),
        ArticulateStep(2, "close the drawer", "cabinet", "drawer_joint", 0.0, planner=options),
        ReleaseStep(3, "let go", planner=options),
    )
    start = {"base_x": 0.0, "base_y": 0.0, "base_z": 1.0}
    return uamkit.TaskSpec("drawer_in_code", (cabinet,), (), steps, start)


def main(out: Path = Path("results/task_in_code")) -> int:
    task_plan = uamkit.plan_task(build_task())
    for step in task_plan.steps:
        status = "ok" if step.success else f"FAILED: {step.error}"
        print(f"{step.index + 1}. {step.name}: {status}")
    uamkit.write_plan_results(task_plan, out)
    final = task_plan.plan.objects_final["cabinet"].joints["drawer_joint"]
    print(f"drawer ends at {final:.3f} m; results in {out}")
    return 0 if task_plan.success else 1


if __name__ == "__main__":
    sys.exit(main(*[Path(a) for a in sys.argv[1:2]]))
