"""The watchdog zeroes thrust when a real loop stalls (> 0.2 s), reports it, and stays quiet while the loop runs."""

from __future__ import annotations

import threading
import time

import pytest

from autopilot.clock import MonotonicClock
from autopilot.scheduler import Scheduler, Task
from autopilot.watchdog import Watchdog, WatchdogEvent

MS = 1_000_000


class Thruster:
    """Records when zero thrust was commanded (monotonic ns)."""

    def __init__(self) -> None:
        self.zeroed_ns: list[int] = []

    def zero(self) -> None:
        self.zeroed_ns.append(time.monotonic_ns())


def test_a_stalled_loop_gets_zero_thrust_within_its_timeout_and_recovery_is_reported() -> None:
    thruster = Thruster()
    events: list[WatchdogEvent] = []
    clock = MonotonicClock()
    marks: dict[str, int] = {}
    runs = [0]

    def control(t_ns: int) -> None:
        runs[0] += 1
        if runs[0] == 10:
            marks["stall_start"] = time.monotonic_ns()
            time.sleep(0.6)
            marks["stall_end"] = time.monotonic_ns()

    sched = Scheduler(clock, [Task("control", 20 * MS, 10 * MS, control)])
    wd = Watchdog(lambda: sched.ticks, thruster.zero, timeout_ns=200 * MS, on_event=events.append)
    loop = threading.Thread(target=sched.run, kwargs={"until_ns": clock.now_ns() + 1_200 * MS}, name="test-loop")
    with wd:
        assert any(t.name == "riskpilot-watchdog" for t in threading.enumerate())
        loop.start()
        loop.join(3.0)
    assert not wd.running
    assert wd.trips == 1
    kinds = [e.kind for e in events]
    assert kinds[0] == "stall" and kinds[-1] == "recovered"
    assert set(kinds) <= {"stall", "repeat", "recovered"}
    # zero thrust came 0.2 s (+ one poll interval and scheduling slack) after the last tick
    delay_s = (thruster.zeroed_ns[0] - marks["stall_start"]) / 1e9
    assert 0.2 <= delay_s <= 0.32, delay_s
    assert events[0].stalled_ns > 200 * MS
    # during the 0.6 s stall it repeated the zero about every 0.2 s, and stopped once the loop ticked again
    assert 2 <= len(thruster.zeroed_ns) <= 3
    assert all(t < marks["stall_end"] + 30 * MS for t in thruster.zeroed_ns)
    assert not wd.stalled


def test_a_running_loop_never_trips_it() -> None:
    thruster = Thruster()
    clock = MonotonicClock()
    sched = Scheduler(clock, [Task("control", 50 * MS, 25 * MS, lambda t: None)])  # 20 Hz
    with Watchdog(lambda: sched.ticks, thruster.zero, timeout_ns=200 * MS) as wd:
        sched.run(until_ns=clock.now_ns() + 600 * MS)
    assert wd.trips == 0 and thruster.zeroed_ns == []


def test_a_loop_that_never_starts_trips_it_and_failing_callbacks_are_counted_not_fatal() -> None:
    calls: list[int] = []

    def broken_zero() -> None:
        calls.append(1)
        raise RuntimeError("CAN bus gone")

    def broken_report(e: WatchdogEvent) -> None:
        raise RuntimeError("logger gone")

    wd = Watchdog(lambda: 0, broken_zero, timeout_ns=50 * MS, poll_ns=5 * MS, on_event=broken_report)
    wd.start()
    time.sleep(0.2)
    assert wd.running  # still alive after the callbacks raised
    wd.stop()
    assert wd.trips == 1
    assert len(calls) >= 2  # the stall and at least one repeat
    assert wd.errors >= 2 * len(calls) - 1
    assert wd.events[0].zero_thrust_ok is False


def test_start_stop_is_explicit_and_idempotent() -> None:
    wd = Watchdog(lambda: 0, lambda: None, timeout_ns=100 * MS, name="wd-test")
    wd.start()
    with pytest.raises(RuntimeError):
        wd.start()
    t0 = time.monotonic()
    wd.stop()
    wd.stop()
    assert time.monotonic() - t0 < 0.1  # the thread waits on an event, not a sleep
    assert "wd-test" not in [t.name for t in threading.enumerate()]
    with pytest.raises(ValueError):
        Watchdog(lambda: 0, lambda: None, timeout_ns=0)
