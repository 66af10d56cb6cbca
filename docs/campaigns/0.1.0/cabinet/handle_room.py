"""Where the platform can hold the cabinet's opened door handle with the table beside it: the
full reach search's verdict (uamkit.planning.reach, 20 000 goal states sampled, 40 polished)
on each grasp of the handle with the door 81 deg open, over the cabinet's height and the gap
between the handle and the table's near edge (the table on the door's swing side, square to
the cabinet). What the cabinet family's rule (uamkit.campaign.families.room_at_the_handle)
stands on. Writes handle_room.json and handle_room.png here; about 4 minutes on 2 cores:

    .venv/bin/python docs/campaigns/0.1.0/cabinet/handle_room.py
"""

import json
from multiprocessing import Pool
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from uamkit.campaign import families as F

HERE = Path(__file__).parent
HEIGHTS = np.round(np.arange(0.30, 0.751, 0.05), 2)  # the stand under the cabinet (m)
GAPS = np.round(np.arange(0.10, 0.601, 0.05), 2)  # handle to the table's near edge (m)
DOOR = -1.41  # rad: 81 deg open, the middle of the family's range


def verdict(hg):
    height, gap = hg
    task = F.table_at_the_handle(height, gap, DOOR)
    found = F.handle_holdable(task)
    return {
        "cabinet_height_m": float(height),
        "gap_m": float(gap),
        "handle_over_table_m": float(height) + 0.25 - 0.70,
        "reachable": all(v.reachable is not False for v in found),
        "verdicts": [v.verdict() for v in found],
        "near": F.table_near_the_handle(task),
    }


def main():
    grid = [(h, g) for h in HEIGHTS for g in GAPS]
    with Pool(2) as pool:
        rows = pool.map(verdict, grid)
    (HERE / "handle_room.json").write_text(json.dumps(rows, indent=1) + "\n")
    ok = np.array([r["reachable"] for r in rows]).reshape(len(HEIGHTS), len(GAPS))
    fig, ax = plt.subplots(figsize=(7, 4.2))
    ax.imshow(
        ok,
        origin="lower",
        cmap="RdYlGn",
        vmin=0,
        vmax=1,
        aspect="auto",
        extent=(GAPS[0] - 0.025, GAPS[-1] + 0.025, HEIGHTS[0] - 0.025, HEIGHTS[-1] + 0.025),
    )
    near = np.array([r["near"] for r in rows]).reshape(ok.shape)
    for i, h in enumerate(HEIGHTS):
        for j, g in enumerate(GAPS):
            ax.text(
                g,
                h,
                "ok" if ok[i, j] else "no",
                ha="center",
                va="center",
                fontsize=7,
                fontweight="bold" if near[i, j] else "normal",
            )
    ax.axhline(F.HANDLE_OVER_TABLE_M + 0.70 - 0.25 - 0.025, color="k", lw=0.8, ls="--")
    ax.axvline(F.HANDLE_ROOM_M - 0.025, color="k", lw=0.8, ls="--")
    ax.set_xlabel("gap from the opened door's handle to the table's edge (m)")
    ax.set_ylabel("stand under the cabinet (m; handle 0.25 m above)")
    ax.set_title(
        "Can the platform hold the handle? Full reach search, door 81 deg open\n"
        "(bold: inside the dashed lines, where the family asks the search)",
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(HERE / "handle_room.png", dpi=110)


if __name__ == "__main__":
    main()
