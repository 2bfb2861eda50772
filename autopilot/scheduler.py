"""The fixed-rate scheduler: a declarative task table run on absolute deadlines from the injected clock.

Timing model (docs/onboard.md, "Timing"):

* Each task `k` has releases ``r_k(n) = t0 + n * period_ns``.  The scheduler sleeps to the earliest
  pending release with ``clock.sleep_until_ns`` and computes the next one as ``next += period``
  (no ``sleep(dt)``, so there is no drift: an overlong cycle never shifts the phase of later ones).
* When several tasks are due at one wake-up they run one after the other, higher ``priority``
  first, ties in table order (ArduPilot's table order).  Tasks are not pre-empted.
* Every run is measured with the same clock: ``lateness = start - release`` (the jitter figure),
  ``compute = end - start``.  ``compute > budget_ns`` is an *overrun*; ending after the task's next
  release (``end > release + period``) is a *deadline miss*.
* Catch-up policy: after a late run the releases that already passed are *skipped and counted*
  (``skipped``), the task runs again at its next release still in the future.  It never runs
  twice in a row to catch up (no burst), and the phase is kept.
* ``fn(t_ns)`` receives the clock time at the start of its run (stamp messages with it).

With ``autopilot.clock.SimClock`` sleeps jump time forward, so a lockstep run sees exact periods and
runs as fast as the CPU allows; a task that is "slow" in sim time advances the SimClock itself.
"""

from __future__ import annotations

import math
import threading
from collections import deque
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field

from autopilot.clock import Clock

DEFAULT_RATE_HZ = 20.0
DEFAULT_STATS_WINDOW = 2048  # samples kept per statistic (p50/p99 are over the last this many)


def period_ns_from_hz(rate_hz: float) -> int:
    """The period of a rate, rounded to whole ns (20 Hz -> 50_000_000)."""
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f"rate must be a positive finite number of Hz, got {rate_hz!r}")
    return round(1e9 / rate_hz)


@dataclass(frozen=True)
class Task:
    """One row of the task table: what runs, how often, and the compute time it may take."""

    name: str
    period_ns: int
    budget_ns: int
    fn: Callable[[int], None] = field(compare=False, repr=False)
    priority: int = 0  # higher runs first when several tasks are due at the same wake-up

    def __post_init__(self) -> None:
        if not self.name:
            raise ValueError("a task needs a name")
        if self.period_ns <= 0:
            raise ValueError(f"task {self.name!r}: period_ns must be > 0, got {self.period_ns}")
        if not (0 < self.budget_ns <= self.period_ns):
            raise ValueError(f"task {self.name!r}: budget_ns must be in (0, period_ns], got {self.budget_ns}")

    @property
    def rate_hz(self) -> float:
        return 1e9 / self.period_ns


def _count(doc: str) -> int:
    return field(default=0, metadata={"unit": "1", "doc": doc})


@dataclass(frozen=True)
class TaskHealth:
    """Counters and timing of one task since the scheduler started (times over the last stats window)."""

    name: str
    period_ns: int
    budget_ns: int
    runs: int = _count("completed runs")
    overruns: int = _count("runs whose compute time exceeded budget_ns")
    misses: int = _count("runs that ended after the task's next release")
    skipped: int = _count("releases skipped to catch up after late runs")
    compute_last_ns: int = 0
    compute_p99_ns: int = 0
    compute_max_ns: int = 0
    lateness_p99_ns: int = 0
    lateness_max_ns: int = 0
    errors: int = _count("runs that raised (only with Scheduler(on_error=...); else the exception ends run())")


@dataclass(frozen=True)
class LoopHealth:
    """Loop health, published every health cycle: counts since start, jitter over the stats window.

    ``jitter_*_ns`` is the start lateness (start - release) of every task run; ``cycles`` counts
    scheduler wake-ups (each runs one or more due tasks).
    """

    t_ns: int
    cycles: int = _count("scheduler wake-ups")
    misses: int = _count("deadline misses, all tasks")
    overruns: int = _count("budget overruns, all tasks")
    skipped: int = _count("skipped releases, all tasks")
    jitter_p50_ns: int = 0
    jitter_p99_ns: int = 0
    jitter_max_ns: int = 0
    tasks: tuple[TaskHealth, ...] = ()
    errors: int = _count("task runs that raised, all tasks")
    # (the loop's, not the scheduler's: filled in by autopilot.loop before it is recorded)
    status_texts_dropped: int = _count("failsafe status texts dropped before a telemetry message carried them")

    def task(self, name: str) -> TaskHealth:
        for t in self.tasks:
            if t.name == name:
                return t
        raise KeyError(name)


def _percentile(samples: Iterable[int], q: float) -> int:
    """Nearest-rank percentile (q in [0, 100]) of integer samples; 0 when there are none."""
    data = sorted(samples)
    if not data:
        return 0
    rank = max(1, math.ceil(q / 100.0 * len(data)))
    return data[rank - 1]


class _TaskState:
    """Mutable bookkeeping of one task (only the loop thread writes it)."""

    __slots__ = ("task", "next_ns", "runs", "overruns", "misses", "skipped", "errors", "compute", "lateness",
                 "compute_last_ns", "compute_max_ns", "lateness_max_ns")

    def __init__(self, task: Task, window: int) -> None:
        self.task = task
        self.next_ns = 0
        self.runs = self.overruns = self.misses = self.skipped = self.errors = 0
        self.compute: deque[int] = deque(maxlen=window)
        self.lateness: deque[int] = deque(maxlen=window)
        self.compute_last_ns = self.compute_max_ns = self.lateness_max_ns = 0

    def health(self) -> TaskHealth:
        t = self.task
        return TaskHealth(t.name, t.period_ns, t.budget_ns, self.runs, self.overruns, self.misses, self.skipped,
                          self.compute_last_ns, _percentile(self.compute, 99), self.compute_max_ns,
                          _percentile(self.lateness, 99), self.lateness_max_ns, self.errors)


