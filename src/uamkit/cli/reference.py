"""The settings reference of the documentation (``docs/reference/settings.md``), generated from
the settings' one definition (:func:`uamkit.typed_config.setting`)::

    make reference      # or: python -m uamkit.cli.reference docs/reference/settings.md

A test fails where the file in the tree is not what this writes.
"""

from __future__ import annotations

import sys
from pathlib import Path

from uamkit.campaign.spec import CampaignSettings
from uamkit.io import write_bytes_atomic
from uamkit.planning.problem import PlannerOptions
from uamkit.rig.config import MocapConfig, RadioConfig, RigConfig, SafetyConfig, ServoConfig
from uamkit.sim.config import SimConfig
from uamkit.sim.disturbances import Faults, Interaction, Mismatch, Wind
from uamkit.tasks.goals import TaskPlannerOptions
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
            "## `[task_planner]` (`uamkit.tasks.goals.TaskPlannerOptions`)",
            "",
            "A goal-level scenario's (one with `[[goals]]` instead of `[[steps]]`) task planner.",
            "",
            settings_markdown(TaskPlannerOptions),
            "## `[sim]` (`uamkit.SimConfig`)",
            "",
            "A scenario's `[sim]` table sets these over its `preset` (default `paper`); the",
            "command line's `--allocator`, `--seed` and `--delay` over both.",
            "",
            settings_markdown(SimConfig),
            "## The disturbances: `[sim.interaction]`, `[sim.mismatch]`, `[sim.wind]`, "
            "`[sim.faults]`",
            "",
            "Each table's keys over the preset's. Besides these, `[sim.wind]` takes `mean_m_s`",
            "(the mean wind, world frame, each component in [-30, 30] m/s) and `gusts` (a list",
            "of `{ start_s, duration_s, peak_m_s }`, each a 1 - cos pulse), and `[sim.faults]`",
            "takes `rotors` (a list of `{ generator, rotor, loss, start_s }`).",
            "",
            *(settings_markdown(cls) for cls in (Interaction, Mismatch, Wind, Faults)),
            "## A rig file (`uamkit fly`, `uamkit twin`)",
            "",
            "Its top level, `[mocap]`, `[radios]`, `[servos]` and `[safety]` (which also takes",
            "`geofence_min_m` and `geofence_max_m`, the corners of the box the platform must stay",
            "in). The links' addresses and calibration tuples are in the shipped",
            "`src/uamkit/assets/rigs/twin.toml`.",
            "",
            *(
                settings_markdown(cls)
                for cls in (RigConfig, MocapConfig, RadioConfig, ServoConfig, SafetyConfig)
            ),
            "## A campaign (`uamkit campaign`)",
            "",
            "Its `[campaign]` table names a shipped `family` or a `scenario` file (one of the",
            "two) and optionally a `name`, besides these; `[conditions]` takes `world` (a",
            "preset), `noise`, `allocator` and `delay_s` (a number or a distribution) as",
            "`[sim]` defines them, and `[vary]` a scenario's distributions (README, campaigns).",
            "",
            settings_markdown(CampaignSettings),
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
