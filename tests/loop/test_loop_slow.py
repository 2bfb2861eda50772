"""Failsafe SLOW: the plan is flown on its path at slow_speed_fraction of its speed (time-dilated reference,
scaled trims), with a continuous reference, no band replans, and full speed again once the cause clears."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from _water import open_water

from autopilot.config import load_vessel
from autopilot.executor import PendingPlan, PlanExecutor
from autopilot.failsafe import Action
from autopilot.records import TOPIC_FAILSAFE, TOPIC_PLAN, ControlCycle, PlanEventKind, PlanReason
from autopilot.scenario import Scenario, load_scenario
from autopilot.slow_flight import SlowFlight
from hil_sim.lockstep import Mission, run_mission, sil_config, waves_config
from planner.plan import parse_plan
from planner.search import Planner, Status
from planner.trims import TrimLibrary
from planner.world import Goal, Pose, World

S = 0.5                      # slow_speed_fraction under test
DT_NS = 50_000_000


@pytest.fixture(scope="module")
def lib():
    trims = TrimLibrary(load_vessel(None))
    return trims, SlowFlight.build(trims, S)


# --- the executor alone ------------------------------------------------------------------------------


def _run(ex: PlanExecutor, t0_ns: int, t1_ns: int, slow: bool):
    """Steps every 50 ms over [t0, t1] with the vessel at rest at the origin."""
    return [ex.step(t, np.zeros(2), 0.0, np.zeros(3), slow=slow) for t in range(t0_ns, t1_ns + 1, DT_NS)]


@pytest.mark.parametrize("code", ["b", "a"])
def test_slowed_reference_moves_along_the_same_path_at_the_scaled_rate(lib, code):
    trims, slow = lib
    plan = parse_plan(code, trims, Pose(0.0, 0.0, 0.0))
    m = plan.maneuvers[0]
    ex = PlanExecutor(trims, slow)
    ex.offer(PendingPlan(plan, 1))
    fast = _run(ex, 0, 1_000_000_000, slow=False)
    slowed = _run(ex, 1_000_000_000 + DT_NS, 3_000_000_000, slow=True)
    # the plan clock: rate 1 up to the first slow step, rate s from there on
    dt = DT_NS * 1e-9
    assert fast[-1].local_s == pytest.approx(1.0, abs=1e-12)
    assert slowed[-1].local_s == pytest.approx(1.0 + dt + S * (2.0 - dt), abs=1e-9)
    for tr in slowed:
        np.testing.assert_allclose(tr.ref, m.reference(np.array([tr.local_s]))[0], atol=1e-12)   # same path
        np.testing.assert_allclose(tr.nu_r, S * np.asarray(m.nu_r), atol=1e-15)
        assert tr.speed_scale == S
    # continuity at the switch: the reference moves U dt into the switch and s U dt per cycle after it
    U = math.hypot(m.nu_r[0], m.nu_r[1])                  # speed of the reference point (turns sideslip)
    steps = [float(np.hypot(*(b.ref[0:2] - a.ref[0:2]))) for a, b in zip([fast[-1], *slowed[:-1]], slowed)]
    assert steps[0] == pytest.approx(U * dt, rel=1e-3)
    assert steps[1:] == pytest.approx([S * U * dt] * (len(steps) - 1), rel=1e-3)
    # and back: full rate again, the reference carries on from where it was
    again = _run(ex, 3_000_000_000 + DT_NS, 3_000_000_000 + DT_NS, slow=False)
    assert again[0].local_s == pytest.approx(slowed[-1].local_s + DT_NS * 1e-9 * S, abs=1e-9)
    assert again[0].speed_scale == 1.0


def test_a_timed_trim_lasts_its_duration_over_s_while_slowed(lib):
    trims, slow = lib
    plan = parse_plan("bb", trims, Pose(0.0, 0.0, 0.0))
    T = plan.maneuvers[0].duration_s
    ex = PlanExecutor(trims, slow)
    ex.offer(PendingPlan(plan, 1))
    trs = _run(ex, 0, round(2.5 * T * 1e9), slow=True)
    t_end = next(i for i, tr in enumerate(trs) if tr.index == 1) * DT_NS * 1e-9
    assert t_end == pytest.approx(T / S, abs=DT_NS * 1e-9)


def test_slowed_control_uses_the_scaled_trims_feed_forward_and_steady_state(lib):
    trims, slow = lib
    plan = parse_plan("a", trims, Pose(0.0, 0.0, 0.0))
    ex = PlanExecutor(trims, slow)
    ex.offer(PendingPlan(plan, 1))
    ex.step(0, np.zeros(2), 0.0, np.zeros(3), slow=True)
    tr = ex.step(DT_NS, np.zeros(2), 0.0, np.zeros(3), slow=True)
    # on the slowed reference, at the slow trim's own steady state: the feed-forward alone
    tr = ex.step(2 * DT_NS, tr.ref[0:2], float(tr.ref[2]), slow.trims["a"].nu_ss, slow=True)
    ref = plan.maneuvers[0].reference(np.array([tr.local_s]))[0]
    tr = ex.step(2 * DT_NS, ref[0:2], float(ref[2]), slow.trims["a"].nu_ss, slow=True)
    np.testing.assert_allclose(tr.tau, slow.trims["a"].tau_ss, atol=1e-9)
    assert np.linalg.norm(slow.trims["a"].tau_ss - trims["a"].tau_ss) > 0.3     # not the full-speed feed-forward


def test_the_scaled_grid_keeps_the_turning_radius(lib):
    """(sU, sR) turns on the radius of (U, R) up to the sideslip's nonlinearity: the vessel's steady circle at half
    speed is within 1 cm of the path the planner checked."""
    trims, slow = lib
    for ch in "acgi":
        full, sl = trims[ch].nu_ss, slow.trims[ch].nu_ss
        rho_full = math.hypot(full[0], full[1]) / abs(full[2])
        rho_slow = math.hypot(sl[0], sl[1]) / abs(sl[2])
        assert abs(rho_slow - rho_full) < 0.01, ch


def test_the_band_is_withheld_while_slowed(lib):
    from planner.risk import evaluate_plan, initial_state

    trims, slow = lib
    plan = parse_plan("b", trims, Pose(0.0, 0.0, 0.0))
    world = World("w", Pose(0.0, 0.0, 0.0), Goal(3.0, 0.0, 0.2), ())
    risk = evaluate_plan(trims, world, list(plan.maneuvers), trims.cfg.planner.dt_obs_s, start=initial_state(np.zeros(3)))
    ex = PlanExecutor(trims, slow)
    ex.offer(PendingPlan(plan, 1, risk.samples))
    ex.step(0, np.zeros(2), 0.0, np.zeros(3))
    far = np.array([0.0, 5.0])                            # metres off the path: far outside any band
    tr = ex.step(DT_NS, far, 0.0, np.zeros(3))
    assert ex.band() is not None and ex.off_band(tr.e, 3.0)
    tr = ex.step(2 * DT_NS, far, 0.0, np.zeros(3), slow=True)
    assert ex.band() is None and not ex.off_band(tr.e, 3.0)


# --- the whole loop in the lockstep simulator ---------------------------------------------------------

T_LOSE, T_BACK = 8.0, 28.0     # s: ground-station heartbeat lost / back (gcs_lost -> slow after 0.5 s)


def _open_water(goal=(6.0, 0.0)) -> Scenario:
    return open_water(goal, box=(-3.0, -4.0, 10.0, 4.0))


@pytest.fixture(scope="module")
def water():
    sc = _open_water()
    trims = TrimLibrary(sc.vessel)
    return sc, trims, Planner(trims)


def _fly(water, injections, config, max_time_s=80.0, waves="paper", seed=2):
    sc, trims, planner = water
    rows: list[tuple[ControlCycle, float, float, float, float, float]] = []
    events: list[tuple[str, object]] = []

    def spy(m: Mission) -> None:
        def obs(c: ControlCycle, tr) -> None:
            cs, sn = math.cos(tr.ref[2]), math.sin(tr.ref[2])
            dx, dy = m.sim.x - tr.ref[0], m.sim.y - tr.ref[1]
            rows.append((c, m.sim.x, m.sim.y, cs * dx + sn * dy, -sn * dx + cs * dy, tr.speed_scale))

        m.autopilot.observers.append(obs)
        write = m.autopilot._write

        def tap(topic: str, msg: object) -> None:
            if topic in (TOPIC_PLAN, TOPIC_FAILSAFE):
                events.append((topic, msg))
            write(topic, msg)

        m.autopilot._write = tap

    r = run_mission(sc, waves_config(waves, seed), seed, max_time_s=max_time_s, injections=[(0.0, spy), *injections],
                    trims=trims, planner=planner, config=config)
    return r, rows, events


def _speed_over_ground(rows, t0: float, t1: float) -> float:
    """Path length of the true track (sampled every second) over [t0, t1] divided by the time."""
    pts = np.array([(x, y) for c, x, y, *_ in rows if t0 <= c.t_ns * 1e-9 <= t1 and c.cycle % 20 == 0])
    return float(np.sum(np.hypot(*np.diff(pts, axis=0).T)) / (t1 - t0))


def _slow_config(fraction: float = S):
    cfg = sil_config()
    return dataclasses.replace(cfg, loop=dataclasses.replace(cfg.loop, slow_speed_fraction=fraction),
                               failsafe=dataclasses.replace(cfg.failsafe, gcs_lost_s=0.5, gcs_lost_action="slow"))


def _lose_and_restore():
    def lose(m: Mission) -> None:
        m.gcs.lost_from_s = T_LOSE

    def back(m: Mission) -> None:
        m.gcs.lost_from_s = math.inf

    return [(0.0, lose), (T_BACK, back)]


def test_slow_failsafe_halves_the_speed_on_the_path_and_full_speed_resumes(water):
    r, rows, events = _fly(water, _lose_and_restore(), _slow_config())
    U = water[1].cfg.trims.speed_mps
    assert r.reached_goal and not r.collided
    slowed = [row for row in rows if row[5] == S]
    t_slow = [row[0].t_ns * 1e-9 for row in slowed]
    # SLOW acts from gcs_lost_s after the loss until clear_s after the link is back, in AUTO throughout
    assert T_LOSE + 0.5 <= t_slow[0] <= T_LOSE + 0.6 and T_BACK + 0.9 <= t_slow[-1] <= T_BACK + 1.1
    assert all(c.mode == "AUTO" and c.failsafe_action == "slow" and c.speed_scale == S for c, *_ in slowed)
    assert not any(math.isfinite(c.predicted_sd.y_m) for c, *_ in slowed)       # no full-speed band recorded
    # speed over ground: U before, s U while slowed (after 6 s to settle), U again after the cause cleared
    v_before = _speed_over_ground(rows, 5.5, T_LOSE)
    v_slow = _speed_over_ground(rows, T_LOSE + 6.0, T_BACK)
    v_after = _speed_over_ground(rows, T_BACK + 6.0, r.time_s - 1.0)
    print(f"speed over ground: {v_before:.4f} -> {v_slow:.4f} (s U = {S * U:.4f}) -> {v_after:.4f} m/s")
    assert v_slow == pytest.approx(S * U, rel=0.15)
    assert v_before == pytest.approx(U, rel=0.15) and v_after == pytest.approx(U, rel=0.15)
    # on the path: the true cross-track error from the (slowed) reference stays small
    cross = np.array([abs(row[4]) for row in slowed if row[0].t_ns * 1e-9 >= T_LOSE + 1.0])
    along = np.array([abs(row[3]) for row in slowed if row[0].t_ns * 1e-9 >= T_LOSE + 1.0])
    print(f"while slowed: cross-track max {cross.max():.3f} m, mean {cross.mean():.3f} m; along max {along.max():.3f} m")
    assert cross.max() < 0.15 and along.max() < 0.35
    # the reference pose is continuous where the rate changes: one cycle's travel at most
    for i in range(1, len(rows)):
        if rows[i][5] != rows[i - 1][5]:
            a, b = rows[i - 1][0].reference, rows[i][0].reference
            assert math.hypot(b.x_m - a.x_m, b.y_m - a.y_m) <= U * 0.05 * 1.01
    # the failsafe decision is logged with its reason; no band replan while slowed
    fs = [msg for topic, msg in events if topic == TOPIC_FAILSAFE and msg.action == Action.SLOW.value]
    assert fs and "gcs_lost -> slow" in fs[0].reasons
    lo, hi = t_slow[0] * 1e9, t_slow[-1] * 1e9
    assert not [msg for topic, msg in events if topic == TOPIC_PLAN and msg.event is PlanEventKind.REQUESTED
                and msg.reason is PlanReason.OFF_BAND and lo <= msg.t_ns <= hi]


def test_without_the_slow_fraction_the_same_failsafe_keeps_full_speed(water):
    """The control for the test above: slow_speed_fraction = 1 flies on at U, so the drop is SLOW's doing."""
    r, rows, _ = _fly(water, _lose_and_restore(), _slow_config(1.0), max_time_s=T_BACK)
    v = _speed_over_ground(rows, T_LOSE + 6.0, T_BACK)
    assert v == pytest.approx(water[1].cfg.trims.speed_mps, rel=0.15)


