"""Monte Carlo ground truth, small runs only: seeded determinism, the two certain outcomes, the Wilson
interval at its edges, and the analytic prediction on the MC's sample grid."""

from __future__ import annotations

import math

import numpy as np
import pytest
from _core_helpers import open_world

from hil_sim.montecarlo import McResult, fly_plan
from hil_sim.validation import COMPONENTS, predicted_samples, validate
from planner.maneuvers import Maneuver, make_trim, make_waypoint_maneuver
from planner.risk import evaluate_plan
from planner.trims import TrimLibrary
from planner.world import Goal, Pose, World

Z95 = 1.959963984540054


def _plan(lib: TrimLibrary, start: Pose, letters: str, T: float = 5.0) -> list[Maneuver]:
    ms: list[Maneuver] = []
    pose = start
    for ch in letters:
        ms.append(make_trim(lib[ch], pose, T))
        pose = ms[-1].end
    return ms


def _walled() -> World:
    """A wall across the straight path 0.4 m ahead (the 5-s trim b runs 0.75 m)."""
    wall = np.array([[0.4, -3.0], [0.6, -3.0], [0.6, 3.0], [0.4, 3.0]])
    return World("wall", Pose(0.0, 0.0, 0.0), Goal(2.0, 0.0, 0.2), (wall,), None, (), 0.15)


def test_the_same_seed_gives_bit_identical_results(lib: TrimLibrary) -> None:
    world = open_world()
    world = World("corridor", world.start, world.goal,
                  (np.array([[-1.0, 0.19], [3.0, 0.19], [3.0, 1.0], [-1.0, 1.0]]),), None, (), 0.15)
    ms = _plan(lib, world.start, "bb")                         # grazes the wall: P(hit) about 0.4
    a = fly_plan(lib, world, ms, 120, seed=7, sample_dt=1.0)
    b = fly_plan(lib, world, ms, 120, seed=7, sample_dt=1.0)
    c = fly_plan(lib, world, ms, 120, seed=8, sample_dt=1.0)
    assert 0 < int(a.collided.sum()) < 120                     # the wall is in play
    np.testing.assert_array_equal(a.collided, b.collided)
    np.testing.assert_array_equal(a.t_collision_s, b.t_collision_s)
    np.testing.assert_array_equal(a.t_complete_s, b.t_complete_s)
    assert a.samples is not None and b.samples is not None
    assert a.samples.tobytes() == b.samples.tobytes()
    assert not np.array_equal(a.collided, c.collided)          # and another seed is another sample
    # collision times are on the step grid and within the plan; completions are nan exactly for collisions
    hit = a.collided
    assert np.all(np.isfinite(a.t_collision_s[hit])) and np.all(np.isnan(a.t_collision_s[~hit]))
    assert np.all(np.isnan(a.t_complete_s[hit])) and np.all(np.isfinite(a.t_complete_s[~hit]))
    assert np.all(a.t_collision_s[hit] <= 10.0 + 1e-9)


def test_an_empty_plan_or_no_runs_is_refused_with_one_sentence(lib: TrimLibrary) -> None:
    world = open_world()
    with pytest.raises(ValueError, match="at least one maneuver"):
        fly_plan(lib, world, [], runs=10, seed=1)
    with pytest.raises(ValueError, match="at least one run, got 0"):
        fly_plan(lib, world, _plan(lib, world.start, "b"), runs=0, seed=1)


def test_open_water_never_collides(lib: TrimLibrary) -> None:
    world = open_world()
    ms = _plan(lib, world.start, "adb")
    r = fly_plan(lib, world, ms, 200, seed=3)
    assert r.runs == 200 and not r.collided.any() and r.p_hit == 0.0
    assert np.all(np.isfinite(r.t_complete_s))
    # the turn in place ends on heading, so completion times scatter around the nominal 15 s
    assert np.all(np.abs(r.t_complete_s - 15.0) < 2.0)
    lo, hi = r.ci95()
    assert lo == pytest.approx(0.0, abs=1e-15) and hi == pytest.approx(Z95**2 / (200 + Z95**2), rel=1e-12)
    risk = evaluate_plan(lib, world, ms, lib.cfg.planner.dt_obs_s, with_samples=False)
    assert risk.p_hit == 0.0 and risk.cost_s == pytest.approx(15.0, abs=1e-9)


def test_a_plan_through_a_wall_always_collides(lib: TrimLibrary) -> None:
    world = _walled()
    ms = _plan(lib, world.start, "b")
    r = fly_plan(lib, world, ms, 150, seed=4)
    assert r.collided.all() and r.p_hit == 1.0
    # the footprint (radius 0.15) touches the wall at x = 0.25, i.e. after about 0.25 / 0.15 s plus the spin-up
    assert np.all(r.t_collision_s > 1.0) and np.all(r.t_collision_s < 4.0)
    lo, hi = r.ci95()
    assert hi == pytest.approx(1.0, abs=1e-15) and lo == pytest.approx(150 / (150 + Z95**2), rel=1e-12)
    risk = evaluate_plan(lib, world, ms, lib.cfg.planner.dt_obs_s, with_samples=False)
    assert risk.p_hit == 1.0 and math.isinf(risk.cost_s)


def _result(collided: list[bool]) -> McResult:
    c = np.array(collided, dtype=bool)
    nan = np.full(len(c), np.nan)
    return McResult(len(c), c, nan, nan, None, None, 0.0)


