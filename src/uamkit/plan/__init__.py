"""The plan contract between planning and flight: typed plans and ``plan.json``.

``uamkit.tasks`` produces a :class:`Plan`; ``uamkit.sim`` (and anything else that flies or
shows a plan) consumes one. They meet here and nowhere else.
"""

from uamkit.plan.io import PLAN_FORMAT, plan_from_dict, plan_to_dict, read_plan, write_plan_json
from uamkit.plan.types import (
    ArticulatedAttachment,
    Attachment,
    CarriedAttachment,
    GripperEvent,
    ObjectState,
    Plan,
    PlanContractError,
    PlanStep,
    Seat,
    Segment,
    SegmentStats,
)

__all__ = [
    "PLAN_FORMAT",
    "ArticulatedAttachment",
    "Attachment",
    "CarriedAttachment",
    "GripperEvent",
    "ObjectState",
    "Plan",
    "PlanContractError",
    "PlanStep",
    "Seat",
    "Segment",
    "SegmentStats",
    "plan_from_dict",
    "plan_to_dict",
    "read_plan",
    "write_plan_json",
]
