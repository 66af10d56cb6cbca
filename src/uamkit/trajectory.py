"""Time parameterization of a waypoint path: a smooth reference within speed and acceleration
limits, at rest at both ends.

The geometric path is a cubic spline through the waypoints, parameterized by the cumulative
chord length in limit-normalized units; the path parameter then follows the quintic
minimum-jerk profile sigma(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5, whose duration is the
shortest that keeps every joint within its speed and acceleration limits.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import CubicSpline

# nominal limits of the reference (m/s, m/s^2 or rad/s, rad/s^2), by joint kind
SPEED = {"base_translation": 0.4, "base_rotation": 1.0, "arm": 1.0, "gripper": 0.02, "other": 0.3}
ACCELERATION = {
    "base_translation": 0.6,
    "base_rotation": 2.0,
    "arm": 3.0,
    "gripper": 0.1,
    "other": 0.5,
}
MIN_DURATION_S = 0.5


def joint_kind(name: str) -> str:
    """Which limit applies to a joint."""
    if name in ("base_x", "base_y", "base_z"):
        return "base_translation"
    if name in ("base_roll", "base_pitch", "base_yaw"):
        return "base_rotation"
    if name.startswith("arm_joint"):
        return "arm"
    if name == "gripper":
        return "gripper"
    return "other"


def minimum_jerk(tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """sigma(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 and its first two derivatives."""
    return (
        10 * tau**3 - 15 * tau**4 + 6 * tau**5,
        30 * tau**2 - 60 * tau**3 + 30 * tau**4,
        60 * tau - 180 * tau**2 + 120 * tau**3,
    )


@dataclass(frozen=True, eq=False)
class TimedPath:
    """q(t), q'(t), q''(t) of one path."""

    duration: float
    spline: CubicSpline | None
    length: float
    start: np.ndarray
    knots: np.ndarray = field(
        default_factory=lambda: np.zeros(1)
    )  # path parameter of each waypoint

    def waypoint_times(self, n: int) -> np.ndarray:
        """When the reference passes each of the ``n`` waypoints (s)."""
        if self.spline is None or self.length <= 0.0:
            return np.linspace(0.0, self.duration, n)
        grid = np.linspace(0.0, 1.0, 2001)
        target = np.clip(self.knots / self.length, 0.0, 1.0)
        tau = np.interp(target, minimum_jerk(grid)[0], grid)
        for _ in range(4):  # Newton on sigma(tau) = target (sigma' > 0 inside)
            s, ds, _ = minimum_jerk(tau)
            tau = np.clip(
                tau - np.where(ds > 1e-9, (s - target) / np.maximum(ds, 1e-9), 0.0), 0.0, 1.0
            )
        return tau * self.duration

    def __call__(self, t: float | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, qd, qdd) at time(s) ``t`` (clamped to [0, duration])."""
        tt = np.clip(np.asarray(t, dtype=float), 0.0, self.duration)
        if self.spline is None:
            shape = (*tt.shape, len(self.start))
            return np.broadcast_to(self.start, shape).copy(), np.zeros(shape), np.zeros(shape)
        tau = tt / self.duration
        s, ds, dds = minimum_jerk(tau)
        u = self.length * s
        du = self.length * ds / self.duration
        ddu = self.length * dds / self.duration**2
        q = self.spline(u)
        q1, q2 = self.spline(u, 1), self.spline(u, 2)
        du, ddu = np.asarray(du)[..., None], np.asarray(ddu)[..., None]
        return q, q1 * du, q2 * du**2 + q1 * ddu


def time_path(
    waypoints: np.ndarray, joint_names: list[str] | tuple[str, ...], speed_scale: float = 1.0
) -> TimedPath:
    """The fastest minimum-jerk timing of ``waypoints`` (T, n) within the nominal limits."""
    X = np.asarray(waypoints, dtype=float)
    vmax = np.array([SPEED[joint_kind(j)] for j in joint_names]) * speed_scale
    amax = np.array([ACCELERATION[joint_kind(j)] for j in joint_names]) * speed_scale
    steps = np.max(np.abs(np.diff(X, axis=0)) / vmax, axis=1)  # limit-normalized chord lengths
    knots = np.concatenate([[0.0], np.cumsum(steps)])
    keep = np.concatenate([[True], steps > 1e-9])
    X = X[keep]
    if len(X) < 2:
        return TimedPath(MIN_DURATION_S, None, 0.0, X[0], knots)
    u = knots[keep]
    spline = CubicSpline(u, X, axis=0, bc_type="natural")
    probe = TimedPath(1.0, spline, float(u[-1]), X[0], knots)
    _, v, a = probe(np.linspace(0.0, 1.0, 200))
    ratio_v = float(np.max(np.abs(v) / vmax))
    ratio_a = float(np.max(np.abs(a) / amax))
    duration = max(ratio_v, np.sqrt(ratio_a), MIN_DURATION_S)
    return TimedPath(duration, spline, float(u[-1]), X[0], knots)
