"""``uamkit demo``: the headline run of ``make demo``.

At this stage: the platform model summary and the generated model files.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from uamkit.io import write_json_atomic, write_text_atomic
from uamkit.models.mjcf import platform_mjcf
from uamkit.models.platform import default_platform
from uamkit.models.summary import format_summary, model_summary


def register(sub: argparse._SubParsersAction) -> None:
    """Add the sub-command to the CLI."""
    p = sub.add_parser("demo", help="run the headline demo and say where the results are")
    p.add_argument("--out", type=Path, default=Path("results/demo"), help="output folder")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Write the model files and summary into ``args.out``."""
    out: Path = args.out
    platform = default_platform()
    summary = model_summary(platform)
    print(format_summary(summary))
    write_text_atomic(out / "uam.urdf", platform.urdf)
    write_text_atomic(out / "uam.xml", platform_mjcf(platform.params))
    write_json_atomic(out / "model.json", summary)
    print(f"\nresults in {out.resolve()}: uam.urdf (Pinocchio), uam.xml (MuJoCo), model.json")
    return 0
