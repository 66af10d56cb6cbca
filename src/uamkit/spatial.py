"""Small rigid-body helpers on top of Pinocchio's SE(3) types.

Notation: ``X_AB`` is the pose of frame B in frame A (a :class:`pinocchio.SE3`), ``R_AB`` its
rotation and ``p_AB`` its translation. Euler angles are roll-pitch-yaw (fixed x-y-z axes,
R = Rz(yaw) Ry(pitch) Rx(roll)), as in URDF and in the paper. Quaternions say their order
in the name (``quat_wxyz``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pinocchio as pin

Vec3 = tuple[float, float, float]
VecLike = Sequence[float] | np.ndarray


def skew(v: Sequence[float]) -> np.ndarray:
    """The 3x3 matrix [v]x with [v]x w = v x w."""
    x, y, z = v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b for two 3-vectors (np.cross's generality costs tens of us in the control loops)."""
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


def rot_x(a: float) -> np.ndarray:
    """Rotation about x by ``a`` rad."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    """Rotation about y by ``a`` rad."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    """Rotation about z by ``a`` rad."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rpy_to_matrix(rpy: VecLike) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll)."""
    return np.asarray(pin.rpy.rpyToMatrix(float(rpy[0]), float(rpy[1]), float(rpy[2])))


def matrix_to_rpy(R: np.ndarray) -> np.ndarray:
    """Inverse of :func:`rpy_to_matrix` (pitch in [-pi/2, pi/2])."""
    return np.asarray(pin.rpy.matrixToRpy(np.asarray(R, dtype=float)))


def se3(xyz: VecLike = (0.0, 0.0, 0.0), rpy: VecLike = (0.0, 0.0, 0.0)) -> pin.SE3:
    """Pose from a translation (m) and roll-pitch-yaw angles (rad)."""
    return pin.SE3(rpy_to_matrix(rpy), np.asarray(xyz, dtype=float))


def se3_to_xyz_rpy(X: pin.SE3) -> tuple[np.ndarray, np.ndarray]:
    """Translation (m) and roll-pitch-yaw (rad) of a pose."""
    return np.array(X.translation), matrix_to_rpy(X.rotation)


def quat_wxyz(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix."""
    q = pin.Quaternion(np.asarray(R, dtype=float))
    q.normalize()
    return np.array([q.w, q.x, q.y, q.z])


def rotation_error(R_current: np.ndarray, R_target: np.ndarray) -> np.ndarray:
    """Rotation vector of R_current^T R_target (rad), the body-frame attitude error."""
    return np.asarray(pin.log3(R_current.T @ R_target))


def inertia_about_origin(mass: float, com: np.ndarray, inertia_com: np.ndarray) -> np.ndarray:
    """Parallel-axis theorem: inertia about the frame origin of a body with CoM ``com``."""
    c = np.asarray(com, dtype=float)
    return np.asarray(inertia_com) + mass * (float(c @ c) * np.eye(3) - np.outer(c, c))


def matrix_to_xyz_intrinsic(R: np.ndarray) -> np.ndarray:
    """Angles (a, b, c) with R = R_x(a) R_y(b) R_z(c): the virtual base's roll-pitch-yaw joints."""
    r02 = float(R[0, 2])
    b = math.asin(min(max(r02, -1.0), 1.0))
    if abs(r02) < 1.0 - 1e-9:
        a = math.atan2(-float(R[1, 2]), float(R[2, 2]))
        c = math.atan2(-float(R[0, 1]), float(R[0, 0]))
    else:  # gimbal lock: put everything into a
        a = math.atan2(float(R[2, 1]), float(R[1, 1]))
        c = 0.0
    return np.array([a, b, c])


def rotation_angle(R_a: np.ndarray, R_b: np.ndarray) -> np.ndarray:
    """The angle of R_a^T R_b (rad) for rotations (..., 3, 3): acos((trace - 1) / 2)."""
    trace = np.einsum("...ij,...ij->...", R_a, R_b)
    return np.arccos(np.clip((trace - 1.0) / 2.0, -1.0, 1.0))
