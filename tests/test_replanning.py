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
from uamkit.planning.solver import verify_problem
from uamkit.scenario import load_scenario
from uamkit.sim.config import SimConfig
from uamkit.sim.reference import HOLD_S, Reference
from uamkit.sim.replanning import MIN_REMAINING_S, Replanner, widened

DT = 0.01
SETTINGS = SimConfig(
    replan_hz=5.0, replan_latency_s=0.1, replan_blend_s=0.3, replan_margin_gain=1.0
)


@pytest.fixture(scope="module")
def drawer(shipped):
    return shipped["drawer"][0]


def _replanner(planned, clock=None):
    reference = Reference(planned.plan, HOLD_S)
    refs = reference.sample(np.arange(0.0, reference.duration, DT))
    problems = planning_problems(planned)
    rp = Replanner(reference, problems, SETTINGS, planned.plan.robot_joints, clock)
    return reference, refs, rp


def _moment(rp: Replanner, refs) -> tuple[int, float, int]:
    """A row in the longest segment that replans, a second into its motion."""
    j = max(
        (k for k, s in enumerate(rp.segments) if s.problem is not None),
        key=lambda k: rp.segments[k].ref.duration,
    )
    ref = rp.segments[j].ref
    assert ref.duration > 1.0 + SETTINGS.replan_latency_s + MIN_REMAINING_S
    row = int(np.searchsorted(refs.t, ref.t0 + 1.0))
    return j, float(refs.t[row]), row


def _copy(refs):
    return {k: np.array(getattr(refs, k)) for k in ("p", "v", "a", "R", "w", "dw", "q", "qd")}


def test_a_replan_joins_the_reference_without_a_jump_and_keeps_its_end(drawer):
    """Pushed 2 cm off, the rest of the segment is replanned 2 cm wider of the obstacles: the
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
    assert rp.stats.margins[0] == pytest.approx(seg.problem.options.safety_distance_m + 0.02)
    rest = widened(seg.problem, rp.stats.margins[0], seg.X[0], seg.X[-1], len(seg.X))
    assert verify_problem(rest, seg.X).ok
    np.testing.assert_allclose(seg.X[-1], old_end, atol=1e-12)  # the next segment starts there


def test_a_replan_that_does_not_verify_is_not_used(drawer, monkeypatch):
    """A replan the planner refuses, and one the independent verifier refuses (an arm joint
    far beyond its limit in the middle of it), leave the reference as it was, counted."""
    import uamkit.sim.replanning as replanning

    def refused(problem, warm):
        raise PlanningError("did not verify")

    _, refs, rp = _replanner(drawer)
    _, t, row = _moment(rp, refs)
    before = _copy(refs)
    monkeypatch.setattr(replanning, "replan", refused)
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

    monkeypatch.setattr(replanning, "replan", moved)
    rp.busy_until = rp.next_t = -1.0
    assert not rp.tick(t, refs.q[row, :3], refs, row)
    assert rp.stats.rejected == 2 and "its end held" in rp.stats.reasons[-1]
    for key, value in before.items():
        np.testing.assert_array_equal(getattr(refs, key), value)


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


def test_replanning_settings_are_refused_outside_their_bounds():
    """A blend as long as the shortest rest a segment replans is refused (it would not end
    inside the segment), as is a negative margin gain."""
    from uamkit.errors import ParameterError

    with pytest.raises(ParameterError, match="replan_blend_s"):
        SimConfig(replan_blend_s=MIN_REMAINING_S)
    with pytest.raises(ParameterError, match="replan_margin_gain"):
        SimConfig(replan_margin_gain=-1.0)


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
    report = json.loads(capsys.readouterr().out)
    entry = report["tasks"]["lightbulb"]["ideal"]
    for mode in ("off", "on"):
        assert entry[mode]["runs"] == 1 and entry[mode]["successes"] == 1
        assert {"clearance_m_median", "failures", "replans_used"} <= set(entry[mode])
    assert entry["off"]["replans_used"] == 0 < entry["on"]["replans_used"]
    assert report["made_with"]["commit"] == 0  # read as it started
    assert main(["bench", "inflight", "--presets", "nowhere", "--seeds", "1"]) == 2
    assert "presets of ideal" in capsys.readouterr().err
