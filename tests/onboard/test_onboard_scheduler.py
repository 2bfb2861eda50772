"""The scheduler: exact periods on a SimClock, misses and skips counted (no burst), health figures, real time."""

from __future__ import annotations

import threading

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from autopilot.clock import MonotonicClock, SimClock
from autopilot.scheduler import (
    DEFAULT_RATE_HZ,
    LoopHealth,
    Scheduler,
    Task,
    _percentile,
    period_ns_from_hz,
)
from autopilot.schemas import json_schema

MS = 1_000_000
S = 1_000_000_000


def recorder(log: list[int], clock: SimClock | None = None, compute_ns: dict[int, int] | None = None):
    """A task fn that logs its start time and, on run k, takes compute_ns[k] of sim time."""

    def fn(t_ns: int) -> None:
        k = len(log)
        log.append(t_ns)
        if clock is not None and compute_ns and k in compute_ns:
            clock.advance_ns(compute_ns[k])

    return fn


def test_default_rate_is_20_hz_and_period_rounds_to_ns() -> None:
    assert DEFAULT_RATE_HZ == 20.0
    assert period_ns_from_hz(20.0) == 50 * MS
    assert period_ns_from_hz(50.0) == 20 * MS
    assert period_ns_from_hz(3.0) == 333_333_333
    with pytest.raises(ValueError):
        period_ns_from_hz(0.0)


