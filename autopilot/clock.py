"""The only module that reads the wall clock: integer-nanosecond clocks injected everywhere else."""

from __future__ import annotations

import threading
import time
from typing import Protocol


class Clock(Protocol):
    """Time source: `now_ns()` and `sleep_until_ns(t_ns)` (absolute deadlines, no drifting sleeps)."""

    def now_ns(self) -> int: ...

    def sleep_until_ns(self, t_ns: int) -> None: ...


class MonotonicClock:
    """Real time onboard: CLOCK_MONOTONIC in ns."""

    def now_ns(self) -> int:
        return time.monotonic_ns()

    def sleep_until_ns(self, t_ns: int) -> None:
        while True:
            dt = t_ns - time.monotonic_ns()
            if dt <= 0:
                return
            time.sleep(dt / 1e9)


class WallClock:
    """UTC wall time in ns, only for stamping files and metadata (never for control)."""

    def now_ns(self) -> int:
        return time.time_ns()

    def sleep_until_ns(self, t_ns: int) -> None:
        while True:
            dt = t_ns - time.time_ns()
            if dt <= 0:
                return
            time.sleep(dt / 1e9)


class SimClock:
    """Simulated time advanced by the simulator (lockstep): the loop's sleeps return at once.

    `sleep_until_ns` jumps time forward to the deadline if the deadline is in the future, so a
    loop run against it proceeds as fast as the CPU allows while seeing exact periods.
    """

    def __init__(self, start_ns: int = 0) -> None:
        self._t = int(start_ns)
        self._lock = threading.Lock()

    def now_ns(self) -> int:
        return self._t

    def advance_ns(self, dt_ns: int) -> int:
        if dt_ns < 0:
            raise ValueError("time cannot go backwards")
        with self._lock:
            self._t += int(dt_ns)
            return self._t

    def set_ns(self, t_ns: int) -> None:
        with self._lock:
            if t_ns < self._t:
                raise ValueError("time cannot go backwards")
            self._t = int(t_ns)

    def sleep_until_ns(self, t_ns: int) -> None:
        with self._lock:
            if t_ns > self._t:
                self._t = int(t_ns)