def test_a_planner_timeout_slows_the_vessel_through_a_turn_with_the_default_policy():
    """Default [failsafe]: planner_timeout -> slow.  Two-islands in the paper's waves: the boundary replan at 8.5 s is
    answered TIMEOUT, so the vessel flies its old plan (trim a, the aligning turn between the islands) at half speed
    until the next plan arrives, in AUTO, with the reason logged, clear of the islands."""
    sc = load_scenario("two-islands")
    trims = TrimLibrary(sc.vessel)
    cfg = sil_config()

    def timeout(m: Mission) -> None:
        m.replanner.fail_next = Status.TIMEOUT

    r, rows, events = _fly((sc, trims, Planner(trims)), [(4.0, timeout)], cfg, max_time_s=26.0, seed=1)
    s = cfg.loop.slow_speed_fraction
    slowed = [row for row in rows if row[0].speed_scale == s]
    t0, t1 = slowed[0][0].t_ns * 1e-9, slowed[-1][0].t_ns * 1e-9
    print(f"slowed {t0:.2f}-{t1:.2f} s, min clearance {r.min_clearance_m:.3f} m")
    assert r.failsafes == ["planner_timeout"] and not r.collided and r.min_clearance_m > 0.05
    assert 9.0 <= t0 <= 9.1 and t1 - t0 > 8.0             # result due 0.5 s after the 8.5 s request
    assert all(c.mode == "AUTO" and "planner_timeout" in c.failsafes for c, *_ in slowed)
    fs = [msg for topic, msg in events if topic == TOPIC_FAILSAFE and msg.action == Action.SLOW.value]
    assert fs and "planner_timeout -> slow" in fs[0].reasons
    v = _speed_over_ground(rows, t0 + 5.0, t1)
    cross = max(abs(row[4]) for row in slowed)
    print(f"speed over ground while slowed {v:.4f} m/s (s U = {s * trims.cfg.trims.speed_mps:.4f}), "
          f"cross-track max {cross:.3f} m")
    assert 0.7 * s < v / trims.cfg.trims.speed_mps < 1.3 * s and cross < 0.2     # (the precise check: open water)
    assert rows[-1][0].speed_scale == 1.0                 # the next plan cleared the cause
