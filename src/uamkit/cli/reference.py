"""The settings reference of the documentation (``docs/reference/settings.md``), generated from
the settings' one definition (:func:`uamkit.typed_config.setting`)::

    make reference      # or: python -m uamkit.cli.reference docs/reference/settings.md

A test fails where the file in the tree is not what this writes.
"""

from __future__ import annotations

import sys
from pathlib import Path

from uamkit.io import write_bytes_atomic
from uamkit.planning.problem import PlannerOptions
from uamkit.sim.config import SimConfig
from uamkit.typed_config import settings_markdown


def settings_reference() -> str:
    """The whole page."""
    return "\n".join(
        [
            "# Settings",
            "",
            "Every setting below is defined once, in the code (its type, default, unit, valid",
            "values and what it is); the scenario parser, the command line and this page are",
            "made from that definition (`make reference` writes this page; do not edit it).",
            "",
            "## `[planner]` (`uamkit.PlannerOptions`)",
            "",
            "A scenario's `[planner]` table sets these for every step; a step's own",
            "`planner = { ... }` sets them for that step. A limit given as 0 is off.",
            "",
            settings_markdown(PlannerOptions),
            "## `[sim]` (`uamkit.SimConfig`)",
            "",
            "A scenario's `[sim]` table sets these over its `preset` (default `paper`); the",
            "command line's `--allocator`, `--seed` and `--delay` over both. The disturbance",
            "tables `[sim.interaction]`, `[sim.mismatch]`, `[sim.wind]` and `[sim.faults]` are",
            "described in the README's section on the world.",
            "",
            settings_markdown(SimConfig),
        ]
    )


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    text = settings_reference()
    if args:
        print(f"wrote {write_bytes_atomic(Path(args[0]), text.encode())}")
    else:
        print(text, end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