class Scheduler:
    """Runs a task table on absolute deadlines from `clock` (see the module docstring for the timing model).

    `run()` may be called again after it returns (lockstep harnesses step it with `until_ns`): the
    release times continue where they were.  `stop()` may be called from any thread.  An exception
    from a task ends `run()` unless `on_error(task_name, exc)` is given: then it is counted in the
    task's `errors`, reported, and the run is timed like any other.
    """

    def __init__(self, clock: Clock, tasks: Sequence[Task], stats_window: int = DEFAULT_STATS_WINDOW,
                 on_error: Callable[[str, Exception], None] | None = None) -> None:
        if not tasks:
            raise ValueError("the task table is empty")
        names = [t.name for t in tasks]
        if len(set(names)) != len(names):
            raise ValueError(f"task names must be unique, got {names}")
        if stats_window < 1:
            raise ValueError("stats_window must be >= 1")
        self.clock = clock
        self.on_error = on_error
        order = sorted(range(len(tasks)), key=lambda i: (-tasks[i].priority, i))
        self._states = [_TaskState(tasks[i], stats_window) for i in order]
        self._stop = threading.Event()
        self._started = False
        self._cycles = 0
        self._jitter: deque[int] = deque(maxlen=stats_window)
        self._jitter_max = 0

    @property
    def tasks(self) -> tuple[Task, ...]:
        """The table in run order (priority, then table order)."""
        return tuple(s.task for s in self._states)

    @property
    def ticks(self) -> int:
        """Wake-ups so far: the counter the watchdog watches (read from any thread)."""
        return self._cycles

    @property
    def misses(self) -> int:
        """Deadline misses of all tasks so far (cheap: for the per-cycle loop_overrun check; `health()` sorts)."""
        return sum(s.misses for s in self._states)

    @property
    def overruns(self) -> int:
        """Budget overruns of all tasks so far (cheap)."""
        return sum(s.overruns for s in self._states)

    def stop(self) -> None:
        """Ask `run` to return at its next wake-up (thread-safe; also interrupts a later `run` at once)."""
        self._stop.set()

    @property
    def stopped(self) -> bool:
        return self._stop.is_set()

    def run(self, until_ns: int | None = None, stop: Callable[[], bool] | None = None) -> None:
        """Run the table until `stop()` is called, `stop` returns True, or the clock reaches `until_ns`.

        With `until_ns` every release before it runs and the call returns with the clock at
        `until_ns` (it sleeps the remainder), so consecutive `run(until_ns=t)` calls step time
        exactly.  The first call sets the phase: every task's first release is the clock's now.
        """
        clock = self.clock
        if not self._started:
            t0 = clock.now_ns()
            for s in self._states:
                s.next_ns = t0
            self._started = True
        while not self._stop.is_set() and not (stop is not None and stop()):
            release = min(s.next_ns for s in self._states)
            if until_ns is not None and release >= until_ns:
                if clock.now_ns() < until_ns:
                    clock.sleep_until_ns(until_ns)
                return
            clock.sleep_until_ns(release)
            if self._stop.is_set() or (stop is not None and stop()):
                return
            self._cycles += 1
            self._run_due(clock.now_ns())

    def _run_due(self, wake_ns: int) -> None:
        clock = self.clock
        for s in self._states:
            if s.next_ns > wake_ns:
                continue
            release = s.next_ns
            start = clock.now_ns()
            if self.on_error is None:
                s.task.fn(start)
            else:
                try:
                    s.task.fn(start)
                except Exception as exc:  # counted and reported; the table keeps running
                    s.errors += 1
                    self.on_error(s.task.name, exc)
            end = clock.now_ns()
            compute = end - start
            lateness = start - release
            s.runs += 1
            s.compute.append(compute)
            s.compute_last_ns = compute
            s.compute_max_ns = max(s.compute_max_ns, compute)
            s.lateness.append(lateness)
            s.lateness_max_ns = max(s.lateness_max_ns, lateness)
            self._jitter.append(lateness)
            self._jitter_max = max(self._jitter_max, lateness)
            if compute > s.task.budget_ns:
                s.overruns += 1
            period = s.task.period_ns
            s.next_ns = release + period
            behind = end - s.next_ns
            if behind > 0:  # ended after the next release: a miss; skip the releases already past
                s.misses += 1
                n_skip = -(-behind // period)
                s.skipped += n_skip
                s.next_ns += n_skip * period

    def health(self) -> LoopHealth:
        """A snapshot of the loop health (call it from the loop thread, e.g. from a health task)."""
        tasks = tuple(s.health() for s in self._states)
        return LoopHealth(
            t_ns=self.clock.now_ns(),
            cycles=self._cycles,
            misses=sum(t.misses for t in tasks),
            overruns=sum(t.overruns for t in tasks),
            skipped=sum(t.skipped for t in tasks),
            jitter_p50_ns=_percentile(self._jitter, 50),
            jitter_p99_ns=_percentile(self._jitter, 99),
            jitter_max_ns=self._jitter_max,
            tasks=tasks,
            errors=sum(t.errors for t in tasks),
        )
