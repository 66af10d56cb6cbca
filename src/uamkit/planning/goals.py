"""Task goals of eq. (6): f_task(x_T) close to G_goal, one class per kind.

Each goal gives a residual r(q) (f_task(q) - G_goal), its Jacobian, and a per-component
tolerance: the goal holds when |r_i| <= tol_i for every component, which bounds
||r||^2 <= sum tol_i^2 = xi_goal. Pose residuals are log6(X_goal^-1 X(q)) (translation in m,
rotation in rad, in the frame's own axes).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import pinocchio as pin

from uamkit.errors import PlanningError
from uamkit.spatial import skew
from uamkit.vkc.chain import VirtualKinematicChain


class Goal(Protocol):
    """What the planner needs of a goal."""

    @property
    def name(self) -> str:
        """Label used in results and error messages."""
        ...

    def tolerance(self) -> np.ndarray:
        """Per-component bound on |r|."""
        ...

    def band(self) -> np.ndarray:
        """Per component, how far from zero the residual is as good as zero (a region's
        half-width; zero for a point goal): the goal IK need not go further in."""
        ...

    def residual(self, vkc: VirtualKinematicChain, data: pin.Data, q: np.ndarray) -> np.ndarray:
        """r(q); ``data`` holds forward kinematics and frame placements of ``q``."""
        ...

    def jacobian(self, vkc: VirtualKinematicChain, data: pin.Data, q: np.ndarray) -> np.ndarray:
        """dr/dq; ``data`` also holds the joint Jacobians of ``q``."""
        ...


def pose_residual(X: pin.SE3, X_goal: pin.SE3) -> np.ndarray:
    """log6(X_goal^-1 X): zero when the poses coincide."""
    return np.array(pin.log6(X_goal.actInv(X)).vector)


def pose_residual_jacobian(
    model: pin.Model, data: pin.Data, fid: int, X_goal: pin.SE3
) -> np.ndarray:
    """d log6(X_goal^-1 X(q)) / dq from the frame's LOCAL Jacobian."""
    err = X_goal.actInv(data.oMf[fid])
    J = pin.getFrameJacobian(model, data, fid, pin.LOCAL)
    return np.asarray(pin.Jlog6(err) @ J)


@dataclass(frozen=True, eq=False)
class PoseGoal:
    """A frame (the TCP, the held object's root, the base) at a world pose."""

    frame: str
    X_W_goal: pin.SE3
    position_tolerance_m: float = 0.005
    rotation_tolerance_rad: float = 0.03
    name: str = "pose"

    def tolerance(self) -> np.ndarray:
        """Per-component bound on |r|."""
        return np.array([self.position_tolerance_m] * 3 + [self.rotation_tolerance_rad] * 3)

    def band(self) -> np.ndarray:
        """A point goal: none."""
        return np.zeros_like(self.tolerance())

    def residual(self, vkc: VirtualKinematicChain, data: pin.Data, q: np.ndarray) -> np.ndarray:
        return pose_residual(data.oMf[vkc.frame_id(self.frame)], self.X_W_goal)

    def jacobian(self, vkc: VirtualKinematicChain, data: pin.Data, q: np.ndarray) -> np.ndarray:
        return pose_residual_jacobian(vkc.model, data, vkc.frame_id(self.frame), self.X_W_goal)


@dataclass(frozen=True, eq=False)
class PositionGoal:
    """A frame's origin at a world point (orientation free)."""

    frame: str
    p_W_goal: np.ndarray
    tolerance_m: float = 0.005
    name: str = "position"

    def tolerance(self) -> np.ndarray:
        """Per-component bound on |r|."""
        return np.full(3, self.tolerance_m)

    def band(self) -> np.ndarray:
        """A point goal: none."""
        return np.zeros_like(self.tolerance())

    def residual(self, vkc: VirtualKinematicChain, data: pin.Data, q: np.ndarray) -> np.ndarray:
        return np.array(data.oMf[vkc.frame_id(self.frame)].translation) - np.asarray(self.p_W_goal)

    def jacobian(self, vkc: VirtualKinematicChain, data: pin.Data, q: np.ndarray) -> np.ndarray:
        J = pin.getFrameJacobian(vkc.model, data, vkc.frame_id(self.frame), pin.LOCAL_WORLD_ALIGNED)
        return np.array(J[:3])


