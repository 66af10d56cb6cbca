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
