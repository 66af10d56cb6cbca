"""``uamkit`` entry point. Each sub-command lives in its own module under ``uamkit.cli``."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # offscreen rendering on the CPU; before mujoco loads

import argparse
import sys
import traceback
from collections.abc import Sequence
from pathlib import Path

from uamkit import __version__
from uamkit.errors import UamkitError

EXIT_USAGE = 2
EXIT_FAILURE = 1
EXIT_INTERNAL = 3


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every sub-command registered."""
    from uamkit.cli import bench, campaign, demo, model, plan, rig, simulate

    parser = argparse.ArgumentParser(
        prog="uamkit",
        description="Plan, control and simulate sequential manipulation with an over-actuated UAM.",
    )
    parser.add_argument("--version", action="version", version=f"uamkit {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for module in (model, plan, simulate, campaign, rig, bench, demo):
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit code (0 success, 1 failure, 2 bad input, 3 internal
    error: a bug, reported in one line; ``UAMKIT_DEBUG=1`` shows its traceback)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except UamkitError as exc:
        print(f"uamkit {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE if not getattr(exc, "is_failure", False) else EXIT_FAILURE
    except Exception as exc:  # a bug, not the input: one line, the traceback on request
        if os.environ.get("UAMKIT_DEBUG"):
            raise
        where = traceback.extract_tb(exc.__traceback__)[-1]
        print(
            f"uamkit {args.command}: internal error: {type(exc).__name__}: {exc} "
            f"(at {Path(where.filename).name}:{where.lineno}; set UAMKIT_DEBUG=1 for the "
            "traceback, and please report it)",
            file=sys.stderr,
        )
        return EXIT_INTERNAL


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
