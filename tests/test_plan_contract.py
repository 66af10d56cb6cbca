"""The plan contract: a plan survives plan.json unchanged, and a malformed one is refused with
the field named."""

from __future__ import annotations

import json

import numpy as np
import pytest

from uamkit.models.platform import default_platform
from uamkit.plan import (
    ArticulatedAttachment,
    CarriedAttachment,
    GripperEvent,
    ObjectState,
    Plan,
    PlanContractError,
    PlanStep,
    Seat,
    Segment,
    SegmentStats,
    plan_from_dict,
    plan_to_dict,
    read_plan,
    write_plan_json,
)
from uamkit.spatial import se3

JOINTS = default_platform().robot_joint_names


def _plan(rng: np.random.Generator) -> Plan:
    X = rng.normal(size=(5, len(JOINTS) + 1))
    names = (*JOINTS, "cabinet__drawer_joint")
    grasp = Segment(
        "grasp: approach",
        JOINTS,
        X[:, :-1],
        np.linspace(0, 2, 5),
        events=(GripperEvent("close", "end", "cabinet", "handle_grasp"),),
        stats=SegmentStats(7, 0.031, 1e-8),
    )
    pull = Segment(
        "open",
        names,
        X,
        np.linspace(0, 3, 5),
        ArticulatedAttachment("cabinet", "handle_grasp", se3((0.01, 0, 0.02), (0.1, 0.2, 0.3))),
        targets={("cabinet", "drawer_joint"): 0.3},
    )
    carry = Segment(
        "insert: retreat",
        JOINTS,
        X[:, :-1],
        np.linspace(0, 1, 5),
        CarriedAttachment("bulb", se3((0, 0, 0.05))),
        (GripperEvent("open", "start", "bulb", seat=Seat("socket", "receptacle", "tip", 0.01)),),
    )
    steps = (
        PlanStep(0, "grasp", "grasp", True, (grasp,), 0.2, ("gripper closed on cabinet",)),
        PlanStep(1, "open", "articulate", True, (pull, carry), 0.3),
    )
    objects = {"cabinet": ObjectState(se3((1, 0, 0.5), (0, 0, 0.4)), {"drawer_joint": 0.0})}
    final = {"cabinet": ObjectState(se3((1, 0, 0.5), (0, 0, 0.4)), {"drawer_joint": 0.3})}
    return Plan("test", JOINTS, steps, objects, final, True, 0.5, "/x/test.toml")


def test_a_plan_survives_plan_json_unchanged(tmp_path, rng):
    plan = _plan(rng)
    back = read_plan(write_plan_json(plan, tmp_path / "plan.json"))
    assert plan_to_dict(back) == plan_to_dict(plan)
    for a, b in zip(plan.segments(), back.segments(), strict=True):
        np.testing.assert_array_equal(a.waypoints, b.waypoints)
        assert a.events == b.events and a.stats == b.stats
        if a.attachment is not None:
            assert type(a.attachment) is type(b.attachment)
    X = next(iter(back.steps[1].segments)).attachment.X_tcp_link
    assert X.isApprox(plan.steps[1].segments[0].attachment.X_tcp_link, 1e-12)
    assert back.articulated_objects() == {"cabinet"}
    assert back.seats() == (("bulb", Seat("socket", "receptacle", "tip", 0.01)),)
    assert back.step_of_segments() == (0, 1, 1)
    assert back.joint_targets() == {("cabinet", "drawer_joint"): 0.3}


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (
            lambda d: d["steps"][0]["segments"][0].pop("time_s"),
            r"steps\[0\]\.segments\[0\]: missing 'time_s'",
        ),
        (lambda d: d["steps"][1]["segments"][0]["waypoints"][0].pop(), "waypoints"),
        (
            lambda d: d["objects_initial"]["cabinet"].update(quat_wxyz=[1, 1, 0, 0]),
            "not a unit quaternion",
        ),
        (
            lambda d: d["steps"][0]["segments"][0]["events"][0].update(action="squeeze"),
            "expected close or open",
        ),
        (
            lambda d: d["steps"][1]["segments"][0]["attachment"].update(kind="glued"),
            "unknown attachment 'glued'",
        ),
        (lambda d: d.update(robot_joints=["x"]), "are not the robot's"),
        (lambda d: d["objects_final"].clear(), "in only one of objects_initial and objects_final"),
        (lambda d: d["steps"][0]["segments"][0]["time_s"].reverse(), "non-decreasing"),
    ],
)
def test_a_malformed_plan_is_refused_with_the_field_named(rng, edit, message):
    doc = json.loads(json.dumps(plan_to_dict(_plan(rng))))
    edit(doc)
    with pytest.raises(PlanContractError, match=message):
        plan_from_dict(doc, "plan.json")


def test_a_failed_plan_cannot_be_flown(tmp_path, rng):
    plan = _plan(rng)
    failed = Plan(
        plan.scenario,
        plan.robot_joints,
        plan.steps,
        plan.objects_initial,
        plan.objects_final,
        False,
    )
    path = write_plan_json(failed, tmp_path / "plan.json")
    with pytest.raises(PlanContractError, match="did not succeed"):
        read_plan(path)
    assert read_plan(path, flyable=False).success is False


def test_closing_on_nothing_is_not_an_event():
    with pytest.raises(PlanContractError, match="names no link"):
        GripperEvent("close", "end", "cabinet")
