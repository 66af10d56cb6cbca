"""``uamkit model``: summary of the platform model; export of its URDF and MJCF."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from uamkit.dynamics.summary import format_summary, model_summary
from uamkit.errors import ParameterError
from uamkit.io import write_text_atomic
from uamkit.models.mjcf import platform_mjcf
from uamkit.models.params import load_params
from uamkit.models.platform import build_platform


def _arm(text: str) -> list[float]:
    try:
        return [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"'{text}' is not a comma-separated list of numbers"
        ) from None


def register(sub: argparse._SubParsersAction) -> None:
    """Add the sub-command to the CLI."""
    p = sub.add_parser("model", help="summarise the platform model; export URDF / MJCF")
    p.add_argument(
        "--params", type=Path, help="platform parameter file (TOML); default: the paper's UAM"
    )
    p.add_argument(
        "--arm",
        type=_arm,
        metavar="Q1,Q2,Q3,G",
        help="arm configuration q_M (rad, rad, rad, m half-opening) for CoM and inertia",
    )
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--export-urdf", type=Path, metavar="PATH", help="write the generated URDF")
    p.add_argument(
        "--export-mjcf", type=Path, metavar="PATH", help="write the generated MuJoCo MJCF"
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Print the summary and write the requested model files."""
    platform = build_platform(load_params(args.params) if args.params else None)
    summary = model_summary(platform, args.arm)
    for path in (args.export_urdf, args.export_mjcf):
        if path is not None and path.is_dir():
            raise ParameterError("export path", str(path), "a file path, not a directory")
    if args.export_urdf:
        write_text_atomic(args.export_urdf, platform.urdf)
    if args.export_mjcf:
        write_text_atomic(args.export_mjcf, platform_mjcf(platform.params))
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(format_summary(summary))
        for label, path in (("URDF", args.export_urdf), ("MJCF", args.export_mjcf)):
            if path:
                print(f"wrote {label}: {path}")
    return 0
