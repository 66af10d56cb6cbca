"""Settings defined once: the dataclass, the scenario file and the documentation agree on what
each setting is and what is valid, because all three are made from one definition."""

from __future__ import annotations

import typing
from pathlib import Path

import pytest

from uamkit.errors import ParameterError, ScenarioError
from uamkit.planning.problem import PlannerOptions
from uamkit.scenario import parse_scenario
from uamkit.sim.config import SimConfig
from uamkit.sim.disturbances import Faults, Interaction, Mismatch, Wind
from uamkit.tasks.goals import TaskPlannerOptions
from uamkit.typed_config import Setting, read_setting, setting_keys, settings_of

ROOT = Path(__file__).resolve().parents[1]
# each settings class and its table in a scenario file
TABLES = {
    PlannerOptions: "planner",
    SimConfig: "sim",
    Interaction: "sim.interaction",
    Mismatch: "sim.mismatch",
    Wind: "sim.wind",
    Faults: "sim.faults",
    TaskPlannerOptions: "task_planner",
}


def _scenario(table: str, key: str, value: object) -> dict:
    """A scenario document setting ``table.key`` (a dotted table path) to ``value``."""
    inner: dict = {key: value}
    for part in reversed(table.split(".")):
        inner = {part: inner}
    # a [task_planner] goes with goals, which are read after it
    return {"name": "x", **inner, **({"goals": []} if table == "task_planner" else {"steps": []})}


def _outside(s: Setting, kind: type) -> list[object]:
    """Values just outside a setting's bounds (and of the wrong type); for a list setting, a
    list of another length and lists with one item outside."""
    if typing.get_origin(kind) is tuple:
        args = typing.get_args(kind)
        n = s.min_items or 1 if args[-1] is Ellipsis else len(args)
        good = _inside(s, args[0])
        out_: list[object] = ["text", [good] * (n + 1 if args[-1] is not Ellipsis else 0)]
        if args[-1] is Ellipsis and not s.min_items:
            out_.pop()
        out_ += [[v, *[good] * (n - 1)] for v in _outside(s, args[0])]
        return out_
    out: list[object] = ["text"] if kind in (int, float) else [1.5]
    if s.low is not None:
        out.append(s.low if s.low_open else (s.low - 1 if kind is int else s.low - 1e-3))
    if s.high is not None:
        out.append(s.high if s.high_open else s.high + 1)
    if s.choices:
        out.append("nothing of the kind")
    if s.prefixes:
        out.append("nowhere://x")
    return [v for v in out if not (s.none_means and s.zero_is_none and v == 0)]


def _unoptional(tp: typing.Any) -> typing.Any:
    """``float | None`` is float; a tuple type stays itself."""
    if typing.get_origin(tp) is tuple:
        return tp
    return next((a for a in getattr(tp, "__args__", (tp,)) if a is not type(None)), tp)


def _inside(s: Setting, kind: type) -> object:
    """A valid item of a list setting."""
    if s.choices:
        return s.choices[0]
    if s.prefixes:
        return s.prefixes[0] + "x"
    if kind is str:
        return "x"
    low = s.low if s.low is not None else 0
    return kind(low + 1 if s.low_open or s.high is None or s.high >= low + 1 else low)


def _cases():
    for cls, table in TABLES.items():
        for name, (_f, s, tp) in settings_of(cls).items():
            if not s.in_files:
                continue
            kind = _unoptional(tp)
            for value in _outside(s, kind):
                yield pytest.param(cls, table, name, value, id=f"{table}.{name}={value!r}")


@pytest.mark.parametrize(("cls", "table", "name", "value"), list(_cases()))
def test_a_value_outside_a_setting_is_refused_alike_in_code_and_in_a_file(cls, table, name, value):
    """The dataclass refuses it naming the setting; the scenario file refuses it naming the key
    path; both say the same valid values, the setting's own."""
    s = settings_of(cls)[name][1]
    key = s.key or name
    with pytest.raises(ParameterError) as in_code:
        cls(**{name: value})
    assert in_code.value.field.split("[")[0] == name  # a list: its first bad item
    with pytest.raises(ScenarioError) as in_file:
        parse_scenario(_scenario(table, key, value))
    message = str(in_file.value)
    assert f"{table}.{key}" in message and in_code.value.expected in message, message


