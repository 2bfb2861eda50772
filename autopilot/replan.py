"""Replanning off the control thread: a planner worker process, and an in-line twin for lockstep runs.

Both implement `Replanner`: `submit(PlanRequest)` never blocks; `poll()` returns the responses
that have arrived, each tagged with its request id; `busy` says whether a request is
outstanding.  The loop keeps flying its plan (or holds) meanwhile and adopts a result only at a
safe point (autopilot.executor).

`ProcessReplanner` owns the only process riskpilot starts for planning: one worker made with
the 'spawn' start method (no inherited threads, locks or file descriptors from the loop
process), started by `start()` and stopped by `stop()` (a sentinel, then join, then terminate
after a timeout), both visible in `Autopilot.start/stop` and usable as a context manager.  The
request and response queues are `multiprocessing` queues; their feeder threads (one per queue,
created by multiprocessing on the first put) are the only threads this module creates.  The
worker builds its own Planner (trim library and map caches persist across requests), drains its
request queue to the newest request (older ones are answered DROPPED: a newer state supersedes
them) and gives the planner the request's deadline on CLOCK_MONOTONIC (shared between
processes) as its Budget.

`InlineReplanner` plans synchronously in `submit` with an expansion budget only (no clock), and
releases the response `latency_ns` later on the injected (sim) clock, so a lockstep run sees a
realistic planning delay and stays deterministic.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import queue
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any, Protocol

from autopilot.blas_threads import limit_blas_threads
from autopilot.clock import Clock, MonotonicClock
from autopilot.executor import AdoptionPoint
from autopilot.records import PlanReason
from planner.maneuvers import Maneuver
from planner.plan import Plan
from planner.risk import Sample, StatState, propagate_maneuver
from planner.search import Budget, Planner, PlanResult, Status
from planner.trims import TrimLibrary
from planner.vessel import VesselConfig
from planner.world import World


@dataclass(frozen=True)
class PlanRequest:
    """What the planner is asked: plan in `world` (its start = the adoption pose) from `start`."""

    request_id: int
    reason: PlanReason
    world: World
    start: StatState
    t0_abs_s: float                     # mission time at the adoption point (moving obstacles)
    deadline_ns: int                    # planner budget, relative: this long after the search starts
    point: AdoptionPoint | None         # None: adopt at once (holding)
    t_request_ns: int
    max_expansions: int = 20000
    no_risk: bool = False
    prefix: tuple[Maneuver, ...] = ()   # the active plan's rest up to the adoption point: `start` is carried
    #                                     through it (planner model, no risk) to give the planner's start state


@dataclass(frozen=True)
class PlanResponse:
    request_id: int
    result: PlanResult | None           # None: dropped (superseded) or failed with `error`
    planning_time_s: float              # wall time of the search (inline: the simulated latency)
    error: str = ""
    dropped: bool = False
    start: StatState | None = None      # the start state the planner was given (after the prefix)
    band: tuple[Sample, ...] = ()       # the plan's predicted error statistics every BAND_STEP_S (plan_band)


class Replanner(Protocol):
    @property
    def busy(self) -> bool: ...

    def start(self) -> None: ...

    def stop(self) -> None: ...

    def submit(self, request: PlanRequest) -> None: ...

    def poll(self) -> list[PlanResponse]: ...


def _strip(result: PlanResult) -> PlanResult:
    """The result without the search tree (never needed by the loop; large to pickle)."""
    return replace(result, tree=()) if result.tree else result


def start_state(planner: Planner, req: PlanRequest) -> StatState:
    """The planner's start: the request's state (error and covariance now) carried through `prefix` with the
    planner's own error model and termination rules (planner.risk.propagate_maneuver, no obstacles), i.e.
    the mean and covariance of the error predicted at the adoption point given what is known now."""
    st = req.start
    for m in req.prefix:
        st = propagate_maneuver(planner.trims, req.world, st, m, planner.cfg.planner.dt_obs_s, with_risk=False)
    return StatState(0.0, st.ebar, st.Sigma, st.nu_ref, 1.0)


BAND_STEP_S = 0.25   # step of the predicted band the executor interpolates (plan_band)


def plan_band(planner: Planner, req: PlanRequest, start: StatState, plan: Plan | None) -> tuple[Sample, ...]:
    """The predicted error statistics along `plan` from `start`, every BAND_STEP_S of each maneuver (and at
    its start and end): planner.risk.propagate_maneuver without obstacle tests, the same model and termination
    rules as the plan's risk.  The executor's band interpolates these linearly; the planner's own samples
    (one per dt_obs interval, at its obstacle test) are too sparse for that: the start-from-rest and
    trim-switch transients bend within one interval (at the start of a plan from rest the interpolated mean
    along-track error was 1.5-2.5 sd off).  Unconditioned on the obstacles: the band of the vessel, not of the
    planner's survivors.  About 1 ms per 10 s of plan once the planner's model cache is warm (30 ms cold)."""
    if plan is None:
        return ()
    out: list[Sample] = []
    st = start
    for m in plan.maneuvers:
        st = propagate_maneuver(planner.trims, req.world, st, m, BAND_STEP_S, samples=out, with_risk=False)
    return tuple(out)


def run_request(planner: Planner, req: PlanRequest,
                clock_ns: Callable[[], int] | None) -> tuple[PlanResult, StatState]:
    """One search for `req` and the start state it used; with `clock_ns`, the deadline runs from now."""
    deadline = None if clock_ns is None else clock_ns() + req.deadline_ns
    budget = Budget(req.max_expansions, deadline, clock_ns)
    start = start_state(planner, req)
    result = planner.plan(req.world, start, t0_abs=req.t0_abs_s, no_risk=req.no_risk, budget=budget)
    return _strip(result), start


# --- worker process ---------------------------------------------------------------------------


def _die_with_parent() -> None:
    """Ask the kernel to SIGTERM this worker when the process that started it dies (Linux
    PR_SET_PDEATHSIG), so a `kill -9` of the service does not leave an orphan planner behind."""
    try:
        import ctypes
        import signal

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGTERM), 0, 0, 0)  # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):
        pass  # not Linux: systemd's cgroup still stops the worker on the boat


def _worker_main(cfg: VesselConfig, requests: Any, responses: Any) -> None:
    """Entry point of the planner process: serve requests until the None sentinel."""
    _die_with_parent()
    limit_blas_threads(1)
    clock = MonotonicClock()
    planner = Planner(TrimLibrary(cfg))
    responses.put(("ready", None))
    while True:
        req = requests.get()
        if req is None:
            return
        # newest request wins: drain what queued up meanwhile
        while True:
            try:
                nxt = requests.get_nowait()
            except queue.Empty:
                break
            if nxt is None:
                responses.put(("response", PlanResponse(req.request_id, None, 0.0, dropped=True)))
                return
            responses.put(("response", PlanResponse(req.request_id, None, 0.0, dropped=True)))
            req = nxt
        t0 = clock.now_ns()
        try:
            result, start = run_request(planner, req, clock.now_ns)
            band = plan_band(planner, req, start, result.plan)
            responses.put(("response", PlanResponse(req.request_id, result, (clock.now_ns() - t0) * 1e-9,
                                                    start=start, band=band)))
        except Exception as exc:  # a planner bug must not kill the worker: report it as a failure
            responses.put(("response", PlanResponse(req.request_id, None, (clock.now_ns() - t0) * 1e-9,
                                                    error=f"{type(exc).__name__}: {exc}")))


class ProcessReplanner:
    """The planner in its own process (see the module docstring)."""

    def __init__(self, cfg: VesselConfig, start_method: str = "spawn", name: str = "riskpilot-planner") -> None:
        self.cfg = cfg
        self._ctx: Any = mp.get_context(start_method)
        self._name = name
        self._proc: Any = None
        self._req: Any = None
        self._resp: Any = None
        self._outstanding: set[int] = set()
        self.ready = False

    @property
    def busy(self) -> bool:
        return bool(self._outstanding)

    @property
    def alive(self) -> bool:
        return self._proc is not None and self._proc.is_alive()

    def start(self, wait_ready_s: float = 0.0) -> None:
        """Start the worker (idempotent); optionally wait until it has built its planner."""
        if self._proc is not None:
            return
        self._req = self._ctx.Queue()
        self._resp = self._ctx.Queue()
        self._proc = self._ctx.Process(target=_worker_main, args=(self.cfg, self._req, self._resp),
                                       name=self._name, daemon=True)
        self._proc.start()
        if wait_ready_s > 0:
            clock = MonotonicClock()  # start-up wait only: real time whatever clock the loop runs on
            end_ns = clock.now_ns() + int(wait_ready_s * 1e9)
            while not self.ready and clock.now_ns() < end_ns and self._proc.is_alive():
                try:
                    kind, _ = self._resp.get(timeout=0.05)
                except queue.Empty:
                    continue
                if kind == "ready":
                    self.ready = True

    def stop(self, timeout_s: float = 5.0) -> None:
        """Ask the worker to finish, join it, terminate it if it does not (idempotent)."""
        if self._proc is None:
            return
        with contextlib.suppress(OSError, ValueError):
            self._req.put(None)
        self._proc.join(timeout_s)
        if self._proc.is_alive():
            self._proc.terminate()
            self._proc.join(1.0)
        for q in (self._req, self._resp):
            q.close()
            q.cancel_join_thread()
        self._proc = None
        self._outstanding.clear()

    def __enter__(self) -> ProcessReplanner:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def submit(self, request: PlanRequest) -> None:
        if self._proc is None:
            raise RuntimeError("ProcessReplanner.submit before start()")
        self._outstanding.add(request.request_id)
        self._req.put(request)

    def poll(self) -> list[PlanResponse]:
        out: list[PlanResponse] = []
        if self._resp is None:
            return out
        while True:
            try:
                kind, payload = self._resp.get_nowait()
            except queue.Empty:
                break
            if kind == "ready":
                self.ready = True
                continue
            self._outstanding.discard(payload.request_id)
            out.append(payload)
        if self._outstanding and self._proc is not None and not self._proc.is_alive():
            out.extend(PlanResponse(i, None, 0.0, error="planner process died") for i in sorted(self._outstanding))
            self._outstanding.clear()
        return out


# --- inline (lockstep) ------------------------------------------------------------------------


class InlineReplanner:
    """Plans in `submit` (expansion budget only) and delivers `latency_ns` later on `clock`."""

    def __init__(self, trims: TrimLibrary, clock: Clock, latency_ns: int = 500_000_000,
                 planner: Planner | None = None) -> None:
        self.planner = planner or Planner(trims)
        self.clock = clock
        self.latency_ns = int(latency_ns)
        self._due: list[tuple[int, PlanResponse]] = []
        self.cpu_s = 0.0            # wall time spent planning (not part of any deterministic output)
        self.fail_next: Status | None = None    # test hook: answer the next request with this status

    @property
    def busy(self) -> bool:
        return bool(self._due)

    def start(self) -> None:
        return None

    def stop(self) -> None:
        self._due.clear()

    def submit(self, request: PlanRequest) -> None:
        superseded = [(t, PlanResponse(r.request_id, None, 0.0, dropped=True)) for t, r in self._due]
        wall = MonotonicClock()  # compute-cost accounting only (the result is delivered on self.clock)
        t_wall = wall.now_ns()
        start: StatState | None = None
        band: tuple[Sample, ...] = ()
        if self.fail_next is not None:
            result = PlanResult(self.fail_next, None, 0.0, 1.0, float("inf"), 0, 0, 0)
            self.fail_next = None
        else:
            result, start = run_request(self.planner, request, None)
            band = plan_band(self.planner, request, start, result.plan)
        self.cpu_s += (wall.now_ns() - t_wall) * 1e-9
        ready = self.clock.now_ns() + self.latency_ns
        self._due = [*superseded, (ready, PlanResponse(request.request_id, result, self.latency_ns * 1e-9,
                                                                       start=start, band=band))]

    def poll(self) -> list[PlanResponse]:
        now = self.clock.now_ns()
        out = [r for t, r in self._due if t <= now]
        self._due = [(t, r) for t, r in self._due if t > now]
        return out
