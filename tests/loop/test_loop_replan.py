"""Replanning off the control thread: the worker process starts and stops in one place, answers each request
tagged with its id, honours the deadline it is given, and never blocks the caller; the inline twin delivers
after its simulated latency."""

from __future__ import annotations

import time

import numpy as np
import pytest

from autopilot.clock import SimClock
from autopilot.config import load_vessel
from autopilot.records import PlanReason
from autopilot.replan import InlineReplanner, PlanRequest, ProcessReplanner
from autopilot.scenario import load_scenario
from planner.risk import initial_state
from planner.search import Status
from planner.trims import TrimLibrary
from planner.world import Goal, Pose, World


def _open_world() -> World:
    return World("open", Pose(0.0, 0.0, 0.0), Goal(2.0, 0.0, 0.2), (), footprint_radius_m=0.15)


def _req(i: int, world: World, deadline_s: float) -> PlanRequest:
    return PlanRequest(i, PlanReason.NEW_GOAL, world, initial_state(np.zeros(3)), 0.0, round(deadline_s * 1e9), None, 0)


def _wait(rp: ProcessReplanner, n: int, timeout_s: float) -> list:
    out: list = []
    end = time.monotonic() + timeout_s
    while len(out) < n and time.monotonic() < end:
        out.extend(rp.poll())
        time.sleep(0.01)
    return out


def test_process_replanner_answers_by_id_honours_the_deadline_and_stops():
    rp = ProcessReplanner(load_vessel(None))
    try:
        rp.start(wait_ready_s=60.0)
        assert rp.ready and rp.alive
        t0 = time.perf_counter()
        rp.submit(_req(7, _open_world(), 5.0))
        assert time.perf_counter() - t0 < 0.05          # submit never waits for the search
        assert rp.busy
        (resp,) = _wait(rp, 1, 30.0)
        assert resp.request_id == 7 and resp.result is not None and resp.result.status is Status.EXACT
        assert not rp.busy
        # a cold two-islands search builds its map tables first: past a 1 ms deadline it must stop, TIMEOUT
        hard = load_scenario("two-islands").world
        rp.submit(_req(8, hard, 0.001))
        (resp,) = _wait(rp, 1, 30.0)
        assert resp.request_id == 8 and resp.result.status is Status.TIMEOUT
        assert resp.planning_time_s < 1.0
    finally:
        rp.stop()
    assert not rp.alive
    rp.stop()  # idempotent


def test_newer_requests_supersede_queued_ones():
    rp = ProcessReplanner(load_vessel(None))
    try:
        rp.start()                      # no wait: the requests queue up while the worker starts
        for i in (1, 2, 3, 4):
            rp.submit(_req(i, _open_world(), 5.0))
        got = {r.request_id: r for r in _wait(rp, 4, 60.0)}
        assert set(got) == {1, 2, 3, 4}         # every request is answered exactly once
        assert got[4].result is not None and got[4].result.status is Status.EXACT
        assert got[1].dropped and got[2].dropped and got[3].dropped
        assert not rp.busy
    finally:
        rp.stop()


def test_inline_replanner_delivers_after_its_latency_on_the_sim_clock():
    clock = SimClock(0)
    rp = InlineReplanner(TrimLibrary(load_vessel(None)), clock, latency_ns=300_000_000)
    rp.submit(_req(1, _open_world(), 1.0))
    assert rp.busy and rp.poll() == []
    clock.set_ns(299_999_999)
    assert rp.poll() == []
    clock.set_ns(300_000_000)
    (resp,) = rp.poll()
    assert resp.request_id == 1 and resp.result.status is Status.EXACT and not rp.busy


def test_submit_before_start_is_an_error():
    with pytest.raises(RuntimeError):
        ProcessReplanner(load_vessel(None)).submit(_req(1, _open_world(), 1.0))
