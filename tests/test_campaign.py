"""Campaigns: families deterministic and within their ranges, [vary] tables validated, trials
resumable without loss or doubles, failures reproducible, and an external Dask cluster."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

import uamkit
from uamkit.campaign.families import FAMILIES, sensible
from uamkit.campaign.spec import load_spec
from uamkit.campaign.stats import wilson
from uamkit.cli.main import main

UAMKIT = [sys.executable, "-m", "uamkit.cli.main"]


@pytest.mark.parametrize("name", list(FAMILIES))
def test_family_instances_are_deterministic_and_within_their_ranges(name):
    fam = FAMILIES[name]
    a = [fam.sample(np.random.default_rng([7, k])) for k in range(4)]
    b = [fam.sample(np.random.default_rng([7, k])) for k in range(4)]
    for x, y in zip(a, b, strict=True):
        assert x.raw == y.raw and x.params == y.params and x.redraws == y.redraws
        assert sensible(x.raw)
        for key, r in fam.ranges.items():
            assert r.low <= x.params[key] <= r.high, key
    assert a[0].raw != a[1].raw  # other trials, other instances


def test_wilson_interval_matches_its_formula():
    """Against values computed by hand from the Wilson score formula."""
    lo, hi = wilson(9, 10)
    assert lo == pytest.approx(0.5958, abs=1e-4) and hi == pytest.approx(0.9821, abs=1e-4)
    lo, hi = wilson(0, 20)
    assert lo == 0.0 and hi == pytest.approx(0.1611, abs=1e-4)
    assert wilson(0, 0) == (0.0, 1.0)
    # none and all succeeding: the bound at the proportion is exact (no rounding past it, which
    # the report's error bars would draw as a negative length)
    for n in (3, 7, 12, 200):
        assert wilson(0, n)[0] == 0.0 and wilson(n, n)[1] == 1.0


SCENARIO = """
name = "climb"
[robot]
start = { base_z = 1.0 }
[[steps]]
name = "fly up"
action = "goto"
base = { position = [0.0, 0.0, 1.5] }
"""


def _spec(tmp_path: Path, vary: str, trials: int = 4) -> Path:
    (tmp_path / "climb.toml").write_text(SCENARIO)
    spec = tmp_path / "spec.toml"
    spec.write_text(
        f'[campaign]\nscenario = "climb.toml"\ntrials = {trials}\nmode = "plan"\nseed = 3\n'
        f"[vary]\n{vary}\n"
    )
    return spec


@pytest.mark.parametrize(
    ("vary", "message"),
    [
        (
            '"steps.fly upp.base.position" = { uniform = [[0, 0, 1], [0, 0, 2]] }',
            "unknown step 'fly upp'",
        ),
        ('"steps.fly up.base.position" = { uniform = [1, 2] }', "must have its shape"),
        (
            '"steps.fly up.base.position" = { uniform = [[0, 0, 2], [0, 0, 1]] }',
            "low must not exceed high",
        ),
        ('"robot.start.base_z" = { gauss = [1, 2] }', "unknown distribution 'gauss'"),
        ('"robot.begin.base_z" = { uniform = [1, 2] }', "no field 'robot.begin'"),
        ('"robot.start.base_zz" = { uniform = [1, 2] }', "robot.start.base_zz: unknown joint"),
    ],
)
def test_a_bad_vary_table_is_refused_with_the_field_named(tmp_path, capsys, vary, message):
    code = main(
        ["campaign", str(_spec(tmp_path, vary)), "--out", str(tmp_path / "out"), "--workers", "0"]
    )
    err = capsys.readouterr().err
    assert code == 2 and message in err, err
    assert err.startswith("uamkit campaign: error:") and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_a_failed_trial_is_reproduced_by_its_scenario_file(tmp_path):
    """A climb of more than 29 steps of 0.15 m (eq. 8's step limit, 30 waypoints) fails; each
    failure's file fails the same way, at the same step, for the same reason."""
    spec = _spec(
        tmp_path, '"steps.fly up.base.position" = { uniform = [[0, 0, 1], [0, 0, 25]] }', 6
    )
    out = tmp_path / "out"
    assert main(["campaign", str(spec), "--out", str(out), "--workers", "0"]) == 0
    rows = pq.read_table(out / "trials.parquet").to_pylist()
    failed = [r for r in rows if not r["success"]]
    assert failed and len(failed) < len(rows)
    for r in rows:
        if r["success"]:
            assert r["p:steps.fly up.base.position[2]"] < 1.0 + 29 * 0.15 + 0.01
    for r in failed:
        assert r["p:steps.fly up.base.position[2]"] > 1.0 + 29 * 0.15 - 0.05
        again = tmp_path / f"again_{r['trial']}"
        file = out / "failures" / f"trial_{r['trial']:04d}.toml"
        assert main(["plan", str(file), "--out", str(again)]) == 1
        summary = json.loads((again / "summary.json").read_text())
        step = summary["plan"]["failed_step"]
        assert (step["index"], step["category"]) == (r["failed_step"], r["plan_failure"])
    report = json.loads((out / "campaign.json").read_text())
    assert report["success"]["successes"] == len(rows) - len(failed)
    made = report["made_with"]  # what the figures were measured with
    assert made["uamkit"] == uamkit.__version__ and made["cores"] == os.cpu_count() >= 1
    assert made["cpu"] and made["python"].startswith("3.11")
    assert report["failures"][f"plan: {failed[0]['plan_failure']}"]["successes"] >= 1


def _records(out: Path) -> list[Path]:
    return sorted((out / "records").glob("trial_*.json")) if (out / "records").is_dir() else []


def _plan_campaign(out: Path, *extra: str) -> list[str]:
    """A small planning campaign of the light-bulb family (argv after ``uamkit``)."""
    return ["campaign", "lightbulb", "--mode", "plan", "--trials", "8", "--out", str(out), *extra]


@pytest.mark.slow
def test_a_killed_campaign_resumes_with_every_trial_exactly_once(tmp_path):
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [*UAMKIT, *_plan_campaign(out, "--workers", "1")],
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + 300
    while len(_records(out)) < 2 and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGKILL)  # the command and its Dask workers, mid-campaign
    proc.wait(timeout=60)
    first = {p.name: p.read_text() for p in _records(out)}
    assert 2 <= len(first) < 8
    assert not (out / "trials.parquet").exists()
    assert main(_plan_campaign(out, "--workers", "0")) == 0
    rows = pq.read_table(out / "trials.parquet").to_pylist()
    assert sorted(r["trial"] for r in rows) == list(range(8))
    for name, text in first.items():  # the trials done before were not run again
        assert (out / "records" / name).read_text() == text
    # the same campaign run without interruption gives the same trials
    fresh = tmp_path / "fresh"
    assert main(_plan_campaign(fresh, "--workers", "0")) == 0
    again = pq.read_table(fresh / "trials.parquet").to_pylist()
    keys = [
        k
        for k in rows[0]
        if k.startswith(("p:", "c:")) or k in ("success", "noise_seed", "failed_step")
    ]
    assert [[r[k] for k in keys] for r in rows] == [[r[k] for k in keys] for r in again]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.mark.slow
