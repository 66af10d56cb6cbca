"""``uamkit`` entry point. Each sub-command lives in its own module under ``uamkit.cli``."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # offscreen rendering on the CPU; before mujoco loads

import argparse
import sys
from collections.abc import Sequence

from uamkit import __version__
from uamkit.errors import UamkitError

EXIT_USAGE = 2
EXIT_FAILURE = 1


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every sub-command registered."""
    from uamkit.cli import bench, campaign, demo, model, plan, simulate

    parser = argparse.ArgumentParser(
        prog="uamkit",
        description="Plan, control and simulate sequential manipulation with an over-actuated UAM.",
    )
    parser.add_argument("--version", action="version", version=f"uamkit {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for module in (model, plan, simulate, campaign, bench, demo):
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit code (0 success, 1 failure, 2 bad input)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except UamkitError as exc:
        print(f"uamkit {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE if not getattr(exc, "is_failure", False) else EXIT_FAILURE


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
