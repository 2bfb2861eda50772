"""PlanExecutor: the onboard sequencer flies a plan exactly as hil_sim.montecarlo.fly_plan does,
and obeys the termination rules for lagging and leading vessels."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from autopilot.executor import AdoptionPoint, PendingPlan, PlanExecutor
from autopilot.scenario import load_scenario
from hil_sim.montecarlo import fly_plan
from hil_sim.plant import Plant, saturate
from planner.plan import parse_plan
from planner.risk import evaluate_plan, initial_state
from planner.trims import TrimLibrary
from planner.waypoints import waypoint_library
from planner.world import Pose

DT = 0.01


@pytest.fixture(scope="module")
def setup():
    sc = load_scenario("two-islands")
    trims = TrimLibrary(sc.vessel)
    quiet_cfg = dataclasses.replace(sc.vessel, noise=dataclasses.replace(sc.vessel.noise, w_u=0.0, w_v=0.0, w_r=0.0))
    return sc, trims, TrimLibrary(quiet_cfg)


def _fly_executor(trims, plant_trims, world, plan, seed, pos0=None, psi0=None, t_max=120.0, sample_dt=None, nu0=None):
    """Fly `plan` with PlanExecutor on the fly_plan plant (same RNG stream), recording like fly_plan."""
    rng = np.random.default_rng(seed)
    plant = Plant(plant_trims.cfg.model, plant_trims.cfg.noise.W(), 1, rng)
    start = world.start
    p0 = np.array([start.x_m, start.y_m]) if pos0 is None else np.asarray(pos0)
    plant.reset(np.zeros(3) if nu0 is None else np.asarray(nu0), p0, np.array(start.psi_rad if psi0 is None else psi0))
    ex = PlanExecutor(trims)
    ex.offer(PendingPlan(plan, 1))
    ms = plan.maneuvers
    ends: list[float] = []
    rec: dict[tuple[int, int], np.ndarray] = {}
    ptr = 0
    st = plant.state
    step = 0
    t = 0.0
    done_t = math.nan
    while t < t_max:
        t_ns = round(t * 1e9)
        before = max(ex.index, 0)
        tr = ex.step(t_ns, st.pos[0], float(st.psi[0]), st.nu[0])
        for k in range(before, before + tr.boundaries):
            ends.append(t)
            m = ms[k]
            c, s = math.cos(m.end.psi_rad), math.sin(m.end.psi_rad)
            dp = st.pos[0] - [m.end.x_m, m.end.y_m]
            rec[(k, -1)] = np.r_[st.nu[0] - m.nu_r, c * dp[0] + s * dp[1], -s * dp[0] + c * dp[1],
                                 st.psi[0] - m.end.psi_rad]
        if tr.boundaries:
            ptr = 0
        if tr.finished:
            done_t = t
            break
        if sample_dt is not None:
            target = sample_dt * (ptr + 1)
            if target < tr.maneuver.duration_s - 1e-9 and tr.local_s >= target - 1e-9:
                e = tr.e.copy()
                e[5] = st.psi[0] - tr.ref[2]
                rec[(tr.index, ptr)] = e
                ptr += 1
        tau = saturate(tr.tau[None, :], trims.cfg.thruster.max_thrust_n)
        plant.step(tau, DT)
        step += 1
        t = step * DT
    return done_t, ends, rec


@pytest.mark.parametrize("code", ["b(aw)", "bbdab", "(cw)"])
def test_executor_matches_fly_plan_noise_free(setup, code):
    sc, trims, quiet = setup
    world = sc.world
    plan = parse_plan(code, trims, world.start, waypoint_library(world, trims.cfg.planner.waypoint_buffer_m))
    mc = fly_plan(trims, world, list(plan.maneuvers), 1, seed=3, dt=DT, sample_dt=0.5, plant_trims=quiet,
                  stop_on_collision=False)
    done_t, ends, rec = _fly_executor(trims, quiet, world, plan, seed=3, sample_dt=0.5)
    assert done_t == pytest.approx(float(mc.t_complete_s[0]), abs=1e-9)
    assert mc.samples is not None and mc.sample_t_s is not None
    # rebuild fly_plan's sample layout: per maneuver the interior samples then the termination sample
    i = 0
    compared = 0
    for k, m in enumerate(plan.maneuvers):
        n_full = int(math.floor(m.duration_s / 0.5 + 1e-9))
        taus = [0.5 * (j + 1) for j in range(n_full) if 0.5 * (j + 1) < m.duration_s - 1e-9]
        for j in range(len(taus)):
            np.testing.assert_allclose(rec[(k, j)], mc.samples[0, i], atol=1e-9)
            i += 1
            compared += 1
        np.testing.assert_allclose(rec[(k, -1)], mc.samples[0, i], atol=1e-9)
        i += 1
        compared += 1
    assert compared == mc.samples.shape[1]


def test_executor_matches_fly_plan_with_the_same_noise(setup):
    sc, trims, _ = setup
    plan = parse_plan("b(aw)", trims, sc.world.start, waypoint_library(sc.world, 0.3))
    mc = fly_plan(trims, sc.world, list(plan.maneuvers), 1, seed=11, dt=DT, sample_dt=0.5, stop_on_collision=False)
    done_t, _, rec = _fly_executor(trims, trims, sc.world, plan, seed=11, sample_dt=0.5)
    assert done_t == pytest.approx(float(mc.t_complete_s[0]), abs=1e-9)
    np.testing.assert_allclose(rec[(2, -1)], mc.samples[0, -1], atol=1e-9)


def _leg_plan(trims, world):
    return parse_plan("(aw)", trims, world.start, np.array([[0.6, 0.0]]))


@pytest.mark.parametrize("x0, later", [(-0.15, True), (0.15, False)])
def test_waypoint_leg_ends_on_the_crossing_line_lagging_or_leading(setup, x0, later):
    sc, trims, quiet = setup
    world = sc.world.with_start(Pose(0.0, 0.0, 0.0))
    plan = _leg_plan(trims, world)
    nominal = plan.duration_s
    done_t, ends, _ = _fly_executor(trims, quiet, world, plan, seed=1, pos0=[x0, 0.0], nu0=[0.15, 0.0, 0.0])
    assert (done_t > nominal + 0.2) if later else (done_t < nominal - 0.2)
    assert ends[-1] == done_t


def test_lagging_reference_keeps_extending_past_the_waypoint(setup):
    sc, trims, _ = setup
    world = sc.world.with_start(Pose(0.0, 0.0, 0.0))
    plan = _leg_plan(trims, world)
    ex = PlanExecutor(trims)
    ex.offer(PendingPlan(plan, 1))
    leg = plan.maneuvers[-1]
    t_ns = round((leg.duration_s + 2.0) * 1e9)
    ex.step(0, np.zeros(2), 0.0, np.zeros(3))              # adopts; zero-length turn ends at once
    tr = ex.step(t_ns, np.array([0.3, 0.0]), 0.0, np.zeros(3))   # far behind the line
    assert tr.index == 1 and not tr.finished
    assert tr.ref[0] > leg.end.x_m + 0.2                    # reference beyond the waypoint
    tr = ex.step(t_ns + 1, np.array([0.6001, 0.0]), 0.0, np.zeros(3))
    assert tr.finished and ex.holding


def test_turn_in_place_ends_on_heading_not_time(setup):
    sc, trims, _ = setup
    plan = parse_plan("d", trims, Pose(0.0, 0.0, 0.0))
    m = plan.maneuvers[0]
    assert m.termination == "heading"
    ex = PlanExecutor(trims)
    ex.offer(PendingPlan(plan, 1))
    ex.step(0, np.zeros(2), 0.0, np.zeros(3))
    late = ex.step(round(9e9), np.zeros(2), m.end.psi_rad - 0.1, np.zeros(3))   # past T, heading short
    assert not late.finished
    early = ex.step(round(9.1e9), np.zeros(2), m.end.psi_rad + 1e-3, np.zeros(3))
    assert early.finished


def test_pending_plan_adopts_only_at_its_point(setup):
    sc, trims, _ = setup
    plan = parse_plan("bb", trims, Pose(0.0, 0.0, 0.0))
    ex = PlanExecutor(trims)
    ex.offer(PendingPlan(plan, 1))
    ex.step(0, np.zeros(2), 0.0, np.zeros(3))
    pt = ex.adoption_point(1.0, boundary=True)
    assert isinstance(pt, AdoptionPoint) and pt.index == 0 and pt.boundary
    new = parse_plan("a", trims, pt.pose)
    ex.offer(PendingPlan(new, 2, point=pt))
    tr = ex.step(round(4.9e9), np.array([0.735, 0.0]), 0.0, np.array([0.15, 0, 0]))
    assert tr.plan_id == 1 and tr.adopted == -1
    tr = ex.step(round(5.0e9), np.array([0.75, 0.0]), 0.0, np.array([0.15, 0, 0]))
    assert tr.adopted == 2 and tr.plan_id == 2 and tr.index == 0
    np.testing.assert_allclose(tr.ref, [0.75, 0.0, 0.0], atol=1e-12)


def test_band_interpolates_the_planner_samples_and_off_band_flags(setup):
    sc, trims, _ = setup
    plan = parse_plan("b", trims, Pose(0.0, 0.0, 0.0))
    risk = evaluate_plan(trims, sc.world, list(plan.maneuvers), trims.cfg.planner.dt_obs_s,
                         start=initial_state(np.zeros(3)))
    ex = PlanExecutor(trims)
    ex.offer(PendingPlan(plan, 1, risk.samples))
    ex.step(0, np.zeros(2), 0.0, np.zeros(3))
    s2 = risk.samples[1]                     # the first interval's test (at its closest approach)
    assert 0.0 < s2.t_s <= 2.0
    tr = ex.step(round(s2.t_s * 1e9), np.array([0.3, 0.0]), 0.0, np.array([0.15, 0, 0]))
    b = ex.band()
    np.testing.assert_allclose(b.sd, np.sqrt(np.diag(s2.Sigma)), rtol=1e-9)
    assert not ex.off_band(b.mean, 2.0)
    far = b.mean.copy()
    far[4] += 5 * max(b.sd[4], 0.02)
    assert ex.off_band(far, 2.0)
    assert tr.index == 0
