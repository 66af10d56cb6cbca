"""The shipped tasks plan and fly as stored in ``tests/golden/`` (see ``tests/golden.py``;
``make golden`` regenerates the files when a change is meant to alter them)."""

from __future__ import annotations

import copy

import pytest

from golden import TASKS, differences, fingerprint, golden_document, read


@pytest.mark.parametrize("task", TASKS)
def test_the_shipped_task_plans_and_flies_as_stored(shipped, task):
    planned, result, summary = shipped[task]
    diff = differences(read(task), golden_document(planned.plan, summary, result))
    shown = "\n".join(diff[:20])
    assert not diff, (
        f"{task}: {len(diff)} differences from tests/golden/{task}.json.gz (regenerate with "
        f"`make golden` where the change is meant):\n{shown}"
    )


def test_a_moved_waypoint_or_a_changed_event_is_a_difference(shipped):
    """The comparison sees a waypoint moved by 50 micrometres, an event on another object and
    a segment less; it ignores wall-clock times, and the micrometre two CPUs' arithmetic differ
    by."""
    planned, result, summary = shipped["drawer"]
    doc = golden_document(planned.plan, summary, result)
    assert not differences(doc, copy.deepcopy(doc))
    moved = copy.deepcopy(doc)
    cpu = copy.deepcopy(doc)
    cpu["plan"]["steps"][1]["segments"][0]["waypoints"][3][0] += 1.5e-6
    assert not differences(doc, cpu)
    moved["plan"]["steps"][1]["segments"][0]["waypoints"][3][0] += 5e-5
    assert differences(doc, moved) == [
        f".plan.steps[1].segments[0].waypoints[3][0]: "
        f"{moved['plan']['steps'][1]['segments'][0]['waypoints'][3][0]!r}, "
        f"golden {doc['plan']['steps'][1]['segments'][0]['waypoints'][3][0]!r}"
    ]
    other = copy.deepcopy(doc)
    event = next(e for s in other["plan"]["steps"] for g in s["segments"] for e in g["events"])
    event["object"] = "elsewhere"
    assert len(differences(doc, other)) == 1 and "elsewhere" in differences(doc, other)[0]
    fewer = copy.deepcopy(doc)
    fewer["plan"]["steps"][0]["segments"].pop()
    assert "length" in differences(doc, fewer)[0]
    timed = fingerprint({"planning_time_s": 1.0, "wall_time_s": 2.0, "x": 0.123456789012345})
    assert timed == {"x": 0.123456789}
