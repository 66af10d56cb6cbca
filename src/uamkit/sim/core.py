"""The closed loop's controller core: the remote PC's side of Fig. 3, one object for every
driver of it.

:class:`ControlCore` owns feedback linearization (:class:`~uamkit.control.vehicle.
FlightController`), the control allocation, the grasp-offset compensation, the plan's gripper
events in time and the gripper's targets, and the payload fed forward. The simulator's loop
(:mod:`uamkit.sim.loop`) and the real-time remote PC (``uamkit fly``, :mod:`uamkit.rig.fly`,
against the hardware or the twin) drive the same core: each gives it a measurement and takes
the commands, and tells it what the gripper closed on. What differs between them lies outside
it: where the measurement comes from (the simulator's motion capture or a NatNet stream), who
plays the quadcopters' and the arm's own loops (the simulator's stand-ins, the twin's, or the
firmware and the servos) and where the payload's inertia comes from (the simulator's weld or
the object's model).

Two small pieces are shared with the plant side too: :class:`GripperTargets` (where the servo
is sent, and the threshold the twin reads a servo goal by) and :class:`GripperSchedule` (the
plan's events at their times).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from uamkit.control.allocation import ALLOCATORS, AllocationResult
from uamkit.control.grasp import GraspCompensation
from uamkit.control.vehicle import FlightController, FlightReference
from uamkit.models.platform import PlatformModel
from uamkit.plan import GripperEvent
from uamkit.sim.events import schedule
from uamkit.sim.reference import FlightSamples, Reference

CLOSED_SHARE = 0.5  # the gripper is sent to this share of the smallest opening it grips


@dataclass(frozen=True)
class GripperTargets:
    """Where the gripper's servo is sent (its half-opening, m): open as the plan starts, closed
    to :data:`CLOSED_SHARE` of the smallest opening the gripper grips (it stops on the object
    before that)."""

    open_m: float
    closed_m: float

    @classmethod
    def of(cls, platform: PlatformModel, open_m: float) -> GripperTargets:
        return cls(float(open_m), CLOSED_SHARE * platform.params.arm.gripper.opening_min_m)

    def for_action(self, action: str) -> float:
        """The target after an event of ``action`` ("close" or "open")."""
        return self.closed_m if action == "close" else self.open_m

    @property
    def threshold_m(self) -> float:
        """Midway between the two: a servo sent below it is closing, above it opening."""
        return 0.5 * (self.open_m + self.closed_m)


class GripperSchedule:
    """The plan's gripper events at their times (:func:`~uamkit.sim.events.schedule`), taken
    as they fall due, and the gripper's target after those taken."""

    def __init__(self, reference: Reference, targets: GripperTargets):
        self.targets = targets
        self.pending = schedule(reference)
        self.open_times = tuple(t for t, e in self.pending if e.action == "open")
        self.target = targets.open_m
        self.next_t = self.pending[0][0] if self.pending else float("inf")

    def _take(self) -> GripperEvent:
        event = self.pending.pop(0)[1]
        self.target = self.targets.for_action(event.action)
        self.next_t = self.pending[0][0] if self.pending else float("inf")
        return event

    def due(self, t: float) -> list[GripperEvent]:
        """The events due by ``t``, in order, taken."""
        out = []
        while self.pending and self.pending[0][0] <= t:
            out.append(self._take())
        return out

    def abandon(self) -> None:
        """The plan is left (a landing): the gripper opens, no further event is taken."""
        self.pending.clear()
        self.next_t = float("inf")
        self.target = self.targets.open_m

    def next_of(self, action: str) -> GripperEvent | None:
        """The next event of ``action``, taken with those before it (a servo closed or opened
        out of the plan's order skips them; the twin's reading of its gripper)."""
        while self.pending:
            event = self._take()
            if event.action == action:
                return event
        return None


class ControlCore:
    """The remote PC's controllers on one plan's sampled reference ``refs`` (one row per
    control tick): :meth:`command` each tick, :meth:`on_gripper` for each gripper event the
    driver takes from :attr:`gripper`."""

    def __init__(
        self,
        platform: PlatformModel,
        reference: Reference,
        refs: FlightSamples,
        allocator: str = "downwash",
        grasp_compensation: bool = True,
    ):
        self.platform, self.refs = platform, refs
        self.flight = FlightController(platform)
        self.allocator = ALLOCATORS[allocator](platform.params)
        self.gripper = GripperSchedule(reference, GripperTargets.of(platform, refs.q[0, -1]))
        # the grasp offset measured as the gripper closes, carried with the TCP
        self.grasp = (
            GraspCompensation(platform, refs, self.gripper.open_times)
            if grasp_compensation
            else None
        )
        self.allocation_s, self.allocation_calls = 0.0, 0

    def command(
        self,
        reference: int | FlightReference,
        p: np.ndarray,
        v: np.ndarray,
        R: np.ndarray,
        w: np.ndarray,
        q_arm: np.ndarray,
        dt: float,
    ) -> tuple[np.ndarray, AllocationResult]:
        """One tick: the desired body wrench u_d for the reference (row ``reference`` of
        :attr:`refs`, or a reference of the driver's own, such as a landing's) from the
        measured body state and arm joints ``q_arm`` (without the gripper: the model takes the
        gripper at its target), and its allocation to the generators (timed)."""
        q_M = np.append(q_arm, self.gripper.target)
        if isinstance(reference, FlightReference):
            u = self.flight.update(reference, p, v, R, w, q_M, dt)
        else:
            u = self.flight.update_row(self.refs, reference, p, v, R, w, q_M, dt)
        t0 = time.perf_counter()
        alloc = self.allocator.allocate(u, dt)
        self.allocation_s += time.perf_counter() - t0
        self.flight.commanded(alloc.wrench[:3])
        self.allocation_calls += 1
        return u, alloc

    def on_gripper(
        self,
        event: GripperEvent,
        t: float,
        payload: pin.Inertia | None,
        measured: tuple[np.ndarray, np.ndarray, np.ndarray] | None,
    ) -> np.ndarray | None:
        """The gripper took ``event`` at plan time ``t`` (from :attr:`gripper`): the flight
        controller carries ``payload`` from now (None: nothing); at a closing with the body and
        arm ``measured`` (position, rotation, q_M with the gripper), the grasp offset is carried
        with the TCP. Returns that offset (m, in the planned TCP frame), or None."""
        self.flight.set_payload(payload)
        if event.action != "close" or self.grasp is None or measured is None:
            return None
        return self.grasp.closed(t, *measured)

    @property
    def allocation_us_per_call(self) -> float:
        """The mean wall time of an allocation so far (microseconds)."""
        return 1e6 * self.allocation_s / max(self.allocation_calls, 1)


__all__ = ["CLOSED_SHARE", "ControlCore", "GripperSchedule", "GripperTargets"]