@pytest.mark.parametrize("rate_hz", [20.0, 50.0])
def test_simclock_runs_exact_periods_and_returns_at_until(rate_hz: float) -> None:
    clock = SimClock(start_ns=7)
    log: list[int] = []
    period = period_ns_from_hz(rate_hz)
    sched = Scheduler(clock, [Task("control", period, period // 2, recorder(log))])
    sched.run(until_ns=7 + S)
    n = round(rate_hz)
    assert log == [7 + k * period for k in range(n)]
    assert clock.now_ns() == 7 + S
    h = sched.health()
    assert (h.cycles, h.misses, h.overruns, h.skipped) == (n, 0, 0, 0)
    assert (h.jitter_p50_ns, h.jitter_p99_ns, h.jitter_max_ns) == (0, 0, 0)
    assert h.task("control").runs == n


def test_consecutive_runs_continue_the_phase() -> None:
    clock = SimClock()
    log: list[int] = []
    sched = Scheduler(clock, [Task("control", 50 * MS, 10 * MS, recorder(log))])
    for step in range(1, 11):
        sched.run(until_ns=step * 100 * MS)
    assert log == [k * 50 * MS for k in range(20)]


def test_multirate_table_runs_each_task_at_its_rate_higher_priority_first() -> None:
    clock = SimClock()
    order: list[tuple[str, int]] = []

    def make(name: str):
        return lambda t: order.append((name, t))

    tasks = [
        Task("telemetry", 250 * MS, 5 * MS, make("telemetry")),
        Task("health", S, 1 * MS, make("health"), priority=-1),
        Task("control", 50 * MS, 25 * MS, make("control"), priority=10),
    ]
    sched = Scheduler(clock, tasks)
    assert [t.name for t in sched.tasks] == ["control", "telemetry", "health"]
    sched.run(until_ns=2 * S)
    counts = {n: sum(1 for name, _ in order if name == n) for n in ("control", "telemetry", "health")}
    assert counts == {"control": 40, "telemetry": 8, "health": 2}
    assert order[:3] == [("control", 0), ("telemetry", 0), ("health", 0)]
    assert sched.health().cycles == 40  # every wake-up is a control release


def test_slow_run_is_a_miss_and_an_overrun_later_releases_are_skipped_not_burst() -> None:
    clock = SimClock()
    log: list[int] = []
    # run 5 (released at 250 ms) takes 120 ms: ends at 370 ms, past the releases at 300 and 350 ms
    sched = Scheduler(clock, [Task("control", 50 * MS, 25 * MS, recorder(log, clock, {5: 120 * MS}))])
    sched.run(until_ns=S)
    assert log[:6] == [0, 50 * MS, 100 * MS, 150 * MS, 200 * MS, 250 * MS]
    assert log[6] == 400 * MS  # next release in the future, phase kept
    assert all(t % (50 * MS) == 0 for t in log)
    assert min(np.diff(log)) >= 50 * MS  # never two runs closer than a period: no burst
    h = sched.health()
    th = h.task("control")
    assert (th.misses, th.overruns, th.skipped) == (1, 1, 2)
    assert len(log) == 20 - 2
    assert (th.compute_max_ns, th.compute_last_ns) == (120 * MS, 0)


def test_overrun_within_the_period_is_not_a_miss() -> None:
    clock = SimClock()
    log: list[int] = []
    sched = Scheduler(clock, [Task("control", 50 * MS, 25 * MS, recorder(log, clock, {3: 30 * MS, 4: 50 * MS}))])
    sched.run(until_ns=500 * MS)
    th = sched.health().task("control")
    assert (th.overruns, th.misses, th.skipped) == (2, 0, 0)  # ending exactly at the next release is on time
    assert log == [k * 50 * MS for k in range(10)]


def test_low_priority_task_delayed_by_a_slow_one_shows_lateness() -> None:
    clock = SimClock()
    fast: list[int] = []
    slow: list[int] = []
    tasks = [
        Task("control", 50 * MS, 25 * MS, recorder(fast, clock, {0: 20 * MS}), priority=1),
        Task("telemetry", 100 * MS, 10 * MS, recorder(slow)),
    ]
    sched = Scheduler(clock, tasks)
    sched.run(until_ns=200 * MS)
    assert slow == [20 * MS, 100 * MS]
    h = sched.health()
    assert h.task("telemetry").lateness_max_ns == 20 * MS
    assert h.jitter_max_ns == 20 * MS
    assert h.misses == 0


def test_compute_statistics_are_nearest_rank_over_the_window() -> None:
    clock = SimClock()
    log: list[int] = []
    compute = {k: (k + 1) * MS for k in range(100)}  # 1..100 ms, period 200 ms: no misses
    sched = Scheduler(clock, [Task("t", 200 * MS, 50 * MS, recorder(log, clock, compute))], stats_window=100)
    sched.run(until_ns=100 * 200 * MS)
    th = sched.health().task("t")
    assert th.runs == 100
    assert (th.compute_p99_ns, th.compute_max_ns, th.compute_last_ns) == (99 * MS, 100 * MS, 100 * MS)
    assert th.overruns == 50


def test_stop_from_a_task_and_from_a_callable() -> None:
    clock = SimClock()
    log: list[int] = []
    sched: Scheduler

    def fn(t: int) -> None:
        log.append(t)
        if len(log) == 3:
            sched.stop()

    sched = Scheduler(clock, [Task("t", 50 * MS, 10 * MS, fn)])
    sched.run()
    assert len(log) == 3 and sched.stopped
    log2: list[int] = []
    s2 = Scheduler(SimClock(), [Task("t", 50 * MS, 10 * MS, recorder(log2))])
    s2.run(stop=lambda: len(log2) >= 5)
    assert len(log2) == 5


def test_task_table_validation() -> None:
    with pytest.raises(ValueError):
        Task("t", 0, 1, lambda t: None)
    with pytest.raises(ValueError):
        Task("t", 10, 11, lambda t: None)
    with pytest.raises(ValueError):
        Task("", 10, 5, lambda t: None)
    with pytest.raises(ValueError):
        Scheduler(SimClock(), [])
    with pytest.raises(ValueError):
        Scheduler(SimClock(), [Task("a", 10, 5, lambda t: None), Task("a", 20, 5, lambda t: None)])


def test_loop_health_is_a_loggable_message_with_units() -> None:
    schema = json_schema(LoopHealth)
    props = schema["properties"]
    assert props["jitter_p99_ns"]["x-unit"] == "ns"
    assert props["misses"]["x-unit"] == "1"
    assert schema["properties"]["tasks"]["type"] == "array"


@settings(max_examples=60, deadline=None)
@given(st.lists(st.integers(min_value=0, max_value=160 * MS), min_size=1, max_size=40))
def test_single_task_on_simclock_starts_only_on_releases_and_counts_misses_and_skips(compute: list[int]) -> None:
    period = 50 * MS
    clock = SimClock()
    log: list[int] = []
    sched = Scheduler(clock, [Task("t", period, 25 * MS, recorder(log, clock, dict(enumerate(compute))))])
    sched.run(stop=lambda: len(log) >= len(compute))
    assert all(t % period == 0 for t in log)
    assert all(b - a >= period for a, b in zip(log, log[1:]))
    th = sched.health().task("t")
    assert th.misses == sum(1 for c in compute if c > period)
    assert th.skipped == sum(-(-(c - period) // period) for c in compute if c > period)
    assert th.overruns == sum(1 for c in compute if c > 25 * MS)
    assert th.compute_max_ns == max(compute)
    assert th.lateness_max_ns == 0  # catch-up never starts a run late on a SimClock


@settings(max_examples=100, deadline=None)
@given(st.lists(st.integers(min_value=0, max_value=10**9), min_size=1, max_size=300))
def test_percentiles_are_ordered_nearest_rank_samples(samples: list[int]) -> None:
    p50, p99, mx = _percentile(samples, 50), _percentile(samples, 99), _percentile(samples, 100)
    assert p50 <= p99 <= mx == max(samples)
    assert p50 in samples and p99 in samples
    # nearest rank: at least q% of the samples are <= the value
    assert sum(1 for s in samples if s <= p99) >= 0.99 * len(samples)
    assert int(np.percentile(samples, 50, method="inverted_cdf")) == p50


def test_real_time_50_hz_on_monotonic_clock_keeps_its_rate() -> None:
    clock = MonotonicClock()
    log: list[int] = []
    sched = Scheduler(clock, [Task("control", 20 * MS, 10 * MS, recorder(log))])
    t0 = clock.now_ns()
    sched.run(until_ns=t0 + 600 * MS)
    assert 28 <= len(log) <= 31
    h = sched.health()
    periods = np.diff(log)
    # absolute deadlines: no drift.  The median period, not the mean: one late wake-up of a loaded shared
    # machine moves the mean but not the median; a scheduler that slept a period after each tick (relative
    # deadlines) would show its per-tick overhead in every period.  The jitter figures themselves (p99 of 30
    # ticks is their maximum) belong to bench/bench_loop.py, which prints them against the 5-ms target.
    assert abs(float(np.median(periods)) - 20 * MS) < 0.5 * MS
    assert abs(float(log[-1] - log[0]) - (len(log) - 1) * 20 * MS) < 20 * MS
    assert h.misses <= 2
    print(f"real-time 50 Hz: jitter p50 {h.jitter_p50_ns / 1e3:.0f} us, p99 {h.jitter_p99_ns / 1e3:.0f} us, "
          f"max {h.jitter_max_ns / 1e3:.0f} us, misses {h.misses}")


def test_stop_is_thread_safe_on_a_real_clock() -> None:
    clock = MonotonicClock()
    sched = Scheduler(clock, [Task("control", 20 * MS, 10 * MS, lambda t: None)])
    th = threading.Thread(target=sched.run, name="test-loop")
    th.start()
    threading.Event().wait(0.1)
    sched.stop()
    th.join(1.0)
    assert not th.is_alive()
    assert sched.ticks >= 3


def test_cheap_counters_match_the_health_snapshot() -> None:
    clock = SimClock()
    log: list[int] = []
    sched = Scheduler(clock, [Task("control", 50 * MS, 25 * MS, recorder(log, clock, {2: 60 * MS, 5: 30 * MS}))])
    sched.run(until_ns=S)
    h = sched.health()
    assert (sched.misses, sched.overruns, sched.ticks) == (h.misses, h.overruns, h.cycles) == (1, 2, len(log))


def test_task_exceptions_end_run_unless_an_error_handler_is_given() -> None:
    def boom(t: int) -> None:
        raise RuntimeError("sensor parse")

    with pytest.raises(RuntimeError):
        Scheduler(SimClock(), [Task("t", 50 * MS, 10 * MS, boom)]).run(until_ns=S)
    seen: list[tuple[str, str]] = []
    log: list[int] = []
    sched = Scheduler(SimClock(), [Task("control", 50 * MS, 10 * MS, recorder(log), priority=1),
                                   Task("telemetry", 100 * MS, 10 * MS, boom)],
                      on_error=lambda name, exc: seen.append((name, str(exc))))
    sched.run(until_ns=S)
    assert len(log) == 20  # control unaffected
    h = sched.health()
    assert h.task("telemetry").errors == 10 == h.errors == len(seen)
    assert seen[0] == ("telemetry", "sensor parse")


@settings(max_examples=40, deadline=None)
@given(st.lists(st.integers(min_value=0, max_value=70 * MS), min_size=4, max_size=40),
       st.lists(st.integers(min_value=0, max_value=30 * MS), min_size=4, max_size=40))
def test_jitter_statistics_are_ordered_and_the_max_is_the_worst_lateness(fast: list[int], slow: list[int]) -> None:
    clock = SimClock()
    a: list[int] = []
    b: list[int] = []
    tasks = [Task("control", 50 * MS, 25 * MS, recorder(a, clock, dict(enumerate(fast))), priority=1),
             Task("telemetry", 100 * MS, 20 * MS, recorder(b, clock, dict(enumerate(slow))))]
    sched = Scheduler(clock, tasks)
    sched.run(until_ns=2 * S)
    h = sched.health()
    assert 0 <= h.jitter_p50_ns <= h.jitter_p99_ns <= h.jitter_max_ns
    assert h.jitter_max_ns == max(t.lateness_max_ns for t in h.tasks)
    for th in h.tasks:
        assert th.lateness_p99_ns <= th.lateness_max_ns
        assert th.compute_p99_ns <= th.compute_max_ns
    assert h.misses == sum(t.misses for t in h.tasks) == sched.misses
