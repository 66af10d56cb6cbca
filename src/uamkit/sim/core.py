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
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from uamkit.control.allocation import ALLOCATORS, AllocationResult
from uamkit.control.grasp import GraspCompensation
from uamkit.control.vehicle import FlightController, FlightReference
from uamkit.models.platform import VIRTUAL_BASE_JOINTS, PlatformModel
from uamkit.plan import GripperEvent
from uamkit.sim.events import schedule
from uamkit.sim.reference import FlightSamples, Reference
from uamkit.sim.replanning import Replanner
from uamkit.spatial import matrix_to_xyz_intrinsic

NB = len(VIRTUAL_BASE_JOINTS)  # the planning joints: the virtual base, then q_M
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
        return cls(float(open_m), float(CLOSED_SHARE * platform.params.arm.gripper.opening_min_m))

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


@dataclass(frozen=True)
class Measurement:
    """What the remote PC knows of the platform at one tick: the body's position ``p`` and
    rotation ``R`` (world), its velocity ``v`` (world) and body rates ``w`` (from motion
    capture, or filtered differences of its frames), and the arm's joints ``q_arm`` without the
    gripper (encoders); ``gripper_m`` is the gripper's measured half-opening where one is
    measured (None: the gripper is taken at its target); ``fresh`` is False where no
    motion-capture frame has come since the last tick (the pose and twist predicted from the
    last one: a frame lost), which the force observer does not take as a measurement."""

    p: np.ndarray
    R: np.ndarray
    v: np.ndarray
    w: np.ndarray
    q_arm: np.ndarray
    gripper_m: float | None = None
    fresh: bool = True

    def q_M(self, gripper_target: float) -> np.ndarray:
        """The arm's joints with the gripper (measured, else at ``gripper_target``)."""
        g = gripper_target if self.gripper_m is None else self.gripper_m
        return np.append(self.q_arm, g)


@dataclass(frozen=True, eq=False)
class Commands:
    """One tick's commands: the desired body wrench u_d (Sec. V-A, eqs. 11-14), its
    allocation to the generators (each one's thrust and gimbal angles), the arm's joint
    reference (position, rate and acceleration of q_M, the gripper's column as planned) and
    the gripper's target;
    ``row`` is the row of the plan's sampled reference it followed (None: the driver's own
    reference, such as a landing's; the arm then holds its last reference)."""

    wrench: np.ndarray
    allocation: AllocationResult
    arm_q: np.ndarray
    arm_qd: np.ndarray
    arm_qdd: np.ndarray
    gripper_m: float
    row: int | None


Carry = Callable[[GripperEvent], "pin.Inertia | None"]


