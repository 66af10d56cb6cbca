"""Eq. (2): the wrench of the four thrust generators on the body frame.

Generator i (yaw offset psi_i, gimbal centre d_i in F_B) with tilting angle alpha_i (about its
radial axis) and twisting angle beta_i (about the tangential axis) points its thrust T_i along

    R_Bi e_z,  R_Bi = R_z(psi_i) R_x(alpha_i) R_y(beta_i),
    f_i = T_i R_z(psi_i) [sin b, -sin a cos b, cos a cos b]^T.

The total wrench is u = [sum f_i; sum d_i x f_i] = [J_v; J_omega](alpha, beta) T, and in the
force form u = W F with F = [f_1; ...; f_4] (12) and W = [I I I I; [d_1]x ... [d_4]x] (6x12).
"""

from __future__ import annotations

import numpy as np

from uamkit.spatial import rot_x, rot_y, rot_z, skew


def generator_rotation(psi: float, alpha: float, beta: float) -> np.ndarray:
    """R_Bi: orientation of a quadcopter in the body frame."""
    return rot_z(psi) @ rot_x(alpha) @ rot_y(beta)


def generator_force(psi: float, alpha: float, beta: float, thrust: float) -> np.ndarray:
    """Thrust force f_i (N) of one generator in the body frame."""
    local = np.array([np.sin(beta), -np.sin(alpha) * np.cos(beta), np.cos(alpha) * np.cos(beta)])
    return thrust * (rot_z(psi) @ local)


def generator_angles(psi: float, force: np.ndarray) -> tuple[float, float, float]:
    """Inverse of :func:`generator_force`: (T, alpha, beta) giving ``force`` (body frame).

    beta lies in [-pi/2, pi/2], alpha in (-pi, pi]; a zero force gives (0, 0, 0).
    """
    f = rot_z(psi).T @ np.asarray(force, dtype=float)
    T = float(np.linalg.norm(f))
    if T < 1e-12:
        return 0.0, 0.0, 0.0
    beta = float(np.arcsin(np.clip(f[0] / T, -1.0, 1.0)))
    alpha = float(np.arctan2(-f[1], f[2]))
    return T, alpha, beta


def wrench_matrix(positions_m: np.ndarray) -> np.ndarray:
    """W (6 x 3n): maps stacked generator forces to the body wrench [force; torque]."""
    d = np.asarray(positions_m, dtype=float)
    W = np.zeros((6, 3 * len(d)))
    for i, di in enumerate(d):
        W[:3, 3 * i : 3 * i + 3] = np.eye(3)
        W[3:, 3 * i : 3 * i + 3] = skew(di)
    return W


def wrench_jacobians(
    positions_m: np.ndarray, yaw_offsets_rad: np.ndarray, alpha: np.ndarray, beta: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(J_v, J_omega), each 3 x n, with u = [J_v; J_omega] T (eq. 2)."""
    n = len(yaw_offsets_rad)
    Jv = np.zeros((3, n))
    Jw = np.zeros((3, n))
    for i in range(n):
        z = generator_force(yaw_offsets_rad[i], alpha[i], beta[i], 1.0)
        Jv[:, i] = z
        Jw[:, i] = np.cross(positions_m[i], z)
    return Jv, Jw


def wrench(
    positions_m: np.ndarray,
    yaw_offsets_rad: np.ndarray,
    thrust: np.ndarray,
    alpha: np.ndarray,
    beta: np.ndarray,
) -> np.ndarray:
    """u (6): body-frame force (N) and torque about the body origin (N m) of eq. (2)."""
    Jv, Jw = wrench_jacobians(positions_m, yaw_offsets_rad, alpha, beta)
    return np.concatenate([Jv @ thrust, Jw @ thrust])
