"""Where on the shelf the cabinet family's points plan, are out of reach, or fail: from the
campaign's trials (``trials.parquet``, `uamkit campaign` with the family
``cabinet_points``), the point's depth and width on the shelf against the door's opening."""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pyarrow.parquet as pq

HERE = Path(__file__).parent
FRONT_X = 0.20  # the carcass's front (the door's hinge line) in its frame
rows = pq.read_table(HERE / "trials.parquet").to_pylist()
kinds = {
    "planned": ("tab:green", "o"),
    "out of reach (confirmed)": ("tab:gray", "x"),
    "planner's failure": ("tab:red", "s"),
}


def kind(r):
    if r["plan_success"]:
        return "planned"
    if r["plan_failure"] == "out of reach":
        return "out of reach (confirmed)"
    return "planner's failure"


fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
for name, (color, marker) in kinds.items():
    sel = [r for r in rows if kind(r) == name]
    y = np.array([r["p:shelf_y_m"] for r in sel])
    x = FRONT_X - np.array([r["p:shelf_x_m"] for r in sel])  # depth from the front
    door = np.degrees(-np.array([r["p:door_angle_rad"] for r in sel]))
    label = f"{name} ({len(sel)})"
    axes[0].scatter(y, x, c=color, marker=marker, s=22, label=label)
    axes[1].scatter(y, door, c=color, marker=marker, s=22, label=label)
axes[0].set_xlabel("across the shelf, y in the carcass (m; + toward the hinge)")
axes[0].set_ylabel("depth into the shelf from its front (m)")
axes[1].set_xlabel("across the shelf, y in the carcass (m; + toward the hinge)")
axes[1].set_ylabel("door open (deg)")
axes[0].legend(fontsize=8, loc="upper left")
fig.suptitle(
    "cabinet_points, 200 instances, planning (uamkit 0.1.0, 2-core x86-64): "
    "where the toy's point plans",
    fontsize=10,
)
fig.tight_layout()
fig.savefig(HERE / "shelf.png", dpi=110)
