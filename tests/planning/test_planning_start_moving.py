"""Planning from an arbitrary start (measured velocity, mean pose error, covariance) and around
moving obstacles given in a scenario file ([[moving_obstacles]] with velocity_mps)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from autopilot.scenario import Scenario, load_scenario
from planner.maneuvers import Maneuver
from planner.risk import evaluate_plan, initial_state
from planner.search import Planner, Status
from planner.trims import TrimLibrary

NU0 = np.array([0.08, 0.01, 0.03])               # moving already: surge, sway (m/s), yaw rate (rad/s)
EBAR0 = np.array([0.03, -0.04, 0.05])           # mean pose error in the first reference frame
SIGMA0 = np.diag([1e-4, 1e-4, 1e-4, 4e-4, 9e-4, 2e-3])


def test_plan_from_a_moving_uncertain_start_reports_the_risk_cores_p_hit(two_islands: Scenario,
                                                                         two_islands_trims: TrimLibrary) -> None:
    lib = two_islands_trims
    st0 = initial_state(NU0, EBAR0, SIGMA0)
    res = Planner(lib).plan(two_islands.world, st0)
    assert res.status is Status.EXACT and res.plan is not None and res.risk is not None
    ev = evaluate_plan(lib, two_islands.world, list(res.plan.maneuvers), lib.cfg.planner.dt_obs_s, start=st0)
    assert res.p_hit == ev.p_hit
    assert math.isclose(res.duration_s, ev.duration_s, rel_tol=1e-12)
    # the search's incremental cost is the whole-plan evaluation's T / (1 - P_hit)
    assert math.isclose(res.cost_s, ev.cost_s, rel_tol=1e-9)
    # the start state matters: from rest with perfect knowledge the same plan is evaluated differently
    rest = evaluate_plan(lib, two_islands.world, list(res.plan.maneuvers), lib.cfg.planner.dt_obs_s)
    assert rest.p_hit != ev.p_hit


@pytest.mark.parametrize("which", ["risk", "shortest"])
def test_larger_initial_covariance_never_lowers_p_hit(two_islands: Scenario, two_islands_trims: TrimLibrary,
                                                      which: str) -> None:
    lib = two_islands_trims
    res = Planner(lib).plan(two_islands.world, initial_state(NU0, EBAR0, SIGMA0), no_risk=which == "shortest")
    assert res.plan is not None
    ms: list[Maneuver] = list(res.plan.maneuvers)
    rng = np.random.default_rng(7)
    extra = rng.normal(size=(6, 6)) * 0.01
    extra = extra @ extra.T                           # a random PSD increment
    ps = []
    for scale in (0.0, 0.5, 1.0, 2.0, 4.0):
        S = SIGMA0 * (1.0 + scale) + scale * extra    # increasing in the PSD order
        ps.append(evaluate_plan(lib, two_islands.world, ms, lib.cfg.planner.dt_obs_s,
                                start=initial_state(NU0, EBAR0, S), with_samples=False).p_hit)
    assert all(b >= a - 1e-12 for a, b in zip(ps, ps[1:], strict=False)), ps
    assert ps[-1] > ps[0]


@pytest.fixture(scope="module")
def fixed_trims(two_islands: Scenario) -> TrimLibrary:
    """One affine model per trim (no Sigma-dependent relinearisation): the paper's predictor."""
    return TrimLibrary(two_islands.vessel.with_planner(linearization="fixed"))


def _p_pair(lib: TrimLibrary, world: object, ms: list[Maneuver], seed: int, s0: float, s1: float) -> tuple[float, float]:
    rng = np.random.default_rng(seed)
    A, B = rng.normal(size=(6, 6)) * s0, rng.normal(size=(6, 6)) * s1
    e0 = rng.normal(size=3) * 0.03
    dt = lib.cfg.planner.dt_obs_s
    lo = evaluate_plan(lib, world, ms, dt, start=initial_state(None, e0, A @ A.T), with_samples=False)  # type: ignore[arg-type]
    hi = evaluate_plan(lib, world, ms, dt, start=initial_state(None, e0, A @ A.T + B @ B.T),  # type: ignore[arg-type]
                       with_samples=False)
    return lo.p_hit, hi.p_hit


