"""The closed loop's random inputs: measurement, estimation and communication noise, and the
communication delay."""

from __future__ import annotations

import collections
import math
from typing import Any

import numpy as np

from uamkit.sim.config import SimConfig


class Noise:
    """The run's noise, drawn from its generator in blocks (one call per block instead of
    several per tick). Rows: motion capture (position, attitude, velocity, rate), commands
    (thrusts and angles, on the way to the platform), onboard (gimbal angle and rate
    estimates), arm (encoders)."""

    BLOCK = 512

    def __init__(self, rng: np.random.Generator, cfg: SimConfig):
        self.rng = rng
        rep = np.repeat
        self.sigma = {
            "mocap": np.concatenate(
                [
                    rep(cfg.mocap_position_noise_m, 3),
                    rep(cfg.mocap_attitude_noise_rad, 3),
                    rep(cfg.mocap_velocity_noise_m_s, 3),
                    rep(cfg.mocap_rate_noise_rad_s, 3),
                ]
            ),
            "command": np.concatenate(
                [rep(cfg.command_noise_n, 4), rep(cfg.command_angle_noise_rad, 8)]
            ),
            "onboard": np.concatenate(
                [rep(cfg.imu_angle_noise_rad, 8), rep(cfg.imu_rate_noise_rad_s, 8)]
            ),
            "arm": rep(cfg.joint_noise_rad, 3),
        }
        self.blocks = {k: np.empty((0, len(v))) for k, v in self.sigma.items()}
        self.at = dict.fromkeys(self.sigma, 0)

    def _draw(self, kind: str) -> np.ndarray:
        i = self.at[kind]
        block = self.blocks[kind]
        if i == len(block):
            block = self.rng.standard_normal((self.BLOCK, len(self.sigma[kind])))
            block *= self.sigma[kind]
            self.blocks[kind], i = block, 0
        self.at[kind] = i + 1
        return block[i]

    def mocap(self) -> np.ndarray:
        """Position, attitude, velocity and rate noise of one motion-capture sample (12,)."""
        return self._draw("mocap")

    def command(self) -> np.ndarray:
        """Thrust (4) and gimbal-angle (8) noise of one command on its way (12,)."""
        return self._draw("command")

    def onboard(self) -> np.ndarray:
        """Gimbal angle (8) and rate (8) estimate noise of one onboard tick (16,)."""
        return self._draw("onboard")

    def arm(self) -> np.ndarray:
        """Encoder noise of the arm joints (3,)."""
        return self._draw("arm")


class Delay:
    """A queue that delivers what was sent ``ticks`` physics ticks earlier, or later by up to
    ``jitter`` ticks in steps of ``step`` (drawn from ``rng``); a message that arrives after a
    newer one is dropped (the receiver keeps the newest)."""

    def __init__(
        self,
        ticks: int,
        initial: Any,
        jitter: int = 0,
        step: int = 1,
        rng: np.random.Generator | None = None,
    ):
        self.ticks = ticks
        self.queue: collections.deque[tuple[int, int, Any]] = collections.deque()
        self.current = initial
        self.sent = -1
        self.jitter_steps = jitter // step if rng is not None else 0
        self.step, self.rng = step, rng
        self.first_arrival = math.inf  # the earliest arrival still queued (with jitter)

    def send(self, tick: int, value: Any) -> None:
        """Send ``value`` at ``tick``."""
        arrival = tick + self.ticks
        if self.jitter_steps:
            arrival += self.step * int(self.rng.integers(0, self.jitter_steps + 1))  # type: ignore[union-attr]
            self.first_arrival = min(self.first_arrival, arrival)
        self.queue.append((arrival, tick, value))

    def receive(self, tick: int) -> Any:
        """The newest value that has arrived by ``tick``."""
        if not self.jitter_steps:
            while self.queue and self.queue[0][0] <= tick:
                self.current = self.queue.popleft()[2]
            return self.current
        if tick < self.first_arrival:  # nothing has arrived yet (most strides)
            return self.current
        for item in [q for q in self.queue if q[0] <= tick]:
            self.queue.remove(item)
            if item[1] > self.sent:
                self.sent, self.current = item[1], item[2]
        self.first_arrival = min((q[0] for q in self.queue), default=math.inf)
        return self.current