def test_a_campaign_runs_on_an_external_scheduler_with_two_workers(tmp_path):
    from distributed import Client

    dask = str(Path(sys.executable).with_name("dask"))
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    procs = [
        subprocess.Popen(
            [dask, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    ]
    try:
        for _ in range(2):
            procs.append(
                subprocess.Popen(
                    [
                        dask,
                        "worker",
                        address,
                        "--nthreads",
                        "1",
                        "--host",
                        "127.0.0.1",
                        "--no-dashboard",
                    ],
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.DEVNULL,
                )
            )
        with Client(address, timeout=60) as client:
            client.wait_for_workers(2, timeout=120)
            assert len(client.scheduler_info()["workers"]) == 2
        out = tmp_path / "out"
        code = main(
            [
                "campaign",
                "lightbulb",
                "--mode",
                "plan",
                "--trials",
                "4",
                "--out",
                str(out),
                "--scheduler",
                address,
            ]
        )
        assert code == 0
        rows = pq.read_table(out / "trials.parquet").to_pylist()
        assert sorted(r["trial"] for r in rows) == [0, 1, 2, 3]
        assert all(r["plan_success"] for r in rows)
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            p.wait(timeout=60)


def test_an_unknown_scheduler_is_refused(tmp_path, capsys):
    address = f"tcp://127.0.0.1:{_free_port()}"
    code = main(
        [
            "campaign",
            "lightbulb",
            "--trials",
            "1",
            "--out",
            str(tmp_path / "o"),
            "--scheduler",
            address,
        ]
    )
    assert code == 2 and "cannot connect" in capsys.readouterr().err


def test_a_campaign_folder_of_another_campaign_is_refused(tmp_path, capsys):
    out = tmp_path / "out"
    one = ["campaign", "lightbulb", "--mode", "plan", "--trials", "1", "--workers", "0"]
    assert main([*one, "--out", str(out)]) == 0
    assert main([*one, "--seed", "5", "--out", str(out)]) == 2
    assert "holds another campaign" in capsys.readouterr().err


def test_spec_instances_are_the_same_for_the_same_seed_and_trial():
    spec = load_spec("drawer", trials=3, seed=11)
    a, b = spec.instance(2), spec.instance(2)
    assert a[0].raw == b[0].raw and a[1:] == b[1:]
    assert spec.instance(1)[2] != a[2]


def test_extra_obstacles_keep_out_of_the_task_and_vary_per_trial():
    """A family with clutter: the boxes are in the instance, within their ranges, at least the
    keep-out distance from every object and the start (in the scene's own frame), and the
    instance still plans."""
    from uamkit.campaign.families import CLUTTER, CLUTTER_KEEP_OUT_M
    from uamkit.pipeline import plan_task
    from uamkit.scenario import parse_scenario

    spec = load_spec("lightbulb", trials=2, mode="plan", obstacles=3)
    inst, _, _ = spec.instance(0)
    boxes = [o for o in inst.raw["obstacles"] if o["name"].startswith("clutter_")]
    assert len(boxes) == 3
    p = inst.params
    for k in range(3):
        for key, r in CLUTTER.items():
            assert r.low <= p[f"clutter_{k}_{key}"] <= r.high
    # distances are the same in the moved scene (a rigid motion)
    objects = [np.asarray(o["position"][:2]) for o in inst.raw["objects"]]
    start = inst.raw["robot"]["start"]
    objects.append(np.array([start["base_x"], start["base_y"]]))
    for b in boxes:
        xy = np.asarray(b["position"][:2])
        assert min(np.linalg.norm(xy - q) for q in objects) >= CLUTTER_KEEP_OUT_M - 1e-9
    assert spec.instance(1)[0].params != p
    assert plan_task(parse_scenario(inst.raw)).success


def test_without_a_terminal_progress_comes_as_timed_lines():
    """Not on a terminal (a log file, CI): a line at the start, then at most one per interval,
    and one when the last trial is in; the ETA counts only the trials run now (a resumed
    campaign's earlier ones took no time here)."""
    import io

    from uamkit.campaign.run import line_progress

    now = [100.0]
    out = io.StringIO()
    update = line_progress(out, every_s=30.0, clock=lambda: now[0])
    update(10, 50, 9)  # resumed: 10 trials already there
    for done in range(11, 51):
        now[0] += 2.0  # a trial every 2 s
        update(done, 50, done - 1)
    lines = out.getvalue().splitlines()
    assert lines[0] == "trials 10/50, success 90.0 %, 0 s so far"
    # then every 30 s (15 trials), and the last one
    assert [line.split(",")[0] for line in lines[1:]] == [
        "trials 25/50",
        "trials 40/50",
        "trials 50/50",
    ]
    assert lines[1] == "trials 25/50, success 96.0 %, 30 s so far, ETA 50 s"
    assert lines[-1] == "trials 50/50, success 98.0 %, 1 min 20 s so far"


WALLED = """
name = "walled"
[robot]
start = { base_z = 1.0 }
[[obstacles]]
name = "block"
box = [0.6, 0.6, 0.6]
position = [1.0, 0.0, 1.0]
[[steps]]
name = "fly over"
action = "goto"
base = { position = [1.0, 0.0, 1.0] }
"""


def test_an_instance_out_of_reach_is_drawn_again_counted_and_kept(tmp_path, monkeypatch):
    """A goto whose target lands inside a block in some draws: those instances are out of
    reach (the reach search finds no goal state), drawn again and counted, and each is kept
    as a scenario file that fails to plan; a trial of a reachable target never is. With
    ``redraw_out_of_reach = false`` the same trials fail instead."""
    import uamkit.planning.reach as reach

    monkeypatch.setattr(reach, "REACH_SAMPLES", 400)
    (tmp_path / "walled.toml").write_text(WALLED)
    vary = '"steps.fly over.base.position" = { uniform = [[0.0, 0.0, 1.0], [1.6, 0.0, 1.0]] }'
    for redraw in ("true", "false"):
        spec = tmp_path / f"spec_{redraw}.toml"
        spec.write_text(
            f'[campaign]\nscenario = "walled.toml"\ntrials = 6\nmode = "plan"\nseed = 1\n'
            f"redraw_out_of_reach = {redraw}\n[vary]\n{vary}\n"
        )
        out = tmp_path / f"out_{redraw}"
        assert main(["campaign", str(spec), "--out", str(out), "--workers", "0"]) == 0
        rows = pq.read_table(out / "trials.parquet").to_pylist()
        report = json.loads((out / "campaign.json").read_text())
        x = "p:steps.fly over.base.position[0]"
        inside = [r for r in rows if abs(r[x] - 1.0) < 0.3]
        if redraw == "false":
            assert inside and all(not r["plan_success"] for r in inside)
            assert report["out_of_reach"]["instances"] == 0
            continue
        assert not inside and all(r["plan_success"] for r in rows)
        dropped = [r for r in rows if r["out_of_reach"]]
        assert dropped and all("no goal state is clear" in r["out_of_reach_why"] for r in dropped)
        n = sum(r["out_of_reach"] for r in rows)
        assert report["out_of_reach"]["instances"] == n
        assert report["out_of_reach"]["planning_of_all_drawn"]["trials"] == len(rows) + n
        files = sorted((out / "out_of_reach").glob("*.toml"))
        assert len(files) == n == len(report["out_of_reach_files"])
        again = tmp_path / "again"
        assert main(["plan", str(files[0]), "--out", str(again)]) == 1


def test_a_redraw_setting_that_is_not_a_boolean_is_refused(tmp_path, capsys):
    spec = _spec(tmp_path, '"robot.start.base_z" = { uniform = [1, 2] }')
    spec.write_text(
        spec.read_text().replace("seed = 3\n", 'seed = 3\nredraw_out_of_reach = "yes"\n')
    )
    code = main(["campaign", str(spec), "--out", str(tmp_path / "out"), "--workers", "0"])
    err = capsys.readouterr().err
    assert code == 2 and "campaign.redraw_out_of_reach: expected true or false" in err, err
    assert not (tmp_path / "out").exists()


def test_a_retreat_out_of_reach_is_no_verdict_on_the_instance(monkeypatch):
    """A retreat's goal is made from where the motion before it ended (a choice of the
    planner's): that none reaches it does not make the instance out of reach."""
    import dataclasses
    from types import SimpleNamespace

    import uamkit.campaign.trial as trial_module
    from uamkit.bench.problems import PROBLEMS
    from uamkit.planning.reach import GoalReach

    monkeypatch.setattr(trial_module, "goal_reach", lambda p: GoalReach(p.name, False, 10, 3))
    problem = PROBLEMS["reach_over_wall"](None)
    retreat = dataclasses.replace(problem, goals_from_start=True)

    def plan_of(*problems):
        return SimpleNamespace(failed_step=SimpleNamespace(problems=problems, index=0, name="x"))

    assert trial_module.out_of_reach(plan_of(problem)) is not None
    assert trial_module.out_of_reach(plan_of(problem, retreat)) is None


def test_per_step_planning_counts_the_tasks_own_steps():
    """A planned trial got past each of its task's steps and no more; a failed one up to the
    step it failed at (which counts as a failure there)."""
    from uamkit.campaign.stats import summarize
    from uamkit.campaign.trial import _empty

    def row(failed, steps=6):
        return _empty(0) | {
            "success": failed is None,
            "plan_success": failed is None,
            "failed_step": failed,
            "failed_step_name": None if failed is None else f"step {failed}",
            "plan_failure": None if failed is None else "goal blocked",
            "steps": steps,
        }

    per_step = summarize([row(None), row(None), row(3)], "plan")["per_step_planning"]
    assert sorted(per_step, key=int) == [str(k) for k in range(6)]
    assert per_step["0"]["successes"] == 3 and per_step["3"]["successes"] == 2
    assert per_step["3"]["trials"] == 3 and per_step["5"]["trials"] == 2
    # records without the step count: as many steps as any trial failed at
    old = [dict(row(None), steps=None), row(3)]
    assert sorted(summarize(old, "plan")["per_step_planning"], key=int) == ["0", "1", "2", "3"]


@pytest.mark.slow
def test_the_cabinet_rule_excludes_only_what_the_reach_search_finds_out_of_reach():
    """The table 0.20 m from a low handle: no room (the full search names the table or the
    door); 0.45 m: near, but the search finds a state, so kept; a high handle: kept without
    a search (the generators pass above the table)."""
    from uamkit.campaign import families as F

    blocked = F.table_at_the_handle(0.35, 0.20)
    assert F.table_near_the_handle(blocked) and not F.room_at_the_handle(blocked)
    verdicts = F.handle_holdable(blocked)
    assert any(v.reachable is False for v in verdicts)
    assert all("table" in v.verdict() or "door" in v.verdict() for v in verdicts if not v.reachable)
    roomy = F.table_at_the_handle(0.35, 0.45)
    assert F.table_near_the_handle(roomy) and F.room_at_the_handle(roomy)
    high = F.table_at_the_handle(0.70, 0.20)
    assert not F.table_near_the_handle(high)


def test_a_family_rule_draws_again_and_counts_what_it_excluded():
    import dataclasses

    from uamkit.campaign.families import Rule

    seen = []

    def every_other(task):
        seen.append(task.name)
        return len(seen) % 2 == 0

    fam = dataclasses.replace(FAMILIES["drawer"], rules=(Rule("test", "every other", every_other),))
    inst = fam.sample(np.random.default_rng(3))
    plain = FAMILIES["drawer"].sample(np.random.default_rng(3))
    assert inst.ruled_out == 1 and inst.redraws > plain.redraws
    assert inst.raw != plain.raw  # the first sensible draw was excluded


def test_the_campaign_tutorial_states_every_familys_ranges_and_rules():
    """Each family's own parameters (a family built on another lists what it adds) and rules
    are rows of the tutorial's tables, with the family's own words for why."""
    from pathlib import Path

    from uamkit.campaign.families import CABINET, DRAWER, describe, describe_rules

    page = (Path(__file__).resolve().parents[1] / "docs/tutorials/campaign.md").read_text()
    lines = page.splitlines()
    inherited = {"cabinet_points": CABINET, "drawer_anywhere": DRAWER}
    for name, fam in FAMILIES.items():
        base = inherited.get(name, {})
        for row in describe(fam):
            if row["parameter"] in base:
                continue
            assert any(
                line.startswith(f"| `{row['parameter']}` |") and line.endswith(f"| {row['why']} |")
                for line in lines
            ), (name, row["parameter"])
        for rule in describe_rules(fam):
            assert f"| {rule['rule']} | {rule['why']} |" in page, (name, rule["rule"])


def test_a_campaign_states_what_it_ran_on_as_it_started(tmp_path, monkeypatch):
    """``campaign.json``'s ``made_with`` is read as the campaign starts (a commit made while it
    runs is not the code its workers loaded)."""
    import itertools

    import uamkit.campaign.run as run

    readings = itertools.count()
    monkeypatch.setattr(run, "provenance", lambda: {"uamkit": "x", "commit": next(readings)})
    spec = _spec(tmp_path, '"steps.fly up.base.position" = { uniform = [[0, 0, 1], [0, 0, 2]] }', 2)
    out = tmp_path / "out"
    assert main(["campaign", str(spec), "--out", str(out), "--workers", "0"]) == 0
    assert json.loads((out / "campaign.json").read_text())["made_with"]["commit"] == 0


def test_a_result_made_with_uncommitted_source_says_so(monkeypatch):
    """The commit a result names carries ``+modified`` where git finds the package's source
    changed since it (``git diff --quiet`` exits 1), the bare commit where not, none outside a
    checkout; the words name it as they are."""
    import subprocess

    import uamkit.io as io

    def git(changed: int, head: int = 0):
        def run(args, **kwargs):
            if "rev-parse" in args:
                return subprocess.CompletedProcess(args, head, "abc1234\n", "")
            return subprocess.CompletedProcess(args, changed, "", "")

        return run

    monkeypatch.setattr(io.subprocess, "run", git(1))
    assert io.provenance()["commit"] == "abc1234+modified"
    assert " at abc1234+modified, " in io.provenance_line()
    monkeypatch.setattr(io.subprocess, "run", git(0))
    assert io.provenance()["commit"] == "abc1234"
    monkeypatch.setattr(io.subprocess, "run", git(0, head=128))
    assert io.provenance()["commit"] is None


def test_a_campaign_replans_in_flight_where_its_conditions_say_so():
    """`[conditions] replan_hz` (and the other replan_* settings) reach every trial's [sim], as
    the trial's failure file would hold it; without them a trial flies as [sim]'s defaults."""
    from uamkit.campaign.spec import spec_from_doc
    from uamkit.campaign.trial import instance_scenario
    from uamkit.scenario import parse_scenario

    doc = {"campaign": {"family": "drawer", "mode": "fly"}, "conditions": {"preset": "moderate"}}
    for given, hz, latency in (({}, 0.0, 0.1), ({"replan_hz": 5, "replan_latency_s": 0.2}, 5, 0.2)):
        spec = spec_from_doc({**doc, "conditions": {**doc["conditions"], **given}})
        inst, conditions, seed = spec.instance(3)
        sim = parse_scenario(instance_scenario(inst, conditions, seed)).sim
        assert (sim.replan_hz, sim.replan_latency_s) == (hz, latency)
        assert sim.wind.mean_m_s == (2.0, 0.0, 0.0)  # the preset's world kept