@settings(max_examples=15, deadline=None, database=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(st.integers(0, 2**32 - 1), st.floats(0.001, 0.05), st.floats(0.001, 0.05), st.booleans())
def test_adding_any_covariance_never_lowers_p_hit(two_islands: Scenario, two_islands_trims: TrimLibrary,
                                                  fixed_trims: TrimLibrary, seed: int, s0: float, s1: float,
                                                  shortest: bool) -> None:
    """p_hit(Sigma0 + D) >= p_hit(Sigma0) for random PSD Sigma0, D and a random mean pose error, with the
    fixed-linearisation predictor (the default 'mean' one is not monotone: see the xfail below)."""
    res = Planner(two_islands_trims).plan(two_islands.world, no_risk=shortest)
    assert res.plan is not None
    lo, hi = _p_pair(fixed_trims, two_islands.world, list(res.plan.maneuvers), seed, s0, s1)
    assert hi >= lo - 1e-12, (lo, hi)


@pytest.mark.xfail(strict=True, reason="FINDING: with linearization = 'mean' (the default) the linearisation point "
                   "is chosen on a grid of (ebar, Sigma) (TrimDesign.lin_key), so a larger start covariance can move "
                   "it to another cell and lower p_hit: 0.043159 -> 0.043096 for a(cw2)(cw) on two-islands "
                   "(seed 18499; the 'fixed' predictor gives 0.055678 -> 0.055719, monotone)")
def test_default_predictor_p_hit_monotone_in_start_covariance(two_islands: Scenario,
                                                              two_islands_trims: TrimLibrary) -> None:
    res = Planner(two_islands_trims).plan(two_islands.world)
    assert res.plan is not None
    lo, hi = _p_pair(two_islands_trims, two_islands.world, list(res.plan.maneuvers), 18499, 0.001953125, 0.001)
    assert hi >= lo - 1e-12, (lo, hi)


# ---- moving obstacles ----------------------------------------------------------------------------

SCENARIO = """
name = "crossing"
[start]
x_m = 0.0
y_m = 0.0
heading_deg = 0.0
[goal]
x_m = 4.5
y_m = 0.0
radius_m = 0.2
[bounds]
vertices_m = [[-1, -2], [6, -2], [6, 2], [-1, 2]]
"""
# the straight leg (aw) reaches x = 2.25 at t = 15 s; a 0.3 m boat crosses there eastwards at 0.1 m/s
MOVER = """
[[moving_obstacles]]
name = "ferry"
vertices_m = [[2.1, {y0}], [2.4, {y0}], [2.4, {y1}], [2.1, {y1}]]
velocity_mps = [0.0, 0.1]
"""
STATIC = """
[[obstacles]]
vertices_m = [[2.1, {y0}], [2.4, {y0}], [2.4, {y1}], [2.1, {y1}]]
"""


def _scenario(tmp_path: Path, name: str, extra: str, yc: float) -> Scenario:
    p = tmp_path / f"{name}.toml"
    p.write_text(SCENARIO + extra.format(y0=yc - 0.15, y1=yc + 0.15), encoding="utf-8")
    return load_scenario(p)


@pytest.fixture(scope="module")
def straight(trims: TrimLibrary, tmp_path_factory: pytest.TempPathFactory) -> list[Maneuver]:
    sc = _scenario(tmp_path_factory.mktemp("open"), "open", "", 0.0)
    res = Planner(trims).plan(sc.world, no_risk=True)
    assert res.plan is not None and res.plan.code() == "(aw)"
    return list(res.plan.maneuvers)


def test_moving_obstacle_p_hit_depends_on_its_timing(tmp_path: Path, trims: TrimLibrary,
                                                     straight: list[Maneuver]) -> None:
    dt = trims.cfg.planner.dt_obs_s

    def p(sc: Scenario) -> float:
        return evaluate_plan(trims, sc.world, straight, dt).p_hit

    on_time = _scenario(tmp_path, "on_time", MOVER, -1.5)      # at y = 0 when the vessel gets there
    passed = _scenario(tmp_path, "passed", MOVER, -0.3)        # on the path at t = 0, gone by t = 15 s
    late = _scenario(tmp_path, "late", MOVER, -3.5)            # still 2 m away at t = 15 s
    assert len(on_time.world.moving) == 1 and on_time.world.moving[0].velocity_mps == (0.0, 0.1)
    assert p(on_time) > 0.99
    assert p(passed) < 1e-6 and p(late) < 1e-6
    # the same polygons held still give the opposite answers
    assert p(_scenario(tmp_path, "s_on_time", STATIC, -1.5)) < 1e-6
    assert p(_scenario(tmp_path, "s_passed", STATIC, -0.3)) > 0.3
    # a near miss lies in between, and the plan's start time on the obstacle clock shifts it
    near = _scenario(tmp_path, "near", MOVER, -1.95)           # 0.45 m short of the path at t = 15 s
    p_near = p(near)
    assert 1e-6 < p_near < 0.99
    world = on_time.world
    assert Planner(trims).reference_clear(world, tuple(straight), 20.0)
    assert not Planner(trims).reference_clear(world, tuple(straight), 0.0)


def test_planner_avoids_a_moving_obstacle_on_the_path(tmp_path: Path, trims: TrimLibrary,
                                                      straight: list[Maneuver]) -> None:
    sc = _scenario(tmp_path, "on_time", MOVER, -1.5)
    p = Planner(trims)
    res = p.plan(sc.world, initial_state(sc.start_nu))
    assert res.status is Status.EXACT and res.plan is not None
    assert res.plan.code() != "(aw)"
    assert p.reference_clear(sc.world, res.plan.maneuvers, 0.0)
    assert res.p_hit < 0.01
    shortest = p.plan(sc.world, no_risk=True)
    assert shortest.plan is not None and shortest.plan.code() != "(aw)"  # even --no-risk cannot drive through it
    # planned later on the obstacle clock (t0_abs), the boat has gone: straight through
    later = p.plan(sc.world, t0_abs=25.0, no_risk=True)
    assert later.plan is not None and later.plan.code() == "(aw)"
