"""The loop watchdog: a named thread, independent of the loop thread, that zeroes thrust when the loop stalls.

ArduPilot's habit: the loop increments a tick counter every cycle (`Scheduler.ticks`); the
watchdog samples it every `poll_ns` and, if it has not changed for more than `timeout_ns`
(default 0.2 s), calls `zero_thrust()` and reports a `WatchdogEvent` through `on_event`.  While
the stall lasts it repeats `zero_thrust()` every `timeout_ns` (a thruster whose own command timeout
would otherwise keep the last setpoint keeps receiving zeros).  When the counter moves again it
reports the recovery.  Exceptions from the callbacks are counted, never propagated: the safety net
must not die.

It measures time with a real clock (default `MonotonicClock`): it guards against a real stall,
and in lockstep sim time can stand still for long real stretches without anything being wrong,
so running it against a `SimClock` makes no sense.  It waits on a `threading.Event`, so `stop()`
returns within one poll interval.  The one thread is created in `start()`, named `name`, and
joined in `stop()`; the composition root starts it right before the loop runs and stops it after.
"""

from __future__ import annotations

import threading
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from autopilot.clock import Clock, MonotonicClock

DEFAULT_TIMEOUT_NS = 200_000_000


@dataclass(frozen=True)
class WatchdogEvent:
    """A stall detected (`kind` "stall"), thrust zeroed again during it ("repeat"), or its end ("recovered")."""

    t_ns: int
    kind: str
    stalled_ns: int  # time since the tick counter last moved
    ticks: int  # the counter's value
    zero_thrust_ok: bool = True  # False if the zero_thrust callback raised


class Watchdog:
    """Calls `zero_thrust()` if `ticks()` stops changing for more than `timeout_ns` (see module docstring)."""

    def __init__(
        self,
        ticks: Callable[[], int],
        zero_thrust: Callable[[], None],
        timeout_ns: int = DEFAULT_TIMEOUT_NS,
        *,
        clock: Clock | None = None,
        poll_ns: int | None = None,
        on_event: Callable[[WatchdogEvent], None] | None = None,
        name: str = "riskpilot-watchdog",
        max_events: int = 256,
    ) -> None:
        if timeout_ns <= 0:
            raise ValueError(f"timeout_ns must be > 0, got {timeout_ns}")
        self._ticks = ticks
        self._zero_thrust = zero_thrust
        self.timeout_ns = int(timeout_ns)
        self.poll_ns = int(poll_ns) if poll_ns is not None else max(1_000_000, self.timeout_ns // 10)
        if self.poll_ns <= 0:
            raise ValueError("poll_ns must be > 0")
        self.clock: Clock = clock if clock is not None else MonotonicClock()
        self._on_event = on_event
        self.name = name
        self.trips = 0  # stalls detected
        self.zero_calls = 0  # zero_thrust() calls made
        self.errors = 0  # callbacks that raised
        self.events: deque[WatchdogEvent] = deque(maxlen=max_events)
        self._stalled = False
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    @property
    def stalled(self) -> bool:
        """True while the watchdog considers the loop stalled."""
        return self._stalled

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def start(self) -> None:
        """Start the watchdog thread (the stall timer starts now: a loop that never ticks trips it)."""
        if self.running:
            raise RuntimeError(f"watchdog {self.name!r} is already running")
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name=self.name, daemon=True)
        self._thread.start()

    def stop(self, timeout_s: float = 2.0) -> None:
        """Stop and join the thread (idempotent)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
            self._thread = None

    def __enter__(self) -> Watchdog:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _report(self, event: WatchdogEvent) -> None:
        self.events.append(event)
        if self._on_event is not None:
            try:
                self._on_event(event)
            except Exception:
                self.errors += 1

    def _zero(self) -> bool:
        self.zero_calls += 1
        try:
            self._zero_thrust()
            return True
        except Exception:
            self.errors += 1
            return False

    def _read_ticks(self) -> int | None:
        try:
            return int(self._ticks())
        except Exception:
            self.errors += 1
            return None

    def _run(self) -> None:
        clock = self.clock
        last_ticks = self._read_ticks()
        last_change = clock.now_ns()
        last_zero = last_change
        poll_s = self.poll_ns / 1e9
        while not self._stop.wait(poll_s):
            now = clock.now_ns()
            ticks = self._read_ticks()
            if ticks is not None and ticks != last_ticks:
                last_ticks, last_change = ticks, now
                if self._stalled:
                    self._stalled = False
                    self._report(WatchdogEvent(now, "recovered", 0, ticks))
                continue
            stalled_ns = now - last_change
            if stalled_ns <= self.timeout_ns:
                continue
            shown = last_ticks if last_ticks is not None else -1
            if not self._stalled:
                self._stalled = True
                self.trips += 1
                ok = self._zero()
                last_zero = now
                self._report(WatchdogEvent(now, "stall", stalled_ns, shown, ok))
            elif now - last_zero >= self.timeout_ns:
                ok = self._zero()
                last_zero = now
                self._report(WatchdogEvent(now, "repeat", stalled_ns, shown, ok))