def _rig_cases():
    from uamkit.rig.config import MocapConfig, RadioConfig, RigConfig, SafetyConfig, ServoConfig

    tables = ((MocapConfig, "mocap"), (RadioConfig, "radios"), (ServoConfig, "servos"))
    for cls, table in (*tables, (SafetyConfig, "safety"), (RigConfig, None)):
        for name, (_f, s, tp) in settings_of(cls).items():
            kind = _unoptional(tp)
            for value in _outside(s, kind):
                yield pytest.param(cls, table, name, value, id=f"{table}.{name}={value!r}")


@pytest.mark.parametrize(("cls", "table", "name", "value"), list(_rig_cases()))
def test_a_rig_file_refuses_a_value_outside_a_setting_as_the_code_does(cls, table, name, value):
    """The rig file's settings (the top level, [mocap], [radios], [servos], [safety]) the
    same way."""
    import tomllib

    from uamkit.assets import asset_path
    from uamkit.rig.config import RigError, parse_rig

    raw = tomllib.loads((asset_path("rigs") / "twin.toml").read_text())
    required = {
        None: {"name": "x", "mocap": None, "radios": None, "servos": None},
        "radios": {"uris": ("udp://127.0.0.1:1",)},
        "servos": {"port": "/dev/null", "ids": (1, 2, 3), "gripper_id": 4},
    }.get(table, {})
    with pytest.raises(ParameterError) as in_code:
        cls(**{**required, name: value})
    (raw if table is None else raw[table])[name] = value
    with pytest.raises(RigError) as in_file:
        parse_rig(raw, "bad.toml")
    field = in_code.value.field  # the setting, or a list's first bad item
    assert field.split("[")[0] == name
    where = field if table is None else f"{table}.{field}"
    message = str(in_file.value)
    assert f"'{where}'" in message and in_code.value.expected in message, message


def test_every_default_is_valid_and_every_file_key_reads_back():
    """Each default passes its own checks, and reading it from a file gives it back (0 for a
    limit that is off)."""
    for cls, table in TABLES.items():
        for key, name in setting_keys(cls).items():
            f, s, _ = settings_of(cls)[name]
            written = 0 if f.default is None and s.zero_is_none else f.default
            if written is None:
                continue
            assert read_setting(cls, key, written, f"{table}.{key}") == f.default, key


def test_the_planner_and_the_parser_agree_on_the_attitude_limits():
    """The limits a scenario file accepts are the planner's own (they once differed: the file
    refused a twist limit of 1.55 rad the planner takes), and 0 turns one off."""
    goto = [{"action": "goto", "base": {"position": [0, 0, 1]}}]

    def planner(**kw):
        return parse_scenario({"name": "x", "planner": kw, "steps": goto}).task.steps[0].planner

    assert planner(max_generator_twist_rad=1.55).max_generator_twist_rad == 1.55
    assert PlannerOptions(max_generator_twist_rad=1.55).max_generator_twist_rad == 1.55
    assert planner(max_tilt_rad=0).max_tilt_rad is None
    with pytest.raises(ScenarioError, match=r"planner.max_tilt_rad: must be a number in \(0"):
        planner(max_tilt_rad=3.15)
    with pytest.raises(ParameterError, match="max_tilt_rad"):
        PlannerOptions(max_tilt_rad=3.15)


def test_the_reference_pages_are_current():
    """docs/reference/settings.md and files.md are what `make reference` writes from the
    definitions."""
    from uamkit.cli.reference import PAGES

    for name, page in PAGES.items():
        text = (ROOT / "docs" / "reference" / name).read_text()
        assert text == page(), f"{name}: run `make reference` and commit the page"