def _wilson_roots(k: int, n: int) -> tuple[float, float]:
    """Wilson's interval from its definition: the p with (k/n - p)^2 = z^2 p (1 - p) / n."""
    ph = k / n
    a = 1 + Z95**2 / n
    b = -(2 * ph + Z95**2 / n)
    c = ph * ph
    disc = math.sqrt(max(b * b - 4 * a * c, 0.0))
    return (-b - disc) / (2 * a), (-b + disc) / (2 * a)


@pytest.mark.parametrize("n", [1, 3, 5, 10, 30, 100, 300])
@pytest.mark.parametrize("k_of", ["zero", "all", "third"])
def test_the_wilson_interval_matches_its_definition(n: int, k_of: str) -> None:
    k = {"zero": 0, "all": n, "third": n // 3}[k_of]
    r = _result([True] * k + [False] * (n - k))
    lo, hi = r.ci95()
    ref_lo, ref_hi = _wilson_roots(k, n)
    assert lo == pytest.approx(ref_lo, abs=1e-12) and hi == pytest.approx(ref_hi, abs=1e-12)
    assert r.p_hit == k / n
    # closed forms at the edges: [0, z^2/(n+z^2)] and [n/(n+z^2), 1]
    if k == 0:
        assert hi == pytest.approx(Z95**2 / (n + Z95**2), rel=1e-12)
    if k == n:
        assert lo == pytest.approx(n / (n + Z95**2), rel=1e-12)


def test_the_wilson_interval_contains_p_exactly_at_k_0_and_k_n() -> None:
    for n in range(1, 301):
        for k in (0, n):
            lo, hi = _result([True] * k + [False] * (n - k)).ci95()
            assert lo <= k / n <= hi, (k, n, lo, hi)


def test_the_wilson_interval_in_the_middle() -> None:
    lo, hi = _result([True] * 30 + [False] * 70).ci95()
    assert (lo, hi) == pytest.approx((0.21895, 0.39585), abs=1e-5)   # 30 of 100
    assert lo < 0.3 < hi


def test_prediction_and_mc_share_the_sample_grid_and_agree(lib: TrimLibrary) -> None:
    """Small run (300): the analytic mean/sd against MC on the a-d-b plan (turn, turn in place, straight)."""
    world = open_world()
    ms = _plan(lib, world.start, "adb")
    pred = predicted_samples(lib, world, ms, 1.0)
    assert [round(s.t_s, 9) for s in pred] == [float(k) for k in range(1, 16)]
    v = validate(lib, world, ms, runs=300, seed=2, sample_dt=1.0)
    assert v.n_samples == len(pred) and v.mc.sample_t_s is not None
    np.testing.assert_allclose(v.mc.sample_t_s, [s.t_s for s in pred], atol=1e-12)
    assert v.worst_mean_z < 0.5, v.worst_mean_at
    assert v.worst_sd_rel < 0.3, v.worst_sd_at
    assert v.worst_mean_at[1] in COMPONENTS and v.worst_sd_at[1] in COMPONENTS
    # the terminated coordinate (heading after d, sample at 10 s) is exactly zero in both
    k = 9
    assert pred[k].ebar[5] == 0.0 and pred[k].Sigma[5, 5] == 0.0
    assert v.mc.samples is not None
    assert np.nanmax(np.abs(v.mc.samples[:, k, 5])) < 0.05   # the MC records the error at the crossing


def test_waypoint_legs_complete_at_the_crossing_line(lib: TrimLibrary) -> None:
    world = open_world()
    turn, leg = make_waypoint_maneuver(lib["a"], lib["b"], world.start, np.array([2.0, 1.0]), 0)
    r = fly_plan(lib, world, [turn, leg], 100, seed=5, sample_dt=leg.duration_s + turn.duration_s)
    assert not r.collided.any()
    nominal = turn.duration_s + leg.duration_s
    assert np.all(np.abs(r.t_complete_s - nominal) < 1.5)
    assert r.samples is not None
    # at the last (termination) sample the along-track error relative to the waypoint is ~ one step
    assert np.nanmax(np.abs(r.samples[:, -1, 3])) < 0.01


def test_the_analytic_risk_is_near_the_mc_estimate_for_a_grazing_wall(lib: TrimLibrary) -> None:
    """Sanity only (300 runs): a straight 10-s run 4 cm inside the C-space rim of a parallel wall.
    The analytic value depends on dt_obs (analytic-risk.md 4.7); at 2-3 s it sits within ~0.05 of MC."""
    world = World("corridor", Pose(0.0, 0.0, 0.0), Goal(5.0, 0.0, 0.2),
                  (np.array([[-1.0, 0.19], [3.0, 0.19], [3.0, 1.0], [-1.0, 1.0]]),), None, (), 0.15)
    ms = _plan(lib, world.start, "bb")
    mc = fly_plan(lib, world, ms, 300, seed=11)
    lo, hi = mc.ci95()
    for dt_obs in (2.0, 3.0):
        risk = evaluate_plan(lib, world, ms, dt_obs, with_samples=False)
        assert abs(risk.p_hit - mc.p_hit) < 0.1, (dt_obs, risk.p_hit, mc.p_hit)
        assert lo - 0.02 <= risk.p_hit <= hi + 0.02
        assert risk.cost_s == pytest.approx(10.0 / (1.0 - risk.p_hit), rel=1e-12)
    # a smaller sample interval counts the same excursion more often: more risk (4.7)
    p = [evaluate_plan(lib, world, ms, dt, with_samples=False).p_hit for dt in (0.5, 1.0, 2.0, 3.0)]
    assert all(a > b for a, b in zip(p, p[1:])), p