@dataclass(frozen=True, eq=False)
class JointGoal:
    """Joints (e.g. an object's drawer or door joint) at given values."""

    values: dict[str, float] = field(default_factory=dict)
    tolerance_value: float = 0.01
    name: str = "joint"

    def tolerance(self) -> np.ndarray:
        """Per-component bound on |r|."""
        return np.full(len(self.values), self.tolerance_value)

    def band(self) -> np.ndarray:
        """A point goal: none."""
        return np.zeros_like(self.tolerance())

    def residual(self, vkc: VirtualKinematicChain, data: pin.Data, q: np.ndarray) -> np.ndarray:
        return np.array([q[vkc.index(k)] - v for k, v in self.values.items()])

    def jacobian(self, vkc: VirtualKinematicChain, data: pin.Data, q: np.ndarray) -> np.ndarray:
        J = np.zeros((len(self.values), vkc.nq))
        for r, k in enumerate(self.values):
            J[r, vkc.index(k)] = 1.0
        return J


@dataclass(frozen=True, eq=False)
class AxisGoal:
    """An axis of a frame pointing along a world direction (e.g. an object kept upright while
    its yaw is free): r = R_WF a_F - d_W."""

    frame: str
    axis_local: tuple[float, float, float] = (0.0, 0.0, 1.0)
    direction_world: tuple[float, float, float] = (0.0, 0.0, 1.0)
    tolerance_value: float = 0.03
    name: str = "axis"

    def tolerance(self) -> np.ndarray:
        """Per-component bound on |r|."""
        return np.full(3, self.tolerance_value)

    def band(self) -> np.ndarray:
        """A point goal: none."""
        return np.zeros_like(self.tolerance())

    def residual(self, vkc: VirtualKinematicChain, data: pin.Data, q: np.ndarray) -> np.ndarray:
        R = data.oMf[vkc.frame_id(self.frame)].rotation
        return R @ np.asarray(self.axis_local) - np.asarray(self.direction_world)

    def jacobian(self, vkc: VirtualKinematicChain, data: pin.Data, q: np.ndarray) -> np.ndarray:
        fid = vkc.frame_id(self.frame)
        a = data.oMf[fid].rotation @ np.asarray(self.axis_local)
        J = pin.getFrameJacobian(vkc.model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        # d(R a)/dt = w x (R a) = -[R a]x w
        ax = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
        return -ax @ J[3:]


TWO_PI = 2.0 * np.pi
COORDINATES = ("x", "y", "z", "roll", "pitch", "yaw")
E_Z = skew((0.0, 0.0, 1.0))  # [e_z]x


@dataclass(frozen=True, eq=False)
class Region:
    """A Task Space Region (Berenson, Srinivasa and Kuffner, IJRR 2011): a frame F is in it
    when E = X_W^-1 X_WF X_offset^-1 (``X_offset``: the frame's pose in the region frame at
    the region's middle, Berenson's T_w^e) lies within ``lower`` .. ``upper`` in each of
    x, y, z (m) and roll, pitch, yaw (rad).

    The rotation is measured from the middle of the angle intervals, R_mid =
    R_z(yaw) R_y(pitch) R_x(roll) at their centres: R_E = R_mid exp(delta), each component
    of the rotation vector delta (about x, y, z) within its interval's half-width. For an arc
    about one axis (a handle approached from either side of straight on) that is the angle
    itself, and the measure has no singular orientation but the half turn. A yaw interval of
    2 pi or more leaves the yaw free (a bulb held at any yaw about its axis): then the frame's
    tilt from R_mid about x and y (of the region's z axis seen from E) is what is bounded."""

    X_W: pin.SE3
    lower: np.ndarray
    upper: np.ndarray
    X_offset: pin.SE3 = field(default_factory=pin.SE3.Identity)

    def __post_init__(self) -> None:
        lo = np.asarray(self.lower, dtype=float).reshape(-1)
        hi = np.asarray(self.upper, dtype=float).reshape(-1)
        if lo.shape != (6,) or hi.shape != (6,):
            raise PlanningError(
                f"a region's bounds are 6 numbers each (x, y, z, roll, pitch, yaw), got "
                f"{lo.size} and {hi.size}"
            )
        if np.any(hi < lo):
            k = int(np.flatnonzero(hi < lo)[0])
            raise PlanningError(
                f"a region's upper bound is below its lower one in {COORDINATES[k]}: "
                f"{hi[k]:g} < {lo[k]:g}"
            )
        for k in (3, 4):
            if hi[k] - lo[k] >= TWO_PI - 1e-9:
                raise PlanningError(
                    f"a region's {COORDINATES[k]} interval must be narrower than the whole "
                    f"circle (only the yaw may be free), got [{lo[k]:g}, {hi[k]:g}]"
                )
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)

    @property
    def free_yaw(self) -> bool:
        """Whether the yaw interval is the whole circle."""
        return bool(self.upper[5] - self.lower[5] >= TWO_PI - 1e-9)

    @property
    def free(self) -> np.ndarray:
        """Which coordinates are free (the yaw, where its interval is the whole circle)."""
        out = np.zeros(6, dtype=bool)
        out[5] = self.free_yaw
        return out

    @property
    def centre(self) -> np.ndarray:
        """The middle of every interval."""
        return 0.5 * (self.lower + self.upper)

    @property
    def half_width(self) -> np.ndarray:
        """Half of every interval."""
        return 0.5 * (self.upper - self.lower)

    @property
    def R_mid(self) -> np.ndarray:
        """The rotation at the middle of the angle intervals (no yaw where it is free)."""
        c = self.centre
        return np.asarray(pin.rpy.rpyToMatrix(c[3], c[4], 0.0 if self.free_yaw else c[5]))

    def _E(self, X_WF: pin.SE3) -> pin.SE3:
        return self.X_W.actInv(X_WF * self.X_offset.inverse())

    def offsets(self, X_WF: pin.SE3) -> np.ndarray:
        """Where ``X_WF`` is from the region's middle: the translation less its centre, and
        the rotation vector from R_mid (with the yaw free: the tilt about x and y, and 0)."""
        E = self._E(X_WF)
        d = np.zeros(6)
        d[:3] = E.translation - self.centre[:3]
        if self.free_yaw:
            a = E.rotation.T[:, 2] - self.R_mid.T[:, 2]  # the region's z seen from E
            d[3], d[4] = a[1], -a[0]
        else:
            d[3:] = pin.log3(self.R_mid.T @ E.rotation)
        return d

    def offsets_jacobian(self, X_WF: pin.SE3, J_W: np.ndarray) -> np.ndarray:
        """d offsets / dq from the frame's LOCAL_WORLD_ALIGNED Jacobian ``J_W`` (6 x n)."""
        E = self._E(X_WF)
        R_reg = self.X_W.rotation
        # the point X_WF X_offset^-1 moves with the frame: v = v_F + w x (p - p_F)
        lever = (X_WF * self.X_offset.inverse()).translation - X_WF.translation
        w_reg = R_reg.T @ J_W[3:]  # the angular velocity in the region frame
        out = np.zeros((6, J_W.shape[1]))
        out[:3] = R_reg.T @ (J_W[:3] - skew(lever) @ J_W[3:])
        if self.free_yaw:
            J_a = E.rotation.T @ E_Z @ w_reg
            out[3], out[4] = J_a[1], -J_a[0]
        else:
            out[3:] = pin.Jlog3(self.R_mid.T @ E.rotation) @ (E.rotation.T @ w_reg)
        return out

    def pose(self, offsets: np.ndarray) -> pin.SE3:
        """The frame's world pose at ``offsets`` from the region's middle (as :meth:`offsets`
        gives them; with the yaw free, ``offsets[5]`` is the yaw)."""
        d = np.asarray(offsets, dtype=float)
        if self.free_yaw:
            R = (
                pin.rpy.rpyToMatrix(0.0, 0.0, d[5])
                @ self.R_mid
                @ pin.exp3(np.array([d[3], d[4], 0.0]))
            )
        else:
            R = self.R_mid @ pin.exp3(d[3:])
        E = pin.SE3(np.asarray(R), self.centre[:3] + d[:3])
        return self.X_W * E * self.X_offset

    def nearest(self, X_WF: pin.SE3) -> np.ndarray:
        """The offsets of the point of the region nearest to ``X_WF`` (each one clipped;
        with the yaw free, its yaw kept)."""
        d = self.offsets(X_WF)
        h = self.half_width
        d[:5] = np.clip(d[:5], -h[:5], h[:5])
        if self.free_yaw:
            d[5] = float(pin.rpy.matrixToRpy(self._E(X_WF).rotation)[2])
        else:
            d[5] = float(np.clip(d[5], -h[5], h[5]))
        return d

    def sample(self, rng: np.random.Generator, spread: np.ndarray | None = None) -> np.ndarray:
        """Offsets drawn uniformly in the region (within ``spread`` of its middle, if given;
        a free yaw over the whole circle)."""
        h = self.half_width if spread is None else spread
        d = rng.uniform(-h, h)
        if self.free_yaw:
            d[5] = rng.uniform(-np.pi, np.pi)
        return d


