"""What happens at the gripper: the plan's gripper events, scheduled in time, engaging and
releasing the welds, the socket that takes a bulb let go in its funnel, and the payload the
arm's model carries."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
import pinocchio as pin

from uamkit.models.scene import SceneSpec, object_link
from uamkit.plan import GripperEvent, Plan, Seat
from uamkit.sim.reference import Reference
from uamkit.sim.world import GRIP_BODY, SimWorld, engage_weld, engage_weld_at, release_weld

# the socket's funnel: a bulb released with its tip this close to the receptacle axis, and no
# more than CAPTURE_DEPTH_M short of the opening, is drawn to its seat by the thread
CAPTURE_RADIUS_M = 0.015
CAPTURE_DEPTH_M = 0.02


@dataclass(frozen=True)
class SocketCapture:
    """The bulb's tip against the receptacle when it was let go."""

    captured: bool
    lateral_m: float  # distance from the receptacle axis
    axial_m: float  # along the axis, past the opening (negative: short of it)
    relative_pose: pin.SE3  # the seated bulb root in the socket root's frame


def schedule(reference: Reference) -> list[tuple[float, GripperEvent]]:
    """Every gripper event of the plan at its time (a segment's start or the end of its
    motion, before the hold)."""
    events = []
    for seg in reference.segments:
        for e in seg.events:
            events.append((seg.t0 if e.at == "start" else seg.t0 + seg.duration, e))
    return sorted(events, key=lambda te: te[0])


def object_pose(world: SimWorld, spec: SceneSpec, name: str) -> tuple[np.ndarray, np.ndarray]:
    """World position and rotation of an object's root body in the simulation."""
    obj = spec.object(name)
    b = world.body(object_link(obj.name, obj.tree.root))
    return world.data.xpos[b].copy(), world.data.xmat[b].reshape(3, 3).copy()


def _descends(m: mujoco.MjModel, b: int, ancestor: int) -> bool:
    while b != ancestor and b != 0:
        b = int(m.body_parentid[b])
    return b == ancestor


def payload_inertia(world: SimWorld, spec: SceneSpec, name: str) -> pin.Inertia:
    """The spatial inertia of object ``name`` (all its bodies) in the frame of the body the
    gripper welds it to, at the current state: the payload of the arm's computed torque."""
    m, d = world.model, world.data
    grip = world.body(GRIP_BODY)
    X_WG = pin.SE3(d.xmat[grip].reshape(3, 3).copy(), d.xpos[grip].copy())
    obj = spec.object(name)
    root = world.body(object_link(obj.name, obj.tree.root))
    total = pin.Inertia.Zero()
    for b in range(m.nbody):
        if not _descends(m, b, root):
            continue
        # body b's inertia about its CoM along its principal axes, placed in the world
        X_WI = pin.SE3(d.ximat[b].reshape(3, 3).copy(), d.xipos[b].copy())
        I_b = pin.Inertia(float(m.body_mass[b]), np.zeros(3), np.diag(m.body_inertia[b]))
        total += (X_WG.inverse() * X_WI).act(I_b)
    return total


class Gripper:
    """The gripper's side of the world: what it carries, and the welds its events move."""

    def __init__(self, world: SimWorld, spec: SceneSpec, plan: Plan):
        self.world, self.spec, self.plan = world, spec, plan
        self.carried: str | None = None
        # holding an object anchored to the world (a door, a drawer): the chain closed through it
        self.anchored = False
        self.capture: SocketCapture | None = None  # set when an object is let go into a seat

    def socket_capture(self, obj_name: str, seat: Seat) -> SocketCapture:
        """Where the object's tip is, against the seat's receptacle axis, as the gripper lets
        go; within the capture funnel the socket's thread takes it to its seat (the pose the
        plan put it in), outside it the object is not held."""
        w, spec = self.world, self.spec
        bulb, socket = spec.object(obj_name), spec.object(seat.socket)
        X_bulb = pin.SE3(*object_pose(w, spec, bulb.name)[::-1])
        X_sock = pin.SE3(*object_pose(w, spec, socket.name)[::-1])
        tip = X_bulb * bulb.tree.link_poses({})[seat.tip]
        rec = X_sock * socket.tree.link_poses({})[seat.receptacle]
        local = rec.actInv(tip.translation)
        lateral = float(np.hypot(local[0], local[1]))
        axial = float(local[2])
        captured = lateral <= CAPTURE_RADIUS_M and axial >= -CAPTURE_DEPTH_M
        X_seated = self.plan.objects_final[bulb.name].X_W
        return SocketCapture(captured, lateral, axial, X_sock.actInv(X_seated))

    def apply(self, event: GripperEvent) -> None:
        """Engage or release the welds of a gripper event."""
        w = self.world
        if event.action == "close":
            eq = w.welds.get((event.object, event.link or ""))
            if eq is not None:
                engage_weld(w, eq)
            if self.spec.object(event.object).movable:
                w.set_contacts(event.object, False)
                self.carried = event.object
            else:
                self.anchored = eq is not None
            return
        self.anchored = False
        for eq in w.welds.values():
            release_weld(w, eq)
        if self.carried is not None:
            w.set_contacts(self.carried, True)
        self.carried = None
        if event.seat is not None and event.object in w.socket_welds:
            self.capture = self.socket_capture(event.object, event.seat)
            if self.capture.captured:
                engage_weld_at(w, w.socket_welds[event.object], self.capture.relative_pose)

    def payload(self) -> pin.Inertia | None:
        """What the arm carries now (None: nothing)."""
        return (
            None if self.carried is None else payload_inertia(self.world, self.spec, self.carried)
        )
