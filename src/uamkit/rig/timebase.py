"""The rig's time: the wall clock's, times the rig file's ``time_scale``.

1 on a real rig; below 1 the twin and the loop both run slower than the wall clock, on a
machine that cannot keep the two in real time beside each other. Every rate, period and timeout
of the rig file is in the rig's seconds, so the flight is the same one, given more wall time per
tick. Every reading of time in the rig's processes that the flight depends on goes through
:func:`now` and :func:`sleep` (the links' connection timeouts stay on the wall clock).
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Iterator

from uamkit.errors import ParameterError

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
        raise ParameterError("time_scale", scale, "a number in (0, 1]")
    before = _scale
    _since, _scale = (now(), time.monotonic()), scale
    try:
        yield
    finally:
        _since, _scale = (now(), time.monotonic()), before


__all__ = ["now", "scaled_time", "sleep", "time_scale"]