_EVERY_TABLE = """
import json
import uamkit.cli.reference
from uamkit.typed_config import KEY_TABLES
print(json.dumps([[t.table, sorted(k.name for k in t.keys)] for t in KEY_TABLES if t.listed]))
"""


def test_every_table_a_parser_checks_is_on_the_files_page():
    """Each table's keys that the package declares (every table a parser checks against: in
    a fresh process, nothing but the package loaded) has its section on the files page, with
    a row for each of its keys; a key cannot be declared without a doc line."""
    import json
    import subprocess
    import sys

    from uamkit.typed_config import Key

    out = subprocess.run(
        [sys.executable, "-c", _EVERY_TABLE], capture_output=True, text=True, check=True
    ).stdout
    tables = json.loads(out)
    page = (ROOT / "docs" / "reference" / "files.md").read_text()
    sections = {
        part.split("`", 1)[0]: part for part in page.split("\n### `")[1:]
    }  # heading -> its section
    assert len(tables) >= 20
    assert len({t for t, _ in tables}) == len(tables), "two tables of one name"
    for table, keys in tables:
        assert table in sections, f"{table}: not on the files page (`make reference`)"
        for k in keys:
            assert f"| `{k}` |" in sections[table], f"{table}.{k}: no row on the files page"
    with pytest.raises(ParameterError, match="a doc line"):
        Key("height_m", "a number (m)", "")


def test_the_tables_read_into_dataclasses_list_every_field():
    """A rig file's tables and the scenario's disturbance tables are read into dataclasses
    (`from_table` refuses what they lack): the keys the files page lists for each are exactly
    its fields, so that a field added without its row fails here."""
    import dataclasses

    from uamkit.rig.config import RIG_TABLES
    from uamkit.sim.disturbances import SIM_TABLES

    for keys, cls in (*RIG_TABLES, *SIM_TABLES):
        fields = {f.name for f in dataclasses.fields(cls)} - {"source"}  # the file's own path
        assert keys.names == fields, (keys.table, sorted(keys.names ^ fields))


def test_a_key_the_tables_do_not_list_is_refused_naming_the_valid_ones():
    """What the files page lists is what the parsers take: a key beside them is refused,
    naming where and the valid keys (a scenario's object and a campaign's conditions)."""
    from uamkit.campaign.spec import spec_from_doc
    from uamkit.scenario.parse import OBJECT_KEYS

    doc = {
        "name": "t",
        "objects": [{"name": "c", "model": "drawer_cabinet", "position": [1, 0, 0.6], "scale": 2}],
        "steps": [{"action": "release"}],
    }
    valid = ", ".join(sorted(OBJECT_KEYS.names))
    with pytest.raises(
        ScenarioError, match=rf"objects\[0\]\.scale: unknown key; valid keys are: {valid}"
    ):
        parse_scenario(doc)
    with pytest.raises(
        ScenarioError, match=r"conditions.wind: unknown key; valid keys are: allocator"
    ):
        spec_from_doc({"campaign": {"family": "drawer"}, "conditions": {"wind": 2}})
    with pytest.raises(ScenarioError, match=r"\(top level\): missing 'campaign'"):
        spec_from_doc({"conditions": {}})
    # the disturbance preset, and its old name read as it (one of the two)
    for key in ("preset", "world"):
        doc = {"campaign": {"family": "drawer"}, "conditions": {key: "moderate"}}
        assert spec_from_doc(doc).conditions.preset == "moderate"
    both = {"campaign": {"family": "drawer"}, "conditions": {"preset": "paper", "world": "ideal"}}
    with pytest.raises(ScenarioError, match="the old name of 'preset': give one of the two"):
        spec_from_doc(both)


def _campaign_cases():
    from uamkit.campaign.spec import CampaignSettings, ConditionSettings

    for table, cls in (("campaign", CampaignSettings), ("conditions", ConditionSettings)):
        for name, (_f, s, tp) in settings_of(cls).items():
            for value in _outside(s, tp):
                yield pytest.param(table, cls, name, value, id=f"{table}.{name}={value!r}")


