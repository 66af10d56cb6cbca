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
    p.add_argument(
        "--object",
        type=Path,
        metavar="URDF",
        help="an object model instead: how its meshes were found and decomposed, what was "
        "filled in, what its sidecar declares",
    )
    p.add_argument(
        "--out",
        type=Path,
        metavar="DIR",
        help="with --object: write collision_parts.png (its convex parts over its visual shapes)",
    )
    p.set_defaults(func=run)


def run_object(args: argparse.Namespace) -> int:
    """``--object``: the object's summary, and its picture with ``--out``."""
    from uamkit.errors import ModelError
    from uamkit.viz.objects import format_object_summary, object_summary, plot_collision_parts

    if not args.object.is_file():
        raise ModelError(f"--object {args.object}: URDF file not found")
    tree, summary = object_summary(args.object)
    print(json.dumps(summary, indent=2) if args.json else format_object_summary(summary))
    if args.out is not None:
        if args.out.exists() and not args.out.is_dir():
            raise ParameterError("--out", str(args.out), "a folder")
        picture = plot_collision_parts(tree, args.out / "collision_parts.png")
        if not args.json:
            print(f"wrote {picture}")
    return 0


def run(args: argparse.Namespace) -> int:
    """Print the summary and write the requested model files."""
    if args.object is not None:
        return run_object(args)
    if args.out is not None:
        raise ParameterError("--out", str(args.out), "given with --object only")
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
