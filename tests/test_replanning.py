"""Replanning in flight (:mod:`uamkit.sim.replanning`): a replan joins the reference without a
jump and keeps the segment's end and timing; one that does not verify, or comes late, is not
used; a flight that replans is the same under a seed and says what it did."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

from uamkit.errors import PlanningError
from uamkit.pipeline import planning_problems, simulate_plan
from uamkit.planning.margins import widened
from uamkit.planning.solver import verify_problem
from uamkit.scenario import load_scenario
from uamkit.sim.clearance import flight_clearance
from uamkit.sim.config import SimConfig
from uamkit.sim.disturbances import Gust
from uamkit.sim.reference import HOLD_S, Reference
from uamkit.sim.replanning import (
    MIN_REMAINING_S,
    REWRITE_AHEAD_S,
    REWRITE_CHUNK_S,
    Replanner,
)

DT = 0.01
SETTINGS = SimConfig(
    replan_hz=5.0, replan_latency_s=0.1, replan_blend_s=0.3, replan_margin_gain=1.0
)


@pytest.fixture(scope="module")
def drawer(shipped):
    return shipped["drawer"][0]


def _replanner(planned, clock=None, config=SETTINGS):
    reference = Reference(planned.plan, HOLD_S)
    refs = reference.sample(np.arange(0.0, reference.duration, DT))
    problems = planning_problems(planned)
    rp = Replanner(reference, problems, config, planned.plan.robot_joints, clock)
    return reference, refs, rp


def _moment(rp: Replanner, refs) -> tuple[int, float, int]:
    """A row in the longest segment that replans, a second into its motion."""
    j = max(
        (k for k, s in enumerate(rp.segments) if s.replans),
        key=lambda k: rp.segments[k].ref.duration,
    )
    ref = rp.segments[j].ref
    assert ref.duration > 1.0 + SETTINGS.replan_latency_s + MIN_REMAINING_S
    row = int(np.searchsorted(refs.t, ref.t0 + 1.0))
    return j, float(refs.t[row]), row


def _copy(refs):
    return {k: np.array(getattr(refs, k)) for k in ("p", "v", "a", "R", "w", "dw", "q", "qd")}


def test_a_replan_joins_the_reference_without_a_jump_and_keeps_its_end(drawer):
    """Pushed 2 cm off, the rest of the segment is replanned 2 cm wider of the obstacles: its
    samples are rewritten as the flight comes near them (the same as all at once); the
    reference before the splice time and after the segment's hold is untouched; at the splice
    it is continuous in position, velocity and acceleration (its derivatives are the
    position's, by finite differences); the segment ends where it did; the new rest verifies
    at the wider margin."""
    _, refs, rp = _replanner(drawer)
    j, t, row = _moment(rp, refs)
    before = _copy(refs)
    seg = rp.segments[j]
    previous, old_end = seg.path, seg.X[-1].copy()
    pushed = refs.q[row, :3] + np.array([0.02, 0.0, 0.0])
    assert rp.tick(t, pushed, refs, row)
    assert rp.stats.used == 1 and rp.stats.requested == 1
    t_s = t + SETTINGS.replan_latency_s
    # the samples are rewritten as the flight comes near them: none yet this far ahead
    np.testing.assert_array_equal(refs.q, before["q"])
    for r in range(row + 1, len(refs.t)):  # the flight goes on, tick by tick
        if rp.stale is not None and rp.stale[1] < refs.t[r] + REWRITE_AHEAD_S:
            rp._rewrite(refs, float(refs.t[r]) + REWRITE_CHUNK_S)
    lazy = _copy(refs)
    rp.stale = (j, t_s)
    rp.flush(refs)  # the same, all at once
    for key, value in lazy.items():
        np.testing.assert_array_equal(getattr(refs, key), value)
    changed = np.any(refs.q != before["q"], axis=1)
    assert np.all(refs.t[changed] >= t_s - 1e-9) and np.any(changed)
    hold = (refs.segment == j) & (refs.t >= seg.ref.t0 + seg.ref.duration)
    np.testing.assert_allclose(refs.q[hold], before["q"][hold], atol=1e-9)
    later = refs.segment > j
    for key, value in before.items():
        np.testing.assert_array_equal(getattr(refs, key)[later], value[later])
    # continuity at the splice and derivatives consistent through the blend
    tau_s = t_s - seg.ref.t0
    for a, b in zip(seg.path(np.array([tau_s])), previous(np.array([tau_s])), strict=True):
        np.testing.assert_allclose(a, b, atol=1e-9)
    ts = tau_s + np.linspace(0.01, SETTINGS.replan_blend_s + 0.2, 40)
    h = 1e-5
    _, qd, qdd = seg.path(ts)
    (qp, qdp, _), (qm, qdm, _) = seg.path(ts + h), seg.path(ts - h)
    np.testing.assert_allclose(qd, (qp - qm) / (2 * h), atol=1e-5)
    np.testing.assert_allclose(qdd, (qdp - qdm) / (2 * h), atol=1e-4)
    # the new rest is what was verified, at the margin the push asked for
    problem = rp.solver.problems[j]
    assert rp.stats.margins[0] == pytest.approx(problem.options.safety_distance_m + 0.02)
    rest = widened(problem, rp.stats.margins[0], seg.X[0], seg.X[-1], len(seg.X))
    assert verify_problem(rest, seg.X).ok
    np.testing.assert_allclose(seg.X[-1], old_end, atol=1e-12)  # the next segment starts there


def test_a_replan_that_does_not_verify_is_not_used(drawer, monkeypatch):
    """A replan the planner refuses, and one the independent verifier refuses (an arm joint
    far beyond its limit in the middle of it), leave the reference as it was, counted."""
    import uamkit.planning.margins as margins  # where the rest is re-optimized

    def refused(problem, warm):
        raise PlanningError("did not verify")

    _, refs, rp = _replanner(drawer)
    _, t, row = _moment(rp, refs)
    before = _copy(refs)
    monkeypatch.setattr(margins, "replan", refused)
    assert not rp.tick(t, refs.q[row, :3], refs, row)
    assert rp.stats.rejected == 1 and rp.stats.used == 0

    class Result:
        iterations = 1

        def __init__(self, X):
            self.trajectory = X

    def moved(problem, warm):
        X = np.array(warm)
        X[len(X) // 2, 6] = 10.0
        return Result(X)

    monkeypatch.setattr(margins, "replan", moved)
    rp.busy_until = rp.next_t = -1.0
    assert not rp.tick(t, refs.q[row, :3], refs, row)
    assert rp.stats.rejected == 2 and "its end held" in rp.stats.reasons[-1]
    for key, value in before.items():
        np.testing.assert_array_equal(getattr(refs, key), value)


def test_a_platform_measured_inside_its_clearance_replans_at_once(drawer):
    """With the clearance trigger on and the period not due: on its reference the platform
    keeps the plan's clearance and nothing replans, nor where a push leaves it within the
    threshold; pushed in further, a replan begins at once, counted as the clearance's, with
    the shortfall the verifier's own distances give (the safety distance less the closest
    pair's) and the margin of the push; a solver that measures no clearance refuses it."""
    config = dataclasses.replace(SETTINGS, replan_clearance_m=0.003)
    _, refs, rp = _replanner(drawer, config=config)
    j, t, row = _moment(rp, refs)
    rp.next_t = np.inf  # the period never falls due
    problem = rp.solver.problems[j]
    q = refs.q[row].copy()
    assert rp.solver.shortfall(j, q) == 0.0
    assert not rp.tick(t, q[:3], refs, row, q) and rp.stats.requested == 0
    pushes = [s * e * m for m in (0.01, 0.02, 0.03) for e in np.eye(3) for s in (1.0, -1.0)]
    short = {tuple(d): rp.solver.shortfall(j, np.r_[q[:3] + d, q[3:]]) for d in pushes}
    near = next(d for d in pushes if 0.0 < short[tuple(d)] < 0.003)
    far = next(d for d in pushes if short[tuple(d)] > 0.005)
    # inside the clearance, by less than the threshold
    assert not rp.tick(t, q[:3] + near, refs, row, np.r_[q[:3] + near, q[3:]])
    pushed = np.r_[q[:3] + far, q[3:]]
    report = verify_problem(problem, np.stack([pushed, pushed]))  # coal's distances, apart
    expected = problem.options.safety_distance_m - report.min_clearance_m
    assert frozenset(report.min_clearance_pair.split(" / ")) not in problem.pair_safety
    assert rp.solver.shortfall(j, pushed) == pytest.approx(expected, abs=1e-9)
    assert rp.tick(t, pushed[:3], refs, row, pushed)
    s = rp.stats
    assert (s.requested, s.used, s.clearance_triggered, s.triggered) == (1, 1, 1, 0)
    assert s.shortfall_m == [pytest.approx(expected, abs=1e-9)]
    worst = max(float(np.linalg.norm(d)) for d in (near, far))  # the last second's
    margin = problem.options.safety_distance_m + config.replan_margin_gain * worst
    assert s.margins[0] == pytest.approx(margin)

    class Blind:  # a solver with no clearance to measure (a rig's)
        replannable, safety_m = rp.solver.replannable, rp.solver.safety_m

        def submit(self, job): ...

        def poll(self): ...

        def busy(self):
            return False

    reference = Reference(drawer.plan, HOLD_S)
    with pytest.raises(PlanningError, match="replan_clearance_m"):
        Replanner(reference, Blind(), config, drawer.plan.robot_joints)
    assert not Replanner(reference, Blind(), SETTINGS, drawer.plan.robot_joints).checks_clearance


def test_a_late_replan_is_dropped(drawer):
    """On a clock where each reading is a second after the last, every replan takes longer
    than its latency: none is used, the reference flies on as it was."""
    clock = itertools.count(0.0, 1.0).__next__
    _, refs, rp = _replanner(drawer, clock=clock)
    _, t, row = _moment(rp, refs)
    before = _copy(refs)
    assert not rp.tick(t, refs.q[row, :3], refs, row)
    assert rp.stats.late == 1 and rp.stats.used == 0
    np.testing.assert_array_equal(refs.q, before["q"])


def test_a_flight_that_replans_is_the_same_under_a_seed_and_says_what_it_did(drawer):
    """The drawer flown in the paper's world with replanning at 5 Hz: twice the same to the
    bit, the task done, replans counted in the summary; a saved plan (no planning problems)
    flies as made and says why."""
    scenario = load_scenario("drawer")
    cfg = dataclasses.replace(scenario.sim, replan_hz=5.0, seed=1)
    a = simulate_plan(drawer, scenario, cfg)
    b = simulate_plan(drawer, scenario, cfg)
    np.testing.assert_array_equal(a.result.final_qpos, b.result.final_qpos)
    s = a.summary["replanning"]
    assert a.summary["success"] and s["on"] and s["used"] > 10
    assert s["used"] + s["rejected"] + s["late"] == s["requested"]
    saved = simulate_plan(drawer.plan, scenario, cfg).summary["replanning"]
    assert saved["on"] is False and "saved plan" in saved["why"]


def test_a_gust_into_a_segment_is_answered_by_a_replan_that_gives_back_clearance(drawer):
    """The drawer's approach to the toy passes over the table's edge, its fingers 25 mm above it
    midway (the ends of the motion further off). A 3 m/s downward gust over that closest
    approach, in still air otherwise: the fixed plan loses most of its clearance; replanned at
    5 Hz with the margin of the tracking error (``replan_margin_gain`` 1), the rest of the
    approach is widened as the gust pushes (the replans' margins above the plan's safety
    distance by more than in the calm) and the flight gives back at least 40 % of what the
    fixed plan lost, to the same pair."""
    scenario = load_scenario("drawer")
    calm = SimConfig.preset("ideal", seed=0, allocator=scenario.sim.allocator)
    calm = dataclasses.replace(calm, wind=dataclasses.replace(calm.wind, drag=True))
    problems = planning_problems(drawer)
    j = next(k for k, s in enumerate(drawer.plan.segments()) if s.name.endswith("toy: approach"))

    def fly(cfg):
        run = simulate_plan(drawer, scenario, cfg)
        r = run.result
        rows = r.log.segment == j
        return flight_clearance(r.world, r.log.t[rows], r.qpos[rows]), run.summary["replanning"]

    kept, _ = fly(calm)
    assert 0.02 < kept.min_m < 0.03 and kept.scene.startswith("table")
    gust = Gust(kept.t_s - 1.0, 2.0, (0.0, 0.0, -3.0))  # its peak at the closest approach
    gusty = dataclasses.replace(calm, wind=dataclasses.replace(calm.wind, gusts=(gust,)))
    replanning = {"replan_hz": 5.0, "replan_margin_gain": 1.0}
    fixed, _ = fly(gusty)
    _, calm_replans = fly(dataclasses.replace(calm, **replanning))
    answered, replans = fly(dataclasses.replace(gusty, **replanning))
    lost = kept.min_m - fixed.min_m
    assert lost > 0.01  # the gust takes a centimetre or more from the fixed plan
    assert answered.min_m - fixed.min_m > 0.4 * lost, (kept.min_m, fixed.min_m, answered.min_m)
    assert answered.robot == fixed.robot and answered.scene == fixed.scene
    safety = problems[j].options.safety_distance_m
    assert replans["used"] > 10
    assert replans["margin_m_max"] > max(calm_replans["margin_m_max"], safety) + 0.005


def test_replanning_settings_are_refused_outside_their_bounds():
    """A blend as long as the shortest rest a segment replans is refused (it would not end
    inside the segment), as are a negative margin gain and a negative clearance trigger."""
    from uamkit.errors import ParameterError

    with pytest.raises(ParameterError, match="replan_blend_s"):
        SimConfig(replan_blend_s=MIN_REMAINING_S)
    with pytest.raises(ParameterError, match="replan_margin_gain"):
        SimConfig(replan_margin_gain=-1.0)
    with pytest.raises(ParameterError, match="replan_clearance_m"):
        SimConfig(replan_clearance_m=-0.001)


def test_bench_inflight_flies_each_task_with_and_without_replanning(capsys, monkeypatch):
    """`uamkit bench inflight`: per task and preset, the flights without replanning and with
    it, side by side, with the keys it promises, and what it ran on as it started (not as it
    ended); an unknown preset exits 2."""
    import json

    import uamkit.cli.bench as bench
    from uamkit.cli.main import main

    readings = itertools.count()
    monkeypatch.setattr(bench, "provenance", lambda: {"uamkit": "x", "commit": next(readings)})

    assert main(["bench", "inflight", "--presets", "ideal", "--seeds", "1", "--tasks",
                 "lightbulb", "--json"]) == 0  # fmt: skip
    captured = capsys.readouterr()
    report = json.loads(captured.out)
    # each flight's verdict on standard error as it comes (not only on a terminal)
    assert "lightbulb ideal seed 0 replanning on: " in captured.err, captured.err
    entry = report["tasks"]["lightbulb"]["ideal"]
    for mode in ("off", "on"):
        assert entry[mode]["runs"] == 1 and entry[mode]["successes"] == 1
        assert {"clearance_m_median", "failures", "replans_used"} <= set(entry[mode])
        assert entry[mode]["replans_by_clearance"] == 0  # the trigger off by default
    assert report["clearance_trigger_m"] == 0.0
    assert entry["off"]["replans_used"] == 0 < entry["on"]["replans_used"]
    assert report["made_with"]["commit"] == 0  # read as it started
    assert main(["bench", "inflight", "--presets", "nowhere", "--seeds", "1"]) == 2
    assert "presets of ideal" in capsys.readouterr().err


def test_bench_inflight_plans_with_wider_margins_or_says_where_not(capsys):
    """`--widen-margin M`: every step's safety distance M wider before planning (the scenario
    otherwise as it was); the light bulb does not plan 10 mm wider (its socket's approach), and
    the report says at which step and why instead of flying; out of [0, 0.1] m exits 2, as do
    `--clearance-trigger` and `--world-margin` (every step's world_margin_m) out of theirs."""
    import json

    from uamkit.bench.inflight import widened
    from uamkit.cli.main import main

    scenario = load_scenario("lightbulb")
    wider = widened(scenario, 0.01)
    for a, b in zip(scenario.task.steps, wider.task.steps, strict=True):
        assert b.planner.safety_distance_m == pytest.approx(a.planner.safety_distance_m + 0.01)
        others = [f.name for f in dataclasses.fields(a) if f.name != "planner"]
        assert all(getattr(a, k) is getattr(b, k) for k in others)
    assert main(["bench", "inflight", "--presets", "ideal", "--seeds", "1", "--tasks",
                 "lightbulb", "--widen-margin", "0.01", "--json"]) == 0  # fmt: skip
    report = json.loads(capsys.readouterr().out)
    assert report["tasks"] == {} and report["widen_margin_m"] == 0.01
    assert report["not_planned"]["lightbulb"].startswith("step '")
    assert main(["bench", "inflight", "--widen-margin", "0.5"]) == 2
    assert "--widen-margin" in capsys.readouterr().err
    assert main(["bench", "inflight", "--clearance-trigger", "-0.01"]) == 2
    assert "--clearance-trigger" in capsys.readouterr().err
    # the world's margin: every step's world_margin_m set, its safety distance as it was
    world = widened(scenario, 0.0, 0.01)
    for a, b in zip(scenario.task.steps, world.task.steps, strict=True):
        assert b.planner.world_margin_m == 0.01 and a.planner.world_margin_m == 0.0
        assert b.planner.safety_distance_m == a.planner.safety_distance_m
    assert main(["bench", "inflight", "--world-margin", "0.2"]) == 2
    assert "--world-margin" in capsys.readouterr().err


def _job(rp: Replanner, refs, j: int, row: int, margin: float):
    """The job the replanner would submit at ``row`` for segment ``j``."""
    from uamkit.sim.replanning import RestJob

    seg = rp.segments[j]
    tau = float(refs.t[row]) - seg.ref.t0
    x_s = seg.path(np.array([tau]))[0][0]
    return RestJob(7, j, x_s, seg.X, 3.0, len(seg.X) - 3, margin)


def test_the_rigs_worker_answers_as_the_loop_itself_would(drawer):
    """The process beside the rig's loop (`uamkit.rig.replan.RemoteSolver`) plans the scenario
    again, says which segments replan as the simulator's solver does, answers a job with the
    same verified rest, and answers only the last job asked (an older answer is dropped)."""
    import time

    from uamkit.rig.replan import RemoteSolver
    from uamkit.sim.replanning import LocalSolver

    _, refs, rp = _replanner(drawer)
    j, _, row = _moment(rp, refs)
    local = rp.solver
    assert isinstance(local, LocalSolver)
    job = _job(rp, refs, j, row, 0.03)
    local.submit(job)
    expected = local.poll()
    assert expected is not None and expected.X is not None and local.poll() is None
    remote = RemoteSolver(drawer.plan)
    try:
        assert remote.ready(timeout_s=240.0) is None
        assert remote.replannable == local.replannable
        assert remote.safety_m == pytest.approx(local.safety_m)
        remote.submit(dataclasses.replace(job, id=1))
        remote.submit(job)  # the one the loop waits for now
        deadline = time.monotonic() + 120.0
        answer = None
        while answer is None and time.monotonic() < deadline:
            answer = remote.poll()
            time.sleep(0.01)
        assert answer is not None and answer.id == job.id
        np.testing.assert_allclose(answer.X, expected.X, atol=1e-9)
        assert remote.poll() is None  # the older job's answer was dropped
    finally:
        remote.close()
    assert not remote.process.is_alive()


def test_the_rigs_worker_refuses_a_plan_its_scenario_no_longer_makes(drawer):
    """A plan whose waypoints are not what its scenario plans now (here, one moved 1 mm) is
    not replanned: the worker says where they differ, for the pre-flight check."""
    from uamkit.rig.replan import RemoteSolver, plans_alike

    plan = drawer.plan
    moved = [np.asarray(s.waypoints, dtype=float) for st in plan.steps for s in st.segments]
    again = [x.copy() for x in moved]
    again[2][3, 0] += 0.001
    assert plans_alike(moved, moved) is None
    assert "segment 2" in plans_alike(moved, again)
    assert "segments planned again" in plans_alike(moved, again[:-1])
    step = plan.steps[0]
    seg = step.segments[0]
    bent = np.array(seg.waypoints, dtype=float)
    bent[1, 0] += 0.001
    steps = (
        dataclasses.replace(step, segments=(dataclasses.replace(seg, waypoints=bent),
                                            *step.segments[1:])),
        *plan.steps[1:],
    )  # fmt: skip
    remote = RemoteSolver(dataclasses.replace(plan, steps=steps))
    try:
        why = remote.ready(timeout_s=240.0)
    finally:
        remote.close()
    assert why is not None and "now plans otherwise" in why and "segment 0" in why


def test_an_articulation_replans_on_its_chain_from_a_waypoint(drawer):
    """Not unless asked (`replan_articulations`); asked, pushed 1 cm off while closing the drawer (the chain closed through the drawer's joint):
    the rest starts at the plan's next waypoint at or after the latency (a state on the chain),
    keeps the chain closed and the drawer's joint at its goal at the end, verifies at the wider
    margin (the drawer's own pairs against the world at their planned distance), and joins
    the reference without a jump."""
    from uamkit.sim.replanning import path_time

    _, refs, rp = _replanner(drawer)
    assert not any(s.replans for s in rp.segments if s.articulated)  # not unless asked
    _, refs, rp = _replanner(
        drawer, config=dataclasses.replace(SETTINGS, replan_articulations=True)
    )
    j = next(k for k, s in enumerate(rp.segments) if s.articulated and "close" in s.ref.name)
    seg = rp.segments[j]
    W0, previous = seg.W.copy(), seg.path
    assert W0.shape[1] == len(drawer.plan.robot_joints) + 1  # the drawer's joint last
    row = int(np.searchsorted(refs.t, seg.ref.t0 + 1.0))
    t = float(refs.t[row])
    assert rp.tick(t, refs.q[row, :3] + np.array([0.01, 0.0, 0.0]), refs, row)
    k = len(W0) - len(seg.W)  # the rest began at waypoint k of the plan
    np.testing.assert_allclose(seg.W[0], W0[k], atol=1e-12)
    np.testing.assert_allclose(seg.W[-1], W0[-1], atol=1e-12)
    tau_s = path_time(seg.ref.path, float(seg.knots[0]))
    assert t + SETTINGS.replan_latency_s <= seg.ref.t0 + tau_s + 1e-9
    assert seg.ref.t0 + tau_s < t + SETTINGS.replan_latency_s + seg.ref.duration / 10
    for a, b in zip(seg.path(np.array([tau_s])), previous(np.array([tau_s])), strict=True):
        np.testing.assert_allclose(a, b, atol=1e-9)
    problem = rp.solver.problems[j]
    rest = widened(problem, rp.stats.margins[0], seg.W[0], seg.W[-1], len(seg.W))
    report = verify_problem(rest, seg.W)
    assert report.ok and report.max_chain_error < 3e-3
    assert rp.stats.margins[0] == pytest.approx(problem.options.safety_distance_m + 0.01)


def test_uamkit_run_replans_what_it_has_just_planned(tmp_path, capsys):
    """`uamkit run` flies the task plan it has just made, with each segment's planning problem:
    a scenario's ``replan_hz`` replans (a saved plan, `uamkit simulate`, is flown as made)."""
    import json

    from uamkit.cli.main import main
    from uamkit.scenario import scenario_path

    text = scenario_path("drawer").read_text()
    assert "[sim]" not in text
    scenario = tmp_path / "drawer.toml"
    scenario.write_text(text + "\n[sim]\nreplan_hz = 1.0\n")
    assert main(["run", str(scenario), "--out", str(tmp_path / "run")]) == 0
    replanning = json.loads((tmp_path / "run" / "summary.json").read_text())["sim"]["replanning"]
    assert replanning["on"] and replanning["used"] > 0, replanning
    assert main(["simulate", str(tmp_path / "run"), "--out", str(tmp_path / "again")]) == 0
    again = json.loads((tmp_path / "again" / "summary.json").read_text())["sim"]["replanning"]
    assert not again["on"] and "saved plan" in again["why"], again


def test_no_replan_is_spliced_just_before_the_gripper_closes_or_opens(drawer):
    """A segment whose motion ends where the gripper acts (a closing at its end, an opening at
    the start of the next) is not replanned within MIN_BEFORE_GRIPPER_S of that end, where
    another segment still would be (down to MIN_REMAINING_S)."""
    from uamkit.sim.replanning import MIN_BEFORE_GRIPPER_S

    _, _, rp = _replanner(drawer)
    # the approaches close on what they reach; the drawer's opening and the toy's carry end
    # where the next segment opens the gripper; the retreats and the closing end free
    assert [s.grips for s in rp.segments] == [True, True, False, True, True, False, True, False]
    gripping = [s for s in rp.segments if s.replans and s.grips]
    assert gripping  # the approaches to the drawer's handle and to the toy
    seg = gripping[0]
    t_s = seg.ref.t0 + seg.ref.duration - 0.5 * (MIN_REMAINING_S + MIN_BEFORE_GRIPPER_S)
    assert rp._rest(seg, t_s) is None
    seg.grips = False
    assert rp._rest(seg, t_s) is not None
