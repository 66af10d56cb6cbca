"""The reference pages of the documentation, generated from the one definition of each
setting (:func:`uamkit.typed_config.setting`: ``docs/reference/settings.md``) and of each
file table's keys (:class:`uamkit.typed_config.Keys`: ``docs/reference/files.md``)::

    make reference      # or: python -m uamkit.cli.reference docs/reference

A test fails where a page in the tree is not what this writes.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from uamkit.campaign.spec import (
    CAMPAIGN_KEYS,
    CONDITIONS_KEYS,
    SPEC_KEYS,
    CampaignSettings,
    ConditionSettings,
)
from uamkit.io import write_bytes_atomic
from uamkit.planning.problem import PlannerOptions
from uamkit.rig.config import (
    RIG_TABLES,
    MocapConfig,
    RadioConfig,
    RigConfig,
    SafetyConfig,
    ServoConfig,
)
from uamkit.scenario.goals import GOAL_KEYS, HOVER_KEYS
from uamkit.scenario.parse import (
    OBJECT_KEYS,
    OBSTACLE_KEYS,
    ROBOT_KEYS,
    SIM_KEYS,
    STEP_KEYS,
    TOP_KEYS,
)
from uamkit.sim.config import SimConfig
from uamkit.sim.disturbances import (
    SIM_TABLES,
    Faults,
    Gust,
    Interaction,
    Mismatch,
    RotorFault,
    Wind,
)
from uamkit.tasks.actions import REGISTRY
from uamkit.tasks.actions.spec import POSE_KEYS
from uamkit.tasks.goals import TaskPlannerOptions
from uamkit.typed_config import Keys, settings_markdown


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
            "Each table's keys over the preset's. Besides these, `[sim.wind]` takes `gusts`,",
            "an array of `[[sim.wind.gusts]]` tables, and `[sim.faults]` takes `rotors`, an",
            "array of `[[sim.faults.rotors]]` tables (their keys below). The command line's",
            "`--wind`, `--turbulence`, `--no-downwash`, `--mocap-dropout` and `--rotor-fault`",
            "(on `run` and `simulate`) set the settings of the same names over the scenario's.",
            "",
            *(
                settings_markdown(cls)
                for cls in (Interaction, Mismatch, Wind, Gust, Faults, RotorFault)
            ),
            "## A rig file (`uamkit fly`, `uamkit twin`)",
            "",
            "Its top level, `[mocap]`, `[radios]`, `[servos]` and `[safety]`; the shipped",
            "`src/uamkit/assets/rigs/twin.toml` is one. A list is checked item by item; what",
            "relates two settings (as many zero ticks and directions as arm servos, the geofence's",
            "lower corner below its upper one, a thrust curve rising from 0 to 1) is checked as",
            "the file is read, before anything connects.",
            "",
            *(
                settings_markdown(cls)
                for cls in (RigConfig, MocapConfig, RadioConfig, ServoConfig, SafetyConfig)
            ),
            "## A campaign (`uamkit campaign`)",
            "",
            "Its `[campaign]` table names a shipped `family` or a `scenario` file (one of the",
            "two) and optionally a `name`, besides these; `[conditions]` takes these and",
            "`allocator` and `delay_s` (a number or a distribution) as `[sim]` defines them, and",
            "`[vary]` a scenario's distributions (every key on the [files](files.md) page).",
            "",
            settings_markdown(CampaignSettings),
            settings_markdown(ConditionSettings),
        ]
    )


def scenario_tables() -> tuple[Keys, ...]:
    """Every table of a scenario file, in the order the reference lists them (each shipped
    action's keys, and the tables they take, after the steps' own)."""
    actions = [t for a in REGISTRY.values() for t in (a.keys, *a.tables)]
    return (
        TOP_KEYS,
        ROBOT_KEYS,
        OBJECT_KEYS,
        OBSTACLE_KEYS,
        SIM_KEYS,
        *(keys for keys, _ in SIM_TABLES),
        STEP_KEYS,
        *actions,
        POSE_KEYS,
        GOAL_KEYS,
        HOVER_KEYS,
    )


def files_reference() -> str:
    """The file reference: every key of a scenario's, a campaign's and a rig file's tables."""
    link = "settings.md"
    return "\n".join(
        [
            "# Files",
            "",
            "Every key each table of a scenario file, a campaign file and a rig file accepts,",
            "from the same definitions the parsers check files against (`make reference` writes",
            "this page; do not edit it). A key not listed is refused, with the valid keys named.",
            f"Where a table also takes settings, their rows (unit, valid range) are on the [settings]({link})",
            "page; an object's sidecar file is described in the object tutorial.",
            "",
            "## A scenario file",
            "",
            *(t.markdown(link) for t in scenario_tables()),
            "## A campaign file",
            "",
            *(t.markdown(link) for t in (SPEC_KEYS, CAMPAIGN_KEYS, CONDITIONS_KEYS)),
            "## A rig file",
            "",
            *(keys.markdown(link) for keys, _ in RIG_TABLES),
        ]
    )


def _subcommands(parser: argparse.ArgumentParser) -> list[tuple[str, argparse.ArgumentParser]]:
    """Every (sub-)command under ``parser``, depth first, with its own parser."""
    out = []
    for action in parser._actions:  # argparse keeps its sub-parsers there only
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                out += [(sub.prog.removeprefix("uamkit "), sub), *_subcommands(sub)]
    return out


def cli_reference() -> str:
    """The command line's reference: each command's ``--help`` (at 100 columns)."""
    from uamkit.cli.main import build_parser

    saved = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = "100"
    try:
        parser = build_parser()
        out = [
            "# Command line",
            "",
            "Every command's `--help`, as `uamkit` prints it (`make reference` writes this page;",
            "do not edit it). Exit codes: 0 done, 1 a task or check failed (the results say",
            "which), 2 bad input (the message names the file, the key and what is valid), 3 an",
            "internal error.",
            "",
            "```text",
            parser.format_help().rstrip(),
            "```",
            "",
        ]
        for name, sub in _subcommands(parser):
            out += [f"## `uamkit {name}`", "", "```text", sub.format_help().rstrip(), "```", ""]
        return "\n".join(out)
    finally:
        if saved is None:
            os.environ.pop("COLUMNS", None)
        else:
            os.environ["COLUMNS"] = saved


PAGES = {"settings.md": settings_reference, "files.md": files_reference, "cli.md": cli_reference}


def main(argv: list[str] | None = None) -> int:
    """Write the reference pages into the folder given, or print them."""
    args = sys.argv[1:] if argv is None else argv
    for name, page in PAGES.items():
        text = page()
        if args:
            print(f"wrote {write_bytes_atomic(Path(args[0]) / name, text.encode())}")
        else:
            print(text, end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
