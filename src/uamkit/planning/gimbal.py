"""Keep the plan flyable: no generator's gimbal twist near its singularity while hovering.

A generator's thrust direction in its mount frame is (sin b, -sin a cos b, cos a cos b) for the
tilting angle a and the twisting angle b (``uamkit.control.allocation``). To hold the platform's
weight each generator pushes (roughly) straight up, so at body attitude R_WB generator i needs
sin b_i = (R_WB x_i) . e_z, with x_i its mount's x axis (the tilting axis) in the body frame.
Near |b| = pi/2 the tilting axis is the thrust axis and the generator can no longer follow
(see the allocation notes in the README), so the planner keeps

    |(R_WB x_i) . e_z| <= sin(max_twist)                        for every generator i

at every waypoint: an attitude term beside eqs. (5)-(10). A second, optional term bounds the
body's tilt from upright, (R_WB e_z) . e_z >= cos(max_tilt), for tasks that need no flip (the
gimbals' tilting range ends at +-pi, which an upside-down body about a tilting axis reaches),
and a third keeps each generator's straight-up direction away from the end of that range
(:class:`TiltingRoom`). With four generators a quarter turn
apart, a body tilted by theta about an axis at 45 degrees to their arms needs twists of only
asin(sin(theta) / sqrt 2), so the planner picks diagonal tilts and flips on its own.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from uamkit.models.platform import BASE_LINK
from uamkit.vkc.chain import VirtualKinematicChain

E_Z = np.array([0.0, 0.0, 1.0])


def _frame(model: pin.Model, name: str) -> int | None:
    return model.getFrameId(name) if model.existFrame(name) else None


def mount_axes(vkc: VirtualKinematicChain, column: int = 0) -> np.ndarray:
    """(n, 3) an axis of each generator's mount frame in the body frame: ``column`` 0 is its
    tilting axis, 2 its thrust axis at zero gimbal angles (none for a robot without
    ``generator_<i>_gimbal`` frames)."""
    model = vkc.model
    base = _frame(model, BASE_LINK)
    if base is None:
        return np.zeros((0, 3))
    data = model.createData()
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    R_WB = data.oMf[base].rotation
    axes = []
    i = 0
    while (fid := _frame(model, f"generator_{i}_gimbal")) is not None:
        axes.append(R_WB.T @ data.oMf[fid].rotation[:, column])
        i += 1
    return np.array(axes).reshape(-1, 3)


def tilting_axes(vkc: VirtualKinematicChain) -> np.ndarray:
    """(n, 3) each generator's tilting axis in the body frame."""
    return mount_axes(vkc, 0)


class AxisHeights:
    """World heights (R_WB a_k) . e_z of body-fixed unit axes a_k, and their Jacobian: the
    generators' tilting axes (their twist), or the body's own z axis (its tilt)."""

    def __init__(self, vkc: VirtualKinematicChain, axes: np.ndarray):
        self.model = vkc.model
        self.axes = np.asarray(axes, dtype=float).reshape(-1, 3)
        self.base = _frame(vkc.model, BASE_LINK)
        if self.base is None:
            self.axes = np.zeros((0, 3))

    @property
    def n(self) -> int:
        """Number of axes."""
        return len(self.axes)

    def values(self, data: pin.Data) -> np.ndarray:
        """(n,) (R_WB a_k) . e_z, after frame placements in ``data``."""
        if not self.n:
            return np.zeros(0)
        return (data.oMf[self.base].rotation @ self.axes.T)[2]

    def jacobian(self, data: pin.Data) -> np.ndarray:
        """(n, nv) d values / dq (needs joint Jacobians in ``data``).

        d(R a)/dt = w x (R a), so d/dt (R a).e_z = ((R a) x e_z) . w, w from the base's
        world-aligned Jacobian."""
        if not self.n:
            return np.zeros((0, self.model.nv))
        J_w = pin.getFrameJacobian(self.model, data, self.base, pin.LOCAL_WORLD_ALIGNED)[3:]
        v = (data.oMf[self.base].rotation @ self.axes.T).T
        return np.cross(v, E_Z) @ J_w


def generator_twist(vkc: VirtualKinematicChain) -> AxisHeights:
    """sin of the twist each generator needs to push straight up."""
    return AxisHeights(vkc, tilting_axes(vkc))


def body_tilt(vkc: VirtualKinematicChain) -> AxisHeights:
    """cos of the body's tilt from upright (its z axis against the world's)."""
    return AxisHeights(vkc, E_Z[None])


class TiltingRoom:
    """How far each generator's straight-up direction keeps from the end of its tilting range.

    Up, in generator i's mount frame, is d = (h_x, h_y, h_z) with h_k the world heights of the
    mount axes; it needs the tilting angle alpha = atan2(-h_y, h_z). |alpha| <= pi - phi holds
    exactly where |h_y| cos(phi) + h_z sin(phi) >= 0 (outside a wedge of half-angle phi around
    the mount's downward axis): these are the values, kept >= 0."""

    def __init__(self, vkc: VirtualKinematicChain, margin_rad: float):
        self.y = AxisHeights(vkc, mount_axes(vkc, 1))
        self.z = AxisHeights(vkc, mount_axes(vkc, 2))
        self.c, self.s = float(np.cos(margin_rad)), float(np.sin(margin_rad))

    @property
    def n(self) -> int:
        """Number of generators."""
        return self.y.n

    def values(self, data: pin.Data) -> np.ndarray:
        """(n,) |h_y| cos(phi) + h_z sin(phi)."""
        return np.abs(self.y.values(data)) * self.c + self.z.values(data) * self.s

    def jacobian(self, data: pin.Data) -> np.ndarray:
        """(n, nv) its Jacobian (the side of |h_y| it is on)."""
        sign = np.where(self.y.values(data) >= 0.0, 1.0, -1.0)
        return (sign * self.c)[:, None] * self.y.jacobian(data) + self.s * self.z.jacobian(data)


def generator_tilting_room(vkc: VirtualKinematicChain, max_tilting_rad: float) -> TiltingRoom:
    """The tilting-range term for |alpha| <= ``max_tilting_rad`` (in (pi/2, pi))."""
    return TiltingRoom(vkc, np.pi - max_tilting_rad)
