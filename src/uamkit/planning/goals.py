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


def _wrap(a: np.ndarray) -> np.ndarray:
    """Angles wrapped to [-pi, pi)."""
    return (np.asarray(a) + np.pi) % TWO_PI - np.pi


@dataclass(frozen=True, eq=False)
class Region:
    """A Task Space Region (Berenson, Srinivasa and Kuffner, IJRR 2011): a frame is in it when
    E = X_W_region^-1 X_WF X_offset^-1 has coordinates (x, y, z, roll, pitch, yaw) within
    ``lower`` .. ``upper`` (m, rad; the rotation R_E = R_z(yaw) R_y(pitch) R_x(roll)).
    ``X_offset`` is the frame's pose in the region frame at zero coordinates (Berenson's
    T_w^e). An angle interval of 2 pi or more is the whole circle: that angle is free. Pitch
    bounds must lie inside (-pi/2, pi/2), where the angles are regular."""

    X_W: pin.SE3
    lower: np.ndarray
    upper: np.ndarray
    X_offset: pin.SE3 = field(default_factory=pin.SE3.Identity)

    def __post_init__(self) -> None:
        lo = np.asarray(self.lower, dtype=float).reshape(-1)
        hi = np.asarray(self.upper, dtype=float).reshape(-1)
        if lo.shape != (6,) or hi.shape != (6,):
            raise ValueError(
                f"a region's bounds are 6 numbers each (x, y, z, roll, pitch, yaw), got "
                f"{lo.size} and {hi.size}"
            )
        if np.any(hi < lo):
            k = int(np.flatnonzero(hi < lo)[0])
            raise ValueError(
                f"a region's upper bound is below its lower one in {COORDINATES[k]}: "
                f"{hi[k]:g} < {lo[k]:g}"
            )
        if not (hi[4] - lo[4] >= TWO_PI or (lo[4] > -np.pi / 2 and hi[4] < np.pi / 2)):
            raise ValueError(
                f"a region's pitch bounds must lie inside (-pi/2, pi/2) or span the whole "
                f"circle, got [{lo[4]:g}, {hi[4]:g}]"
            )
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)

    @property
    def free(self) -> np.ndarray:
        """Which coordinates are free (angles whose interval is the whole circle)."""
        out = np.zeros(6, dtype=bool)
        out[3:] = self.upper[3:] - self.lower[3:] >= TWO_PI - 1e-9
        return out

    @property
    def centre(self) -> np.ndarray:
        """The middle of every interval."""
        return 0.5 * (self.lower + self.upper)

    @property
    def half_width(self) -> np.ndarray:
        """Half of every interval."""
        return 0.5 * (self.upper - self.lower)

    def coordinates(self, X_WF: pin.SE3) -> np.ndarray:
        """(x, y, z, roll, pitch, yaw) of ``X_WF`` in the region (angles as matrixToRpy)."""
        E = self.X_W.actInv(X_WF * self.X_offset.inverse())
        return np.concatenate([E.translation, pin.rpy.matrixToRpy(E.rotation)])

    def offsets(self, X_WF: pin.SE3) -> np.ndarray:
        """Coordinates less the centre (angles wrapped about it)."""
        d = self.coordinates(X_WF) - self.centre
        d[3:] = _wrap(d[3:])
        return d

    def pose(self, coordinates: np.ndarray) -> pin.SE3:
        """The frame's world pose at ``coordinates`` of the region."""
        c = np.asarray(coordinates, dtype=float)
        E = pin.SE3(pin.rpy.rpyToMatrix(*c[3:]), c[:3].copy())
        return self.X_W * E * self.X_offset

    def nearest(self, X_WF: pin.SE3) -> np.ndarray:
        """The coordinates in the region nearest to those of ``X_WF`` (each one clipped)."""
        d = self.offsets(X_WF)
        h = self.half_width
        d = np.where(self.free, d, np.clip(d, -h, h))
        return self.centre + d

    def sample(self, rng: np.random.Generator) -> np.ndarray:
        """Coordinates drawn uniformly in the region."""
        return rng.uniform(self.lower, self.upper)


COORDINATES = ("x", "y", "z", "roll", "pitch", "yaw")


@dataclass(frozen=True, eq=False)
class RegionGoal:
    """A frame anywhere in one of ``regions`` (a set of Task Space Regions: a grasp from any
    of a box's sides, say). The residual is each constrained coordinate's offset from the
    centre of the region nearest to the frame's pose; its tolerance is that coordinate's
    half-width, or the point tolerance where the region is narrower (a region of zero size is
    a point goal with those tolerances). The optimizer chooses where in the region to end, with
    the path; the verifier checks membership (every coordinate within its interval). The
    regions must leave the same angles free."""

    frame: str
    regions: tuple[Region, ...]
    position_tolerance_m: float = 0.005
    rotation_tolerance_rad: float = 0.03
    name: str = "region"

    def __post_init__(self) -> None:
        if not self.regions:
            raise ValueError("a region goal needs at least one region")
        if any(not np.array_equal(r.free, self.regions[0].free) for r in self.regions):
            raise ValueError("the regions of one goal must leave the same angles free")
        for r in self.regions[1:]:
            if not np.allclose(r.half_width, self.regions[0].half_width):
                raise ValueError("the regions of one goal must have the same size")

    @property
    def rows(self) -> np.ndarray:
        """The coordinates the goal constrains (not the free angles)."""
        return np.flatnonzero(~self.regions[0].free)

    def tolerance(self) -> np.ndarray:
        """Per-component bound on |r|: the half-width, at least the point tolerance."""
        point = np.array([self.position_tolerance_m] * 3 + [self.rotation_tolerance_rad] * 3)
        return np.maximum(self.regions[0].half_width, point)[self.rows]

    def band(self) -> np.ndarray:
        """Per component, how far from the centre the goal is as good as at it (the region's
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
        region = self.nearest_region(X)
        J = pin.getFrameJacobian(vkc.model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        R_reg = region.X_W.rotation
        # the point X_WF X_offset^-1 moves with the frame: v = v_F + w x (p - p_F)
        lever = (X * region.X_offset.inverse()).translation - X.translation
        skew = np.array(
            [[0.0, -lever[2], lever[1]], [lever[2], 0.0, -lever[0]], [-lever[1], lever[0], 0.0]]
        )
        J_lin = R_reg.T @ (J[:3] - skew @ J[3:])
        rpy = region.coordinates(X)[3:]
        J_ang = pin.rpy.computeRpyJacobianInverse(rpy, pin.WORLD) @ (R_reg.T @ J[3:])
        return np.vstack([J_lin, J_ang])[self.rows]