class ControlCore:
    """The remote PC's controllers on one plan's reference ``refs``, sampled every ``dt``
    seconds of plan time from 0 (one row per control tick): :meth:`step` each tick,
    :meth:`gripper_events` when the plan's gripper events fall due (:attr:`gripper`'s
    ``next_t``), :meth:`on_gripper` for an event the driver takes itself (the twin's
    reading of its gripper servo)."""

    def __init__(
        self,
        platform: PlatformModel,
        reference: Reference,
        refs: FlightSamples,
        dt: float,
        allocator: str = "downwash",
        grasp_compensation: bool = True,
        replanner: Replanner | None = None,
    ):
        self.platform, self.refs, self.dt = platform, refs, dt
        self.replanner = replanner  # replans in flight (None: the plan as made)
        self.flight = FlightController(platform)
        self.allocator = ALLOCATORS[allocator](platform.params)
        self.gripper = GripperSchedule(reference, GripperTargets.of(platform, refs.q[0, -1]))
        # the grasp offset measured as the gripper closes, carried with the TCP
        self.grasp = (
            GraspCompensation(platform, refs, self.gripper.open_times)
            if grasp_compensation
            else None
        )
        # the arm's reference while the driver flies a reference of its own: the last row's
        q0 = refs.q[0, NB:]
        self._arm_hold = (q0, np.zeros_like(q0), np.zeros_like(q0))
        self.allocation_s, self.allocation_calls = 0.0, 0

    def row(self, t: float) -> int:
        """The row of :attr:`refs` at plan time ``t`` (the last after the plan's end)."""
        return min(max(round(t / self.dt), 0), len(self.refs.t) - 1)

    def step(
        self, measurement: Measurement, t: float, reference: FlightReference | None = None
    ) -> Commands:
        """One tick at plan time ``t``: feedback linearization (eqs. 11-14) toward the plan's
        reference at ``t`` (or the driver's own ``reference``, such as a landing's) from the
        ``measurement``, the allocation of the wrench to the generators (timed), and the arm's
        and the gripper's references. The model takes the gripper at its target."""
        m = measurement
        q_M = np.append(m.q_arm, self.gripper.target)
        row: int | None = None
        if reference is None:
            row = self.row(t)
            state = (m.p, m.v, m.R, m.w)
            u = self.flight.update_row(self.refs, row, state, q_M, self.dt, m.fresh)
            refs = self.refs
            self._arm_hold = (refs.q[row, NB:], refs.qd[row, NB:], refs.qdd[row, NB:])
            arm = self._arm_hold
        else:
            u = self.flight.update(reference, m.p, m.v, m.R, m.w, q_M, self.dt, m.fresh)
            q = self._arm_hold[0]
            arm = (q, np.zeros_like(q), np.zeros_like(q))
        t0 = time.perf_counter()
        alloc = self.allocator.allocate(u, self.dt)
        self.allocation_s += time.perf_counter() - t0
        self.flight.commanded(alloc.wrench[:3])
        self.allocation_calls += 1
        if self.replanner is not None and row is not None:
            self._replan(m, t, row)
        return Commands(u, alloc, *arm, float(self.gripper.target), row)

    def _replan(self, m: Measurement, t: float, row: int) -> None:
        """The replanner's tick on the measured position, in the plan's frame (less the grasp
        compensation's shift of the reference), and for its clearance trigger the measured
        configuration so shifted; what it splices in is flown from its splice time on (rows
        after this one)."""
        refs = self.refs
        shift = refs.p[row] - refs.q[row, :3]
        replanner = self.replanner
        if replanner is None:
            return
        q = None
        if replanner.checks_clearance:  # the robot's planning joints, measured
            q = np.r_[m.p - shift, matrix_to_xyz_intrinsic(m.R), m.q_M(self.gripper.target)]
        replanner.tick(t, m.p - shift, refs, row, q)

    def gripper_events(
        self, t: float, measurement: Measurement | None, carry: Carry
    ) -> list[tuple[GripperEvent, np.ndarray | None]]:
        """The plan's gripper events due by plan time ``t``, in order: each is handed to
        ``carry`` (the driver moves its gripper, and returns the inertia of what it then
        holds, None: nothing), then taken by :meth:`on_gripper` with the ``measurement``
        (None where the pose is not known). Returns each event with the grasp offset its
        closing measured (None: none)."""
        return [(e, self.on_gripper(e, t, carry(e), measurement)) for e in self.gripper.due(t)]

    def on_gripper(
        self,
        event: GripperEvent,
        t: float,
        payload: pin.Inertia | None,
        measured: Measurement | None,
    ) -> np.ndarray | None:
        """The gripper took ``event`` at plan time ``t``: the flight controller carries
        ``payload`` from now (None: nothing), and holds its integrals while what the gripper
        closed on is not carried (a handle: the chain closed through the world,
        :meth:`~uamkit.control.vehicle.FlightController.set_anchored`); at a closing with the
        platform ``measured``, the grasp offset is carried with the TCP. Returns that offset
        (m, in the planned TCP frame), or None."""
        self.flight.set_payload(payload)
        self.flight.set_anchored(event.action == "close" and payload is None)
        if event.action != "close" or self.grasp is None or measured is None:
            return None
        return self.grasp.closed(t, measured.p, measured.R, measured.q_M(self.gripper.target))

    @property
    def allocation_us_per_call(self) -> float:
        """The mean wall time of an allocation so far (microseconds)."""
        return 1e6 * self.allocation_s / max(self.allocation_calls, 1)


__all__ = [
    "CLOSED_SHARE",
    "Commands",
    "ControlCore",
    "GripperSchedule",
    "GripperTargets",
    "Measurement",
]
