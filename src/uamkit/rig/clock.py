"""The remote PC's clock: ticks at the rig's rate on the rig's time
(:mod:`uamkit.rig.timebase`), how late each started and how long it worked, the ticks skipped,
and the interpreter set up for real time while it runs."""

from __future__ import annotations

import contextlib
import gc
import sys
from collections.abc import Iterator

from uamkit.rig.record import FlightLog
from uamkit.rig.timebase import now, sleep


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


__all__ = ["FlightClock", "realtime"]
