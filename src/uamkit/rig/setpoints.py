"""From the allocation to what a stock Crazyflie takes, and back (the twin's firmware side).

With a passive gimbal, quadcopter i's attitude in the world is R_WB R_z(psi_i) R_x(alpha_i)
R_y(beta_i); the stock commander takes roll and pitch (degrees, ZYX Euler angles of that
attitude; cflib sends the pitch negated, as the firmware expects), a yaw rate (0: the gimbal
fixes the yaw, the quadcopter cannot turn about its axis) and a thrust command 0-65535, which
the rig's thrust curve maps to newtons. The stock attitude loop then turns the quadcopter, and
so the gimbal, until its thrust axis is where the allocation wants it.
"""

from __future__ import annotations

import math

import numpy as np

from uamkit.rig.config import RadioConfig

COMMAND_MAX = 65535


def quad_attitude(R_WB: np.ndarray, Rz: np.ndarray, alpha: float, beta: float) -> np.ndarray:
    """World attitude of a quadcopter on its gimbal: R_WB R_z(psi) R_x(alpha) R_y(beta)."""
    ca, sa, cb, sb = math.cos(alpha), math.sin(alpha), math.cos(beta), math.sin(beta)
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, ca, -sa], [0.0, sa, ca]])
    Ry = np.array([[cb, 0.0, sb], [0.0, 1.0, 0.0], [-sb, 0.0, cb]])
    return R_WB @ Rz @ Rx @ Ry


def roll_pitch_yaw(R: np.ndarray) -> tuple[float, float, float]:
    """ZYX Euler angles (rad) of R = R_z(yaw) R_y(pitch) R_x(roll)."""
    pitch = math.asin(max(-1.0, min(1.0, -R[2, 0])))
    return math.atan2(R[2, 1], R[2, 2]), pitch, math.atan2(R[1, 0], R[0, 0])


def thrust_axis(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """The body z axis of R_z(yaw) R_y(pitch) R_x(roll)."""
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array([cy * sp * cr + sy * sr, sy * sp * cr - cy * sr, cp * cr])


def gimbal_angles(
    R_WB: np.ndarray, Rz: np.ndarray, axis_W: np.ndarray, alpha_near: float
) -> tuple[float, float]:
    """(alpha, beta) that point a generator's thrust along the world direction ``axis_W``:
    l = R_z^T R_WB^T axis = [sin b, -sin a cos b, cos a cos b]; alpha taken within half a turn
    of ``alpha_near`` (the tilting gimbal is continuous)."""
    l = Rz.T @ R_WB.T @ axis_W
    beta = math.asin(max(-1.0, min(1.0, float(l[0]))))
    alpha = math.atan2(-float(l[1]), float(l[2]))
    alpha = alpha_near + (alpha - alpha_near + math.pi) % (2 * math.pi) - math.pi
    return alpha, beta


def _curve(radios: RadioConfig, x: float) -> float:
    return sum(c * x**k for k, c in enumerate(radios.thrust_curve))


def command_to_thrust(radios: RadioConfig, command: int) -> float:
    """Thrust (N) of a quadcopter at a thrust command."""
    x = min(max(command, 0), COMMAND_MAX) / COMMAND_MAX
    return radios.thrust_max_n * _curve(radios, x)


def thrust_to_command(radios: RadioConfig, thrust_n: float) -> int:
    """The thrust command (0-65535) nearest ``thrust_n``, by bisection on the rising curve."""
    y = min(max(thrust_n / radios.thrust_max_n, 0.0), 1.0)
    lo, hi = 0.0, 1.0
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if _curve(radios, mid) < y:
            lo = mid
        else:
            hi = mid
    return round(0.5 * (lo + hi) * COMMAND_MAX)
