"""The remote PC's clock: ticks at the rig's rate on the rig's time, how late each started and
how long it worked, the ticks skipped, and the interpreter set up for real time while it runs.

The rig's time (:func:`now`, :func:`sleep`) is the wall clock's, times the rig file's
``time_scale``: 1 on a real rig; below 1 the twin and the loop both run slower than the wall
clock, on a machine that cannot keep the two in real time beside each other (every period and
timeout of the rig file stays in the rig's seconds, so the flight is the same one, given more
wall time per tick). Every reading of time in the rig's processes goes through it.
"""

from __future__ import annotations

import contextlib
import gc
import sys
import time
from collections.abc import Iterator
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from uamkit.rig.record import FlightLog

# the rig's time is _since[0] + (time.monotonic() - _since[1]) * _scale
_since = (time.monotonic(), time.monotonic())
_scale = 1.0


def now() -> float:
    """The rig's time (s; monotonic, its origin arbitrary)."""
    return _since[0] + (time.monotonic() - _since[1]) * _scale


def sleep(seconds: float) -> None:
    """Sleep ``seconds`` of the rig's time."""
    time.sleep(max(0.0, seconds) / _scale)


def time_scale() -> float:
    """The rig's seconds per wall-clock second."""
    return _scale


@contextlib.contextmanager
def scaled_time(scale: float) -> Iterator[None]:
    """The rig's time runs at ``scale`` of the wall clock's meanwhile, on from where it was."""
    global _since, _scale  # one clock per process, as the wall clock is one
    if not 0.0 < scale <= 1.0:
        raise ValueError(f"time scale must be in (0, 1], got {scale}")
    before = _scale
    _since, _scale = (now(), time.monotonic()), scale
    try:
        yield
    finally:
        _since, _scale = (now(), time.monotonic()), before


@contextlib.contextmanager
def realtime() -> Iterator[None]:
    """No full garbage collection meanwhile (one stalled the loop by 90 ms: what exists is
    frozen, the young generation is collected in the ticks' spare time) and the link threads
    (the servo SDK polls its port) handed the interpreter often."""
    gc.collect()
    gc.freeze()
    gc.disable()
    switch = sys.getswitchinterval()
    sys.setswitchinterval(0.0005)
    try:
        yield
    finally:
        gc.enable()
        gc.unfreeze()
        sys.setswitchinterval(switch)


class FlightClock:
    """Tick ``k`` is due at ``t0 + k dt``; a tick that cannot start by its deadline is skipped
    (counted, with when)."""

    def __init__(self, dt: float):
        self.dt = dt
        self.t0 = 0.0
        self.timing: list[tuple[float, float]] = []  # (late, work) per tick, s
        self.skipped: list[float] = []  # when ticks were skipped

    def start(self) -> float:
        """Tick 0 is now (returned)."""
        self.t0 = now()
        return self.t0

    def record(self, k: int, start: float, log: FlightLog) -> None:
        """Tick ``k`` started at ``start`` and has done its work."""
        work = now() - start
        late = start - (self.t0 + k * self.dt)
        self.timing.append((late, work))
        log.write(
            "/timing", {"t": start, "tick": k, "late_s": late, "period_s": self.dt, "work_s": work}
        )

    def next(self, k: int) -> int:
        """The next tick that can still start by its deadline, waited for."""
        k_next = max(k + 1, int((now() - self.t0) / self.dt))
        self.skipped += [now()] * (k_next - k - 1)
        pause = self.t0 + k_next * self.dt - now()
        if pause > 0.004:
            gc.collect(0)
        pause = self.t0 + k_next * self.dt - now()
        if pause > 0:
            sleep(pause)
        return k_next

    def missed(self, now: float, rate_hz: int) -> float | None:
        """The share of the last second's ticks that started late or were skipped (None: less
        than half a second flown)."""
        recent = self.timing[-rate_hz:]
        if len(recent) < rate_hz // 2:
            return None
        late = sum(late > self.dt for late, _ in recent) / len(recent)
        return late + sum(1 for t in self.skipped if now - t < 1.0) / rate_hz


__all__ = ["FlightClock", "now", "realtime", "scaled_time", "sleep", "time_scale"]
