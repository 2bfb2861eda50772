"""Failsafes injected through the lockstep simulator act within their bounds: stale state, thruster fault,
lost ground station, planner failure, and a plan above the risk budget is refused.  Also: determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest
from _water import open_water

from autopilot.failsafe import FailsafeConfig
from autopilot.loop import AutopilotConfig
from autopilot.loop_config import LoopConfig
from autopilot.records import TOPIC_PLAN, ControlCycle, PlanEventKind
from autopilot.scenario import Scenario
from hil_sim.lockstep import Mission, run_mission, waves_config
from hil_sim.sim_config import parse_sim
from planner.search import Planner, Status
from planner.trims import TrimLibrary

T_INJECT = 8.0   # s: the vessel is flying its first plan by then (goal at 3 s + 0.5 s planning latency)


def _open_water(obstacle: bool = False) -> Scenario:
    return open_water(obstacles=(np.array([[1.2, 0.22], [2.2, 0.22], [2.2, 0.6], [1.2, 0.6]]),) if obstacle else ())


@pytest.fixture(scope="module")
def water():
    sc = _open_water()
    trims = TrimLibrary(sc.vessel)
    return sc, trims, Planner(trims)


def _cycles(m: Mission, out: list[ControlCycle]) -> None:
    m.autopilot.observers.append(lambda c, tr: out.append(c))


def _first(cycles: list[ControlCycle], after_s: float, pred) -> float:
    for c in cycles:
        if c.t_ns * 1e-9 >= after_s and pred(c):
            return c.t_ns * 1e-9
    return math.inf


def _fly(water, injections, max_time_s=14.0, config=None, sim_cfg=None, **kw):
    sc, trims, planner = water
    seen: list[ControlCycle] = []
    inj = [(0.0, lambda m: _cycles(m, seen)), *injections]
    r = run_mission(sc, waves_config("none", 3) if sim_cfg is None else sim_cfg, 3, max_time_s=max_time_s,
                    injections=inj, trims=trims, planner=planner, config=config, **kw)
    return r, seen


def test_open_water_mission_reaches_the_goal_and_is_deterministic(water):
    a, _ = _fly(water, [], max_time_s=40.0)
    b, _ = _fly(water, [], max_time_s=40.0)
    assert a.reached_goal and not a.collided
    assert a.digest == b.digest and a.cycles == b.cycles


def test_stale_state_gives_zero_thrust_within_half_a_second(water):
    def cut(m: Mission) -> None:
        m.state.link_up = False

    r, cyc = _fly(water, [(T_INJECT, cut)], max_time_s=T_INJECT + 2.0)
    flying = [c for c in cyc if T_INJECT - 1.0 <= c.t_ns * 1e-9 < T_INJECT]
    assert flying and all(c.cmd_enable and c.mode == "AUTO" for c in flying)
    t_zero = _first(cyc, T_INJECT, lambda c: c.cmd_thrust_n == 0.0 and not c.cmd_enable)
    assert t_zero - T_INJECT <= 0.5
    assert "stale_state" in r.failsafes


def test_thruster_fault_gives_zero_thrust(water):
    r, cyc = _fly(water, [(T_INJECT, lambda m: m.sim.set_faults(thruster_failed=True))], max_time_s=T_INJECT + 2.0)
    t_zero = _first(cyc, T_INJECT, lambda c: not c.cmd_enable and "thruster_fault" in c.failsafes)
    assert t_zero - T_INJECT <= 0.2 + 0.3        # fault debounce + two cycles
    assert "thruster_fault" in r.failsafes


def test_lost_ground_station_holds(water):
    def lose(m: Mission) -> None:
        m.gcs.lost_from_s = T_INJECT

    r, cyc = _fly(water, [(0.0, lose)], max_time_s=T_INJECT + 6.5)
    t_hold = _first(cyc, T_INJECT, lambda c: c.mode == "HOLD" and "gcs_lost" in c.failsafes)
    assert t_hold - T_INJECT <= 5.0 + 0.2         # gcs_lost_s + a few cycles
    assert any("failsafe" in s and "AUTO->HOLD" in s for s in r.modes)


def test_planner_failure_holds_without_a_plan(water):
    def fail(m: Mission) -> None:
        m.replanner.fail_next = Status.INFEASIBLE

    r, cyc = _fly(water, [(0.0, fail)], max_time_s=6.0)
    assert r.plans_adopted == 0
    assert "planner_failed" in r.failsafes
    assert _first(cyc, 3.0, lambda c: c.mode == "HOLD" and "planner_failed" in c.failsafes) < 4.0


def test_plan_above_the_risk_budget_is_refused(water):
    sc = _open_water(obstacle=True)
    trims = water[1]
    cfg = AutopilotConfig(LoopConfig(replan_period_s=0.0, planner_deadline_s=0.4), FailsafeConfig(risk_budget=0.0))
    events = []

    def spy(m: Mission) -> None:
        write = m.autopilot._write

        def tap(topic: str, msg: object) -> None:
            if topic == TOPIC_PLAN and msg.event is PlanEventKind.REFUSED:
                events.append(msg)
            write(topic, msg)

        m.autopilot._write = tap

    r = run_mission(sc, waves_config("none", 3), 3, max_time_s=4.0, config=cfg, trims=trims,
                    planner=Planner(trims), injections=[(0.0, spy)])
    assert r.plans_adopted == 0 and r.plans_refused >= 1
    assert "risk_over_budget" in r.failsafes
    assert events and "above the budget" in events[0].detail


def test_a_control_cycle_that_raises_sends_zero_thrust_first(water):
    sc, trims, planner = water
    from hil_sim.lockstep import build_mission

    m = build_mission(sc, waves_config("none", 3), 3, trims=trims, planner=planner)
    m.autopilot.run(until_ns=round(T_INJECT * 1e9))
    assert m.sim.thruster_status().enabled

    def boom(*a, **k):
        raise RuntimeError("injected")

    m.autopilot.executor.step = boom
    with pytest.raises(RuntimeError):
        m.autopilot.run(until_ns=round((T_INJECT + 0.2) * 1e9))
    assert m.autopilot.errors == 1
    assert not m.sim.thruster_status().enabled


def test_a_gnss_outage_raises_position_lost_and_stops_the_mission(water):
    """GNSS lost for 6 s in a 0.05 m/s current, heading and gyro still arriving: the estimate stays 'fresh' (no
    stale_state) but is dead-reckoned, so position_lost raises 2 s after the last fix, and the vessel is put
    in HOLD with zero thrust (station keeping needs a position), as ArduPilot's EKF failsafe holds.  Before, it
    flew on in AUTO with the estimate drifting from the truth and no failsafe at all.  After the outage the
    cause clears, and the vessel stays in HOLD, armed, until the operator
    asks for AUTO again.  The cause clears clear_s (1 s) after the first fix: the estimator takes a fix that
    follows 2 s without one at once (estimator position_reset_s), where its gate refused the drifted estimate's
    first 10 fixes (2 s more) and then jumped."""
    sim = parse_sim({"seed": 3, "current": {"speed_mps": 0.05, "direction_to_deg": 90.0},
                     "gnss": {"outages_s": [[T_INJECT, T_INJECT + 6.0]]}}, "<test>")
    r, cyc = _fly(water, [], max_time_s=T_INJECT + 12.0, sim_cfg=sim)
    flying = [c for c in cyc if T_INJECT - 1.0 <= c.t_ns * 1e-9 < T_INJECT]
    assert flying and all(c.mode == "AUTO" and c.cmd_enable for c in flying)
    t_lost = _first(cyc, T_INJECT, lambda c: "position_lost" in c.failsafes)
    # the last fix before the outage arrives up to 0.2 s (5 Hz) + 0.1 s latency before it
    assert 1.6 <= t_lost - T_INJECT <= 2.2 + 0.1, t_lost - T_INJECT
    assert "stale_state" not in r.failsafes            # heading and gyro kept the estimate fresh
    t_hold = _first(cyc, T_INJECT, lambda c: c.mode == "HOLD" and c.cmd_thrust_n == 0.0)
    assert t_hold - t_lost <= 0.1
    during = [c for c in cyc if t_lost <= c.t_ns * 1e-9 < T_INJECT + 6.0]
    assert during and all(c.cmd_thrust_n == 0.0 and c.mode == "HOLD" for c in during)
    # the first fix is at most 0.2 s (5 Hz) + 0.1 s latency after the outage, then clear_s 1 s and a cycle
    after = [c for c in cyc if c.t_ns * 1e-9 > T_INJECT + 6.0 + 0.3 + 1.0 + 0.1]
    assert after and all("position_lost" not in c.failsafes and c.mode == "HOLD" and c.armed for c in after)
    assert "position_lost" in r.failsafes
