"""ReplanManager: which trigger asks for a plan, from which start, and what happens to the answer."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.config import load_vessel
from autopilot.executor import PendingPlan, PlanExecutor
from autopilot.messages import NavState
from autopilot.records import PlanEventKind, PlanReason
from autopilot.replan import PlanRequest, PlanResponse
from autopilot.replan_manager import ReplanManager, ReplanSettings, error_covariance
from planner.plan import parse_plan
from planner.risk import initial_state
from planner.search import PlanResult, Status
from planner.trims import TrimLibrary
from planner.world import Goal, Pose, World


class FakeReplanner:
    def __init__(self) -> None:
        self.requests = []

    @property
    def busy(self) -> bool:
        return False

    def start(self) -> None: ...

    def stop(self) -> None: ...

    def submit(self, request) -> None:
        self.requests.append(request)

    def poll(self):
        return []


@pytest.fixture(scope="module")
def trims():
    return TrimLibrary(load_vessel(None))


def _nav(x=0.0, y=0.0, psi=0.0, u=0.0, cov=None) -> NavState:
    return NavState(0, x, y, psi, u, 0.0, 0.0, cov)


def _setup(trims, **kw):
    world = World("w", Pose(0, 0, 0), Goal(5.0, 0.0, 0.2), (), footprint_radius_m=0.15)
    rp = FakeReplanner()
    return ReplanManager(world, rp, ReplanSettings(**kw)), rp, PlanExecutor(trims)


def test_new_goal_while_holding_plans_from_the_estimated_pose_with_its_covariance(trims):
    mgr, rp, ex = _setup(trims)
    mgr.set_goal(4.0, 1.0)
    cov = np.diag([1e-4, 4e-4, 1e-4, 1e-6, 1e-6, 1e-6])
    nav = _nav(0.5, 0.2, math.pi / 2, cov=tuple(map(tuple, cov)))
    tr = ex.step(0, np.array([0.5, 0.2]), math.pi / 2, np.zeros(3))
    mgr.triggers(0, ex, tr, auto=True)
    mgr.maybe_submit(0, ex, tr, nav, auto=True)
    (req,) = rp.requests
    assert req.reason is PlanReason.NEW_GOAL and req.point is None
    assert req.world.start == Pose(0.5, 0.2, math.pi / 2) and req.world.goal == Goal(4.0, 1.0, 0.2)
    # heading pi/2: along-track is east (y), cross-track is -north (x)
    np.testing.assert_allclose(np.diag(req.start.Sigma)[3:5], [4e-4, 1e-4], atol=1e-15)
    assert mgr.events[-1].event is PlanEventKind.REQUESTED


def test_boundary_offband_and_periodic_triggers_plan_from_a_point_ahead(trims):
    mgr, rp, ex = _setup(trims, lead_ns=1_000_000_000, period_ns=3_000_000_000, band_debounce_ns=500_000_000)
    mgr.goal_set = True
    plan = parse_plan("bbb", trims, Pose(0, 0, 0))
    ex.offer(PendingPlan(plan, 1))
    nav = _nav(u=0.15)
    tr = ex.step(0, np.zeros(2), 0.0, np.array([0.15, 0, 0]))
    mgr._last_request_ns = 0
    tr = ex.step(round(5e9), np.array([0.75, 0.0]), 0.0, np.array([0.15, 0, 0]))     # boundary 0 -> 1
    mgr.triggers(round(5e9), ex, tr, True)
    mgr.maybe_submit(round(5e9), ex, tr, nav, True)
    req = rp.requests[-1]
    assert req.reason is PlanReason.MANEUVER_BOUNDARY and req.point.boundary and req.point.index == 1
    assert req.world.start.x_m == pytest.approx(1.5)
    # off the band for longer than the debounce (no samples -> no band: force one through the executor)
    ex._bands = [(np.array([0.0, 5.0]), np.zeros((2, 6)), np.full((2, 6), 1e-4))] * 3
    for k in range(12):
        t = round(5.5e9) + k * 50_000_000
        tr = ex.step(t, np.array([0.83 + 0.0075 * k, 0.3]), 0.0, np.array([0.15, 0, 0]))
        mgr.triggers(t, ex, tr, True)
    mgr.maybe_submit(t, ex, tr, nav, True)
    req = rp.requests[-1]
    assert req.reason is PlanReason.OFF_BAND and not req.point.boundary
    assert req.point.eta_s == pytest.approx(1.0)
    t = req.t_request_ns + 3_000_000_000
    tr = ex.step(t, np.array([1.4, 0.0]), 0.0, np.array([0.15, 0, 0]))
    ex._bands = []
    mgr.triggers(t, ex, tr, True)
    mgr.maybe_submit(t, ex, tr, nav, True)
    assert rp.requests[-1].reason is PlanReason.PERIODIC


def test_obstacles_changed_outranks_a_periodic_trigger(trims):
    mgr, rp, ex = _setup(trims)
    mgr.goal_set = True
    mgr.want(PlanReason.PERIODIC)
    mgr.set_world(World("w2", Pose(0, 0, 0), Goal(0, 0, 1), (np.array([[2, -1], [3, -1], [3, 1], [2, 1.0]]),)))
    assert mgr._wanted is PlanReason.OBSTACLES_CHANGED
    assert mgr.world.goal == Goal(5.0, 0.0, 0.2) and len(mgr.world.obstacles) == 1


def _respond(mgr, ex, trims, p_hit, status=Status.EXACT, point=None):
    plan = parse_plan("b", trims, Pose(0, 0, 0))
    req = mgr._inflight[9] = PlanRequest(9, PlanReason.NEW_GOAL, mgr.world, initial_state(), 0.0, 1, point, 0)
    res = PlanResult(status, plan if status is Status.EXACT else None, 5.0, p_hit, 5.0, 1, 1, 1)
    return req, mgr.handle(0, ex, [PlanResponse(9, res, 0.1)])


def test_answers_are_adopted_refused_or_reported_as_failures(trims):
    mgr, _, ex = _setup(trims, risk_budget=0.1)
    _, ready = _respond(mgr, ex, trims, 0.05)
    assert ready is not None and ready.plan_id == 9 and not any(mgr.conditions.values())
    _, ready = _respond(mgr, ex, trims, 0.5)
    assert ready is None and mgr.conditions["risk_over_budget"] and mgr.refused == 1
    assert mgr.events[-1].event is PlanEventKind.REFUSED
    _, ready = _respond(mgr, ex, trims, 1.0, Status.INFEASIBLE)
    assert ready is None and mgr.conditions["planner_failed"]
    _, ready = _respond(mgr, ex, trims, 1.0, Status.TIMEOUT)
    assert mgr.conditions["planner_timeout"]


def test_error_covariance_is_the_rotated_estimator_covariance():
    P = np.diag([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    S = error_covariance(NavState(0, 0, 0, 0, 0, 0, 0, tuple(map(tuple, P))), 0.0)
    np.testing.assert_allclose(np.diag(S), [4, 5, 6, 1, 2, 3])
    assert not error_covariance(_nav(), 0.3).any()


def test_moving_obstacles_run_on_the_loops_own_clock_from_its_start(trims):
    """The world's moving obstacles start moving when the loop starts with it: a request at loop-clock 10 s from
    a loop that started at 7 s (CLOCK_MONOTONIC counts from boot) is planned at 3 s on their clock, and its
    PlanEvent records that (log replay plans with it).  Before, the planner got 10 s: on the boat, the uptime."""
    world = World("w", Pose(0, 0, 0), Goal(5.0, 0.0, 0.2), (), footprint_radius_m=0.15)
    rp = FakeReplanner()
    mgr, ex = ReplanManager(world, rp, ReplanSettings(), epoch_ns=7_000_000_000), PlanExecutor(trims)
    mgr.set_goal(4.0, 1.0)
    tr = ex.step(10_000_000_000, np.zeros(2), 0.0, np.zeros(3))
    mgr.triggers(10_000_000_000, ex, tr, auto=True)
    mgr.maybe_submit(10_000_000_000, ex, tr, _nav(), auto=True)
    (req,) = rp.requests
    assert req.t0_abs_s == 3.0 and mgr.events[-1].t0_abs_s == 3.0
    # the default (lockstep: the sim clock starts at 0 with the loop) keeps the loop clock itself
    assert ReplanManager(world, FakeReplanner(), ReplanSettings()).epoch_ns == 0


def test_the_autopilot_starts_the_moving_obstacle_clock_at_its_own_start() -> None:
    """An Autopilot built when its clock reads 1000 s (a boat up for a while) counts moving obstacles from there."""
    from autopilot.clock import SimClock
    from autopilot.loop import Autopilot
    from autopilot.scenario import load_scenario
    from hil_sim.lockstep import build_mission, waves_config

    sc = load_scenario("two-islands")
    m = build_mission(sc, waves_config("paper", 1), 1)
    clock = SimClock(1_000_000_000_000)
    ap = Autopilot(sc.vessel, sc.world, clock, m.thruster, m.state, m.gcs, m.replanner, trims=m.autopilot.trims)
    assert ap.manager.epoch_ns == 1_000_000_000_000 and m.autopilot.manager.epoch_ns == 0
