"""HOLD station-keeps (loiter): the hold point is latched on entry, inside hold_radius_m only trim e's damping
acts, outside it a PD pushes back within the force limit; in waves and a current the vessel stays near its hold
point where the plain stop drifts away.  ZERO_THRUST still means zero thrust."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from autopilot.config import load_vessel
from autopilot.executor import PendingPlan, PlanExecutor
from autopilot.messages import ArmCommand, GoalCommand, SetModeCommand, VehicleMode
from autopilot.records import ControlCycle
from autopilot.scenario import Scenario
from autopilot.station_keeping import StationKeeper
from hil_sim.lockstep import PAPER_WAVES, Mission, run_mission, sil_config
from hil_sim.sim_config import parse_sim
from planner.plan import parse_plan
from planner.search import Planner
from planner.trims import TrimLibrary
from planner.world import Goal, Pose, World

SK = StationKeeper(radius_m=0.1, kp_n_per_m=8.0, kd_n_s_per_m=10.0, max_force_n=2.0)
HERE = np.zeros(2)


# --- the controller -----------------------------------------------------------------------------------


def test_inside_the_radius_no_station_keeping_force():
    assert np.array_equal(SK.force(np.array([0.06, -0.07]), 0.3, np.array([0.05, 0.02, 0.1]), HERE), np.zeros(2))


def test_outside_the_radius_it_pushes_back_in_the_body_frame():
    # 0.3 m north of the point, at rest: 8 N/m x 0.2 m southwards
    np.testing.assert_allclose(SK.force(np.array([0.3, 0.0]), 0.0, np.zeros(3), HERE), [-1.6, 0.0], atol=1e-12)
    # the same with the bow east: south is starboard (+y body)
    np.testing.assert_allclose(SK.force(np.array([0.3, 0.0]), math.pi / 2, np.zeros(3), HERE), [0.0, 1.6], atol=1e-12)
    # stern first (bow north, hold point astern): reverse thrust along -x
    np.testing.assert_allclose(SK.force(np.array([0.3, 0.0]), 0.0, np.zeros(3), HERE)[0], -1.6)


def test_damping_fades_in_over_one_radius_and_the_force_is_limited():
    # 0.15 m out (excess half a radius), moving east at 0.1 m/s with the bow north: P south, half of k_d west
    f = SK.force(np.array([0.15, 0.0]), 0.0, np.array([0.0, 0.1, 0.0]), HERE)
    np.testing.assert_allclose(f, [-8.0 * 0.05, -0.5 * 10.0 * 0.1], atol=1e-12)
    far = SK.force(np.array([3.0, 4.0]), 0.0, np.zeros(3), HERE)
    assert math.hypot(*far) == pytest.approx(2.0)
    np.testing.assert_allclose(far / 2.0, [-0.6, -0.8], atol=1e-12)


@settings(max_examples=200, deadline=None)
@given(st.floats(-5, 5), st.floats(-5, 5), st.floats(-math.pi, math.pi))
def test_at_rest_the_force_points_at_the_hold_point_and_respects_the_limit(x, y, psi):
    f_b = SK.force(np.array([x, y]), psi, np.zeros(3), HERE)
    c, s = math.cos(psi), math.sin(psi)
    f_e = np.array([c * f_b[0] - s * f_b[1], s * f_b[0] + c * f_b[1]])
    assert math.hypot(*f_b) <= 2.0 + 1e-9
    if math.hypot(x, y) > 0.1 + 1e-9:
        assert f_e @ np.array([x, y]) < 0.0                           # towards the point
        assert abs(f_e[0] * y - f_e[1] * x) <= 1e-9 * (1 + math.hypot(x, y))   # and along the line to it


def test_the_executor_latches_the_estimated_position_and_is_the_plain_stop_inside_the_radius():
    trims = TrimLibrary(load_vessel(None))
    ex = PlanExecutor(trims, station=SK)
    plain = PlanExecutor(trims)
    plan = parse_plan("b", trims, Pose(0.0, 0.0, 0.0))
    for e in (ex, plain):
        e.offer(PendingPlan(plan, 1))
        e.step(0, np.zeros(2), 0.0, np.array([0.15, 0.0, 0.0]))
    ex.hold()
    nu = np.array([0.12, 0.01, 0.02])
    tr = ex.step(50_000_000, np.array([0.4, 0.03]), 0.1, nu)            # off the reference (0.0075, 0)
    np.testing.assert_allclose(ex.hold_point, [0.4, 0.03, 0.1])
    plain.hold()
    ref = plain.step(50_000_000, np.array([0.4, 0.03]), 0.1, nu)
    np.testing.assert_array_equal(tr.tau, ref.tau)                       # at the hold point: trim e alone
    moved = ex.step(100_000_000, np.array([0.7, 0.03]), 0.1, np.zeros(3))
    assert moved.tau[0] < -1.0                                          # 0.3 m ahead, bow north: pushed back
    ex.hold()                                                           # already holding: the point is kept
    ex.step(150_000_000, np.array([0.9, 0.0]), 0.1, np.zeros(3))
    np.testing.assert_allclose(ex.hold_point, [0.4, 0.03, 0.1])


def test_no_hold_point_is_latched_without_a_state_estimate():
    ex = PlanExecutor(TrimLibrary(load_vessel(None)), station=SK)
    ex.step(0, np.full(2, math.nan), math.nan, np.full(3, math.nan))
    assert ex.hold_point is None
    ex.step(50_000_000, np.array([1.0, 2.0]), 0.5, np.zeros(3))
    np.testing.assert_allclose(ex.hold_point, [1.0, 2.0, 0.5])


# --- the whole loop in the lockstep simulator: waves and a current ------------------------------------

T_HOLD = 8.0          # s: the operator switches AUTO -> HOLD while the vessel cruises at U
HOLD_S = 60.0         # s held
CURRENT = {"speed_mps": 0.03, "direction_to_deg": 90.0}     # 3 cm/s towards the east, with the beam sea's drift


@pytest.fixture(scope="module")
def water():
    vessel = load_vessel(None)
    world = World("open-water", Pose(0.0, 0.0, 0.0), Goal(6.0, 0.0, 0.2), (),
                  np.array([[-10.0, -10.0], [10.0, -10.0], [10.0, 10.0], [-10.0, 10.0]]),
                  footprint_radius_m=vessel.hull.footprint_radius_m)
    sc = Scenario("open-water", "<test>", world, vessel, (0.0, 0.0, 0.0))
    trims = TrimLibrary(vessel)
    return sc, trims, Planner(trims)


def _hold(water, hold_mode: str, injections=(), until_s: float = T_HOLD + HOLD_S + 0.5, seed: int = 4):
    sc, trims, planner = water
    cfg = sil_config()
    cfg = dataclasses.replace(cfg, loop=dataclasses.replace(cfg.loop, hold_mode=hold_mode))
    sim = parse_sim({"seed": seed, "waves": dict(PAPER_WAVES), "current": dict(CURRENT)}, "<test>")
    rows: list[tuple[ControlCycle, float, float, np.ndarray | None]] = []

    def spy(m: Mission) -> None:
        m.autopilot.observers.append(lambda c, tr: rows.append((c, m.sim.x, m.sim.y, m.autopilot.executor.hold_point)))

    script = [(2.5, ArmCommand(0, True)), (3.0, GoalCommand(0, 6.0, 0.0)), (3.0, SetModeCommand(0, VehicleMode.AUTO)),
              (T_HOLD, SetModeCommand(0, VehicleMode.HOLD))]
    r = run_mission(sc, sim, seed, max_time_s=until_s, script=script, stop_at_goal=False,
                    injections=[(0.0, spy), *injections], trims=trims, planner=planner, config=cfg)
    held = [row for row in rows if row[0].t_ns * 1e-9 > T_HOLD + 0.01]
    return r, rows, held


def _distances(held) -> np.ndarray:
    hp = held[0][3]
    assert all(np.array_equal(row[3], hp) for row in held)            # one hold point for the whole hold
    return np.array([math.hypot(x - hp[0], y - hp[1]) for _, x, y, _ in held])


def test_hold_station_keeps_in_waves_and_current_where_the_plain_stop_drifts(water):
    r_sk, rows, held = _hold(water, "station_keep")
    r_stop, _, held_stop = _hold(water, "stop")
    for r, h in ((r_sk, held), (r_stop, held_stop)):
        assert all(c.mode == "HOLD" and c.armed and c.cmd_enable for c, *_ in h)
        assert h[-1][0].t_ns * 1e-9 - h[0][0].t_ns * 1e-9 >= HOLD_S
        assert not r.failsafes
    entry, x, y, hp = next(row for row in rows if row[0].mode == "HOLD" and row[0].t_ns * 1e-9 >= T_HOLD - 1e-6)
    assert entry.t_ns == round(T_HOLD * 1e9)
    np.testing.assert_allclose(hp[0:2], [entry.state.x_m, entry.state.y_m])   # the estimated position on entry
    assert math.hypot(x - hp[0], y - hp[1]) < 0.1                               # (the estimate is a few cm off)
    cruising = [math.hypot(c.state.u_mps, c.state.v_mps) for c, *_ in rows if T_HOLD - 1.0 < c.t_ns * 1e-9 < T_HOLD]
    assert min(cruising) > 0.1                                         # it entered the hold at speed
    d_sk, d_stop = _distances(held), _distances(held_stop)
    print(f"over {HOLD_S:.0f} s in HOLD (paper waves, current {CURRENT['speed_mps']} m/s): station keeping max "
          f"{d_sk.max():.3f} m, last {d_sk[-1]:.3f} m; plain stop drifts {d_stop[-1]:.3f} m")
    assert d_sk.max() < 0.4         # the stated radius (seeds 1-10: 0.26-0.35 m): hold_radius_m + drift + overshoot
    assert d_sk[-1] < 0.25
    assert d_stop[-1] > 1.5 and d_stop[-1] > 5.0 * d_sk.max()


def test_zero_thrust_still_means_zero_thrust_while_station_keeping(water):
    t_fault = T_HOLD + 4.0

    def fault(m: Mission) -> None:
        m.sim.set_faults(thruster_failed=True)

    r, _, held = _hold(water, "station_keep", [(t_fault, fault)], until_s=t_fault + 1.5)
    assert any(c.cmd_enable and abs(c.cmd_thrust_n) > 0.05 for c, *_ in held if c.t_ns * 1e-9 < t_fault)
    after = [c for c, *_ in held if c.t_ns * 1e-9 >= t_fault + 0.5]
    assert after and all(c.failsafe_action == "zero_thrust" and c.cmd_thrust_n == 0.0 and not c.cmd_enable
                         for c in after)
    assert "thruster_fault" in r.failsafes
