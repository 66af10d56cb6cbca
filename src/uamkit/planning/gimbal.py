"""Keep the plan flyable: no generator's gimbal twist near its singularity while hovering.

A generator's thrust direction in its mount frame is (sin b, -sin a cos b, cos a cos b) for the
tilting angle a and the twisting angle b (``uamkit.control.allocation``). To hold the platform's
weight each generator pushes (roughly) straight up, so at body attitude R_WB generator i needs
sin b_i = (R_WB x_i) . e_z, with x_i its mount's x axis (the tilting axis) in the body frame.
Near |b| = pi/2 the tilting axis is the thrust axis and the generator can no longer follow
(see the allocation notes in the documentation, the simulator's worlds), so the planner keeps

    |(R_WB x_i) . e_z| <= sin(max_twist)                        for every generator i

at every waypoint: an attitude term beside eqs. (5)-(10). A second, optional term bounds the
body's tilt from upright, (R_WB e_z) . e_z >= cos(max_tilt), for tasks or steps that need no
flip (a tilted platform tracks worse), and a third keeps each generator's straight-up direction
away from the end of its tilting range, for a platform whose tilting gimbals stop short of a
full turn (:class:`TiltingRoom`; the default's are continuous). With four generators a quarter turn
apart, a body tilted by theta about an axis at 45 degrees to their arms needs twists of only
asin(sin(theta) / sqrt 2), so the planner picks diagonal tilts and flips on its own.

A segment that starts beyond a limit (a step planned upright after one that ended tilted) is
held to a *funnel* instead: the bound on each angle closes linearly from its start value to the
limit over the first ``FUNNEL_FRACTION`` of the waypoints (:func:`funnel`), and is the limit
from there on. Planner and verifier apply the same funnel.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from uamkit.errors import PlanningError
from uamkit.models.platform import BASE_LINK
from uamkit.vkc.chain import VirtualKinematicChain

E_Z = np.array([0.0, 0.0, 1.0])
# a segment that starts beyond a limit: its start value (plus the slack) holds for the first
# FUNNEL_HOLD of it, and it is within the limit after FUNNEL_FRACTION of it. Measured on the
# cabinet family's re-grasp after the shelf (the body on its side, the gripper in the shelf):
# closing from the first waypoint to the limit by half the segment (the earlier funnel)
# planned 2 of 7 failed trials, this 5 of 7, a slack of 0.2 rad no more
FUNNEL_FRACTION = 0.75
FUNNEL_HOLD = 0.25
FUNNEL_SLACK_RAD = 0.1


def funnel(limit: float, start: np.ndarray, where: np.ndarray | float, T: int) -> np.ndarray:
    """The bound on an angle at waypoint position ``where`` (0 .. T - 1, fractions between
    waypoints) of a T-waypoint segment whose angles start at ``start`` (n,): ``limit``, or for
    an angle that starts beyond it, the start value (plus FUNNEL_SLACK_RAD) held for the first
    FUNNEL_HOLD of the segment, then closing linearly to ``limit`` by FUNNEL_FRACTION of it (a
    segment that starts deep in a container tilted beyond the limit gets out before it turns).
    Returns (len(where), n), or (n,) for a scalar."""
    span = max(1.0, FUNNEL_FRACTION * (T - 1))
    hold = FUNNEL_HOLD * (T - 1)
    w = np.asarray(where, dtype=float)
    share = np.clip(1.0 - (w - hold) / max(span - hold, 1.0), 0.0, 1.0)[..., None]
    excess = np.asarray(start, dtype=float) - limit
    return limit + np.where(excess > 0, excess + FUNNEL_SLACK_RAD, 0.0) * share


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

    def values(self, data: pin.Data, t: int | None = None) -> np.ndarray:
        """(n,) (R_WB a_k) . e_z, after frame placements in ``data`` (the same at every
        waypoint ``t``)."""
        if not self.n:
            return np.zeros(0)
        return (data.oMf[self.base].rotation @ self.axes.T)[2]

    def jacobian(self, data: pin.Data, t: int | None = None) -> np.ndarray:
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
    the mount's downward axis): these are the values, kept >= 0. The margin phi may differ per
    waypoint and generator (a funnel): ``margin_rad`` scalar or (T, n)."""

    def __init__(self, vkc: VirtualKinematicChain, margin_rad: float | np.ndarray):
        self.y = AxisHeights(vkc, mount_axes(vkc, 1))
        self.z = AxisHeights(vkc, mount_axes(vkc, 2))
        self.c, self.s = np.cos(margin_rad), np.sin(margin_rad)

    @property
    def n(self) -> int:
        """Number of generators."""
        return self.y.n

    def _cs(self, t: int | None) -> tuple[np.ndarray, np.ndarray]:
        if np.ndim(self.c) < 2:
            return self.c, self.s
        if t is None:
            raise PlanningError("this tilting-range term differs per waypoint: pass t")
        return self.c[t], self.s[t]

    def angles(self, data: pin.Data) -> np.ndarray:
        """(n,) |alpha|, the tilting angle each generator needs to push straight up."""
        return np.abs(np.arctan2(-self.y.values(data), self.z.values(data)))

    def values(self, data: pin.Data, t: int | None = None) -> np.ndarray:
        """(n,) |h_y| cos(phi) + h_z sin(phi) (at waypoint ``t``'s margin)."""
        c, s = self._cs(t)
        return np.abs(self.y.values(data)) * c + self.z.values(data) * s

    def jacobian(self, data: pin.Data, t: int | None = None) -> np.ndarray:
        """(n, nv) its Jacobian (the side of |h_y| it is on)."""
        c, s = self._cs(t)
        sign = np.where(self.y.values(data) >= 0.0, 1.0, -1.0)
        J_y, J_z = self.y.jacobian(data), self.z.jacobian(data)
        return (sign * c)[:, None] * J_y + np.asarray(s)[..., None] * J_z


def generator_tilting_room(
    vkc: VirtualKinematicChain, max_tilting_rad: float | np.ndarray
) -> TiltingRoom:
    """The tilting-range term for |alpha| <= ``max_tilting_rad`` (in (pi/2, pi); scalar, or
    (T, n) per waypoint and generator)."""
    return TiltingRoom(vkc, np.pi - np.asarray(max_tilting_rad, dtype=float))
