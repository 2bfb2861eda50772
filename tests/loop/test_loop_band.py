"""The predicted band the executor flags and records: the replanner's plan_band, every BAND_STEP_S."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from autopilot.clock import SimClock
from autopilot.config import load_vessel
from autopilot.executor import PendingPlan, PlanExecutor
from autopilot.records import PlanReason
from autopilot.replan import BAND_STEP_S, InlineReplanner, PlanRequest, plan_band
from autopilot.replan_manager import ReplanManager, ReplanSettings
from planner.plan import parse_plan
from planner.risk import evaluate_plan, initial_state, propagate_maneuver
from planner.search import Planner
from planner.trims import TrimLibrary
from planner.world import Goal, Pose, World

WORLD = World("open", Pose(0.0, 0.0, 0.0), Goal(30.0, 0.0, 0.2), (), None, (), 0.15)


@pytest.fixture(scope="module")
def trims():
    return TrimLibrary(load_vessel(None))


def _truth(trims, plan, t_s: float) -> np.ndarray:
    """Mean and variance of the along-track error at plan time t_s, propagated to exactly there (no obstacles)."""
    st = initial_state()
    m = plan.maneuvers[0]
    st = propagate_maneuver(trims, WORLD, st, dataclasses.replace(m, duration_s=t_s), 10.0, with_risk=False)
    return np.array([st.ebar[3], st.Sigma[3, 3]])


def _band_at(trims, plan, samples, dt, t_s: float) -> np.ndarray:
    ex = PlanExecutor(trims)
    ex.offer(PendingPlan(plan, 1, samples, None, sample_dt_s=dt))
    ex.step(0, np.zeros(2), 0.0, np.zeros(3))
    b = ex.band(t_s)
    assert b is not None
    return np.array([b.mean[3], b.sd[3] ** 2])


def test_the_fine_band_follows_the_start_from_rest_transient_where_the_planners_samples_do_not(trims):
    """Trim a from rest: the along-track mean bends within the first dt_obs (2 s) interval.  Interpolating the
    planner's samples misses it by several sd; the band every 0.25 s follows it."""
    plan = parse_plan("ab", trims, WORLD.start)
    req = PlanRequest(1, PlanReason.NEW_GOAL, WORLD, initial_state(), 0.0, 10**9, None, 0)
    fine = plan_band(Planner(trims), req, initial_state(), plan)
    coarse = evaluate_plan(trims, WORLD, list(plan.maneuvers), trims.cfg.planner.dt_obs_s).samples
    assert len(fine) == sum(1 + round(m.duration_s / BAND_STEP_S) for m in plan.maneuvers)
    worst_fine = worst_coarse = 0.0
    for t in (0.5, 0.75, 1.0, 1.25, 1.6):
        want = _truth(trims, plan, t)
        got_f = _band_at(trims, plan, fine, BAND_STEP_S, t)
        got_c = _band_at(trims, plan, coarse, 0.0, t)
        sd = np.sqrt(want[1])
        worst_fine = max(worst_fine, abs(got_f[0] - want[0]) / sd)
        worst_coarse = max(worst_coarse, abs(got_c[0] - want[0]) / sd)
    assert worst_fine < 0.3
    assert worst_coarse > 1.0


def test_a_planned_response_carries_the_band_and_the_manager_offers_it(trims):
    clock = SimClock(0)
    rp = InlineReplanner(trims, clock, latency_ns=0)
    world = World("w", Pose(0, 0, 0), Goal(2.0, 0.0, 0.2), (), footprint_radius_m=0.15)
    mgr = ReplanManager(world, rp, ReplanSettings())
    req = PlanRequest(1, PlanReason.NEW_GOAL, world, initial_state(), 0.0, 10**9, None, 0)
    mgr._inflight[1] = req
    rp.submit(req)
    (resp,) = rp.poll()
    assert resp.result is not None and resp.result.plan is not None
    assert resp.band and resp.band[0].t_s == 0.0
    ready = mgr.handle(0, PlanExecutor(trims), [resp])
    assert ready is not None and ready.samples == resp.band and ready.sample_dt_s == BAND_STEP_S