@dataclass(frozen=True, eq=False)
class RegionGoal:
    """A frame anywhere in one of ``regions`` (a set of Task Space Regions: a grasp from any
    of a box's sides, say). The residual is the frame's offsets (:meth:`Region.offsets`) from
    the middle of the region nearest to it; its tolerance is each coordinate's half-width, or
    the point tolerance where the region is narrower (a region of zero size is a point goal
    with those tolerances). The optimizer chooses where in the region to end, with the path;
    the verifier checks membership. The regions of one goal have one size and leave the same
    angles free."""

    frame: str
    regions: tuple[Region, ...]
    position_tolerance_m: float = 0.005
    rotation_tolerance_rad: float = 0.03
    name: str = "region"

    def __post_init__(self) -> None:
        if not self.regions:
            raise PlanningError("a region goal needs at least one region")
        first = self.regions[0]
        for r in self.regions[1:]:
            if r.free_yaw != first.free_yaw or not np.allclose(r.half_width, first.half_width):
                raise PlanningError("the regions of one goal must have one size and free angles")

    @property
    def rows(self) -> np.ndarray:
        """The coordinates the goal constrains (not a free yaw)."""
        return np.flatnonzero(~self.regions[0].free)

    def point_tolerance(self) -> np.ndarray:
        """The six coordinates' point tolerances."""
        return np.array([self.position_tolerance_m] * 3 + [self.rotation_tolerance_rad] * 3)

    def tolerance(self) -> np.ndarray:
        """Per-component bound on |r|: the half-width, at least the point tolerance."""
        return np.maximum(self.regions[0].half_width, self.point_tolerance())[self.rows]

    def band(self) -> np.ndarray:
        """Per component, how far from the middle the goal is as good as at it (the region's
        half-width; zero for a point)."""
        return self.regions[0].half_width[self.rows]

    def nearest_region(self, X_WF: pin.SE3) -> Region:
        """The region the frame is nearest to (by its excess over each, in tolerances)."""
        if len(self.regions) == 1:
            return self.regions[0]
        tol = self.tolerance()

        def excess(r: Region) -> tuple[float, float]:
            d = np.abs(r.offsets(X_WF)[self.rows]) / tol
            return float(np.sum(np.maximum(d - 1.0, 0.0) ** 2)), float(np.sum(d**2))

        return min(self.regions, key=excess)

    def residual(self, vkc: VirtualKinematicChain, data: pin.Data, q: np.ndarray) -> np.ndarray:
        X = data.oMf[vkc.frame_id(self.frame)]
        return self.nearest_region(X).offsets(X)[self.rows]

    def jacobian(self, vkc: VirtualKinematicChain, data: pin.Data, q: np.ndarray) -> np.ndarray:
        fid = vkc.frame_id(self.frame)
        X = data.oMf[fid]
        J = pin.getFrameJacobian(vkc.model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        return self.nearest_region(X).offsets_jacobian(X, J)[self.rows]
