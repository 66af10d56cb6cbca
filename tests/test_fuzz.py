"""No traceback for any input: the shipped scenarios mutated (wrong types, missing and extra
keys, NaN and infinite numbers, unknown names, broken URDF XML, missing files) and bad output
folders are refused by `uamkit plan` with exit code 2, one `uamkit plan: error:` line, and
nothing written. Seeded (derandomized), at least 500 examples."""

from __future__ import annotations

import copy
import math
import os
import tomllib
from pathlib import Path
from typing import Any

import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from uamkit.cli.main import main
from uamkit.scenario import scenario_path

SHIPPED = {
    n: tomllib.loads(scenario_path(n).read_text()) for n in ("drawer", "cabinet", "lightbulb")
}

# required fields, by where they sit: deleting one must be refused
REQUIRED_TOP = ("name", "steps")
REQUIRED_OBJECT = ("name", "position")
REQUIRED_STEP = {
    "grasp": ("object", "link"),
    "articulate": ("object", "joint", "value"),
    "place": ("object", "position"),
    "insert": ("object", "into", "link", "receptacle"),
}
# fields holding numbers (a NaN, an infinity or a wrong type there must be refused)
NUMBER_PATHS = (
    ("objects", "position", 0),
    ("objects", "rpy", 2),
    ("obstacles", "position", 1),
    ("obstacles", "box", 0),
    ("robot", "start", "base_z"),
    ("seed",),
)
NAME_FIELDS = ("object", "link", "joint", "into", "receptacle")
BROKEN_URDF = [
    '<robot name="x"><link name="a"></robot>',
    "not xml at all",
    '<robot><joint name="j" type="revolute"/></robot>',
    "",
]
WRONG_TYPES: list[Any] = ["text", [1, 2], {"a": 1}, True]


def _entries(raw: dict[str, Any], key: str) -> list[dict[str, Any]]:
    return [e for e in raw.get(key, []) if isinstance(e, dict)]


def _mutate(data: st.DataObject, raw: dict[str, Any]) -> tuple[str, dict[str, Any]]:
    """One mutation that makes the scenario invalid; (its kind, the scenario)."""
    raw = copy.deepcopy(raw)
    kind = data.draw(
        st.sampled_from(["missing", "extra", "number", "type", "name", "urdf", "file"])
    )
    if kind == "missing":
        where = data.draw(st.sampled_from(["top", "object", "step"]))
        if where == "top":
            raw.pop(data.draw(st.sampled_from(REQUIRED_TOP)))
        elif where == "object":
            obj = data.draw(st.sampled_from(_entries(raw, "objects")))
            obj.pop(data.draw(st.sampled_from(REQUIRED_OBJECT)))
        else:
            steps = [s for s in _entries(raw, "steps") if s.get("action") in REQUIRED_STEP]
            step = data.draw(st.sampled_from(steps))
            step.pop(data.draw(st.sampled_from(REQUIRED_STEP[step["action"]])))
    elif kind == "extra":
        table = data.draw(
            st.sampled_from(
                [
                    raw,
                    *_entries(raw, "objects"),
                    *_entries(raw, "steps"),
                    raw.setdefault("planner", {}),
                    raw.setdefault("sim", {}),
                ]
            )
        )
        table[data.draw(st.sampled_from(["colour", "speed", "zz_unknown", "Name"]))] = 1
    elif kind in ("number", "type"):
        path = data.draw(st.sampled_from(NUMBER_PATHS))
        bad = data.draw(
            st.sampled_from([math.nan, math.inf, -math.inf] if kind == "number" else WRONG_TYPES)
        )
        _set(data, raw, path, bad)
    elif kind == "name":
        steps = [s for s in _entries(raw, "steps") if any(f in s for f in NAME_FIELDS)]
        step = data.draw(st.sampled_from(steps))
        field = data.draw(st.sampled_from([f for f in NAME_FIELDS if f in step]))
        step[field] = data.draw(st.sampled_from(["nope", "cabinet__drawer", "", "Toy"]))
    elif kind == "urdf":
        obj = data.draw(st.sampled_from(_entries(raw, "objects")))
        obj.pop("model", None)
        obj["urdf"] = "broken.urdf"
    else:  # a file that does not exist
        target = data.draw(st.sampled_from(["urdf", "params"]))
        if target == "urdf":
            obj = data.draw(st.sampled_from(_entries(raw, "objects")))
            obj.pop("model", None)
            obj["urdf"] = "missing/model.urdf"
        else:
            raw.setdefault("robot", {})["params"] = "missing_uam.toml"
    return kind, raw


def _set(data: st.DataObject, raw: dict[str, Any], path: tuple[Any, ...], value: Any) -> None:
    if path[0] in ("objects", "obstacles"):
        entry = data.draw(st.sampled_from(_entries(raw, path[0])))
        if path[1] not in entry:
            entry[path[1]] = [0.0, 0.0, 0.0]
        entry[path[1]][path[2]] = value
    elif path[0] == "robot":
        raw.setdefault("robot", {}).setdefault("start", {})[path[2]] = value
    else:
        raw[path[0]] = value


def _check_refused(
    tmp: Path, argv: list[str], capsys: pytest.CaptureFixture[str], before: set[Path]
) -> None:
    code = main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2, (argv, err)
    assert len(err) == 1 and err[0].startswith("uamkit plan: error: "), err
    after = {p for p in tmp.rglob("*") if p.is_file()}
    assert after == before, sorted(map(str, after - before))  # nothing written


@settings(
    max_examples=int(os.environ.get("UAMKIT_FUZZ_EXAMPLES", "500")),
    derandomize=True,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(data=st.data())
def test_mutated_scenarios_are_refused_without_a_traceback(tmp_path_factory, capsys, data):
    tmp = tmp_path_factory.mktemp("fuzz")
    name = data.draw(st.sampled_from(sorted(SHIPPED)))
    kind, raw = _mutate(data, SHIPPED[name])
    (tmp / "broken.urdf").write_text(data.draw(st.sampled_from(BROKEN_URDF)))
    scenario = tmp / "scenario.toml"
    scenario.write_text(tomli_w.dumps(raw))
    before = {p for p in tmp.rglob("*") if p.is_file()}
    _check_refused(tmp, ["plan", str(scenario), "--out", str(tmp / "out")], capsys, before)
    assert not (tmp / "out").exists(), kind


@pytest.mark.parametrize("bad", ["file", "unwritable", "under_a_file"])
def test_a_bad_out_folder_is_refused_before_planning(tmp_path, capsys, bad):
    target = tmp_path / "out"
    if bad == "file":
        target.write_text("mine")
    elif bad == "unwritable":  # not even root may create a folder there
        target = Path("/proc/uamkit-test-out")
    else:
        (tmp_path / "f").write_text("mine")
        target = tmp_path / "f" / "out"
    before = {p for p in tmp_path.rglob("*") if p.is_file()}
    _check_refused(tmp_path, ["plan", "lightbulb", "--out", str(target)], capsys, before)