@pytest.mark.parametrize(("table", "cls", "name", "value"), list(_campaign_cases()))
def test_a_campaign_refuses_a_value_outside_a_setting_as_the_code_does(table, cls, name, value):
    """A campaign's [campaign] and [conditions] settings the same way (as `uamkit campaign`
    reads the file); the preset's old name, `world`, is refused in the preset's words."""
    from uamkit.campaign.spec import spec_from_doc

    with pytest.raises(ParameterError) as in_code:
        cls(**{name: value})
    doc = {"campaign": {"family": "lightbulb"}, table: {name: value}}
    if table == "campaign":
        doc = {"campaign": {"family": "lightbulb", name: value}}
    with pytest.raises(ScenarioError) as in_file:
        spec_from_doc(doc, "c.toml")
    message = str(in_file.value)
    assert f"{table}.{name}" in message and in_code.value.expected in message, message
    if name == "preset":
        with pytest.raises(ScenarioError, match=r"conditions\.world: expected one of"):
            spec_from_doc({"campaign": {"family": "lightbulb"}, "conditions": {"world": value}})


@pytest.mark.parametrize(
    ("table", "entry", "key", "value"),
    [
        ("wind", "gusts", "start_s", -1.0),
        ("wind", "gusts", "peak_m_s", [0.0, 40.0, 0.0]),
        ("faults", "rotors", "rotor", 4),
        ("faults", "rotors", "loss", "all"),
    ],
)
def test_a_gust_or_a_rotor_fault_is_checked_as_its_settings_say(table, entry, key, value):
    """The entries of ``[[sim.wind.gusts]]`` and ``[[sim.faults.rotors]]`` are settings too:
    the file names the entry's key path and the setting's valid values; a missing required
    key is named."""
    from uamkit.sim.disturbances import Gust, RotorFault

    cls = {"gusts": Gust, "rotors": RotorFault}[entry]
    good = {"gusts": {"start_s": 1.0, "duration_s": 0.5, "peak_m_s": [1.0, 0.0, 0.0]},
            "rotors": {"generator": 0, "rotor": 1, "loss": 0.5}}[entry]  # fmt: skip
    with pytest.raises(ParameterError) as in_code:
        cls(**{**good, key: value})
    doc = _scenario(f"sim.{table}", entry, [{**good, key: value}])
    with pytest.raises(ScenarioError) as in_file:
        parse_scenario(doc)
    message = str(in_file.value)
    assert f"sim.{table}.{entry}[0].{in_code.value.field}" in message, message
    assert in_code.value.expected in message, message
    missing = {k: v for k, v in good.items() if k != next(iter(good))}
    with pytest.raises(ScenarioError, match=f"{entry}\\[0\\].{next(iter(good))}"):
        parse_scenario(_scenario(f"sim.{table}", entry, [missing]))


def test_the_planner_settings_groups_are_their_views():
    """PlannerOptions' solver and QP groups are what the SCP loop and the QP back end read
    (``options.scp``, ``options.qp``): each view has exactly the settings of its group, with
    their values; every setting is in one group of the three."""
    import dataclasses

    from uamkit.planning.problem import GROUPS, PROBLEM

    options = PlannerOptions(max_iterations=7, qp_max_iter=50, trust_min=1e-4)
    table = settings_of(PlannerOptions)
    for group, view in GROUPS.items():
        names = {f.name for f in dataclasses.fields(view)}
        assert names == {n for n, (_f, s, _t) in table.items() if s.group == group}, group
    assert {s.group for _f, s, _t in table.values()} == {PROBLEM, *GROUPS}
    assert options.scp.max_iterations == 7 and options.scp.trust_min == 1e-4
    assert options.qp.qp_max_iter == 50 and options.qp.qp_eps_abs == options.qp_eps_abs
