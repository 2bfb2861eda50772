"""Optimality within the maneuver framework (issue 3, item 2): with plain A* (heuristic weight 1) and
no dominance merging, the planner's cost equals an exhaustive enumeration's on small worlds, both
risk-aware (T / (1 - P_hit)) and --no-risk (T)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from _planning_helpers import exhaustive, in_goal, plan_depth
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from planner.result import PlanResult
from planner.search import Budget, Planner, Status
from planner.trims import TrimLibrary
from planner.world import Goal, Pose, World

R = 0.15


def _box(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])


WORLDS = {
    "gap": World("gap", Pose(0, 0, 0), Goal(2.8, 0.0, 0.2),
                 (_box(1.2, -0.45, 1.6, -0.2), _box(1.2, 0.2, 1.6, 0.45)), footprint_radius_m=R),
    "wall-left": World("wall-left", Pose(0, 0, 0), Goal(2.6, 0.3, 0.2), (_box(1.2, -0.6, 1.5, 0.05),),
                       footprint_radius_m=R),
    "two-boxes": World("two-boxes", Pose(0, 0, 0.3), Goal(2.7, 0.5, 0.2),
                       (_box(1.0, 0.3, 1.6, 0.6), _box(1.7, -0.6, 2.1, -0.1)), footprint_radius_m=R),
    "offset-goal": World("offset-goal", Pose(0, 0, 0), Goal(2.2, 0.6, 0.2), (_box(0.9, 0.1, 1.3, 0.6),),
                         footprint_radius_m=R),
}
FAST = [("gap", False), ("gap", True), ("wall-left", True), ("two-boxes", True), ("offset-goal", True)]
SLOW = [("wall-left", False), ("two-boxes", False), ("offset-goal", False)]


def _check(small_trims: TrimLibrary, name: str, no_risk: bool) -> None:
    world = WORLDS[name]
    planner = Planner(small_trims)
    res = planner.plan(world, no_risk=no_risk)
    assert res.status is Status.EXACT and res.plan is not None
    assert in_goal(res.plan.maneuvers[-1].end, world)
    depth = plan_depth(res.plan.maneuvers)
    best = exhaustive(planner, world, depth, no_risk=no_risk)
    assert math.isfinite(best.cost)
    assert math.isclose(res.cost_s, best.cost, rel_tol=1e-9), (res.plan.code(), res.cost_s, best.cost)
    if no_risk:
        assert res.cost_s == res.duration_s
    else:
        assert math.isclose(res.cost_s, res.duration_s / (1.0 - res.p_hit), rel_tol=1e-9)
    # one level deeper finds nothing cheaper either (the optimum is not just the best of A*'s depth)
    if depth <= 2:
        deeper = exhaustive(planner, world, depth + 1, no_risk=no_risk)
        assert deeper.cost >= best.cost - 1e-9 * best.cost


@pytest.mark.parametrize(("name", "no_risk"), FAST)
def test_astar_cost_equals_exhaustive_search(small_trims: TrimLibrary, name: str, no_risk: bool) -> None:
    _check(small_trims, name, no_risk)


@pytest.mark.slow
@pytest.mark.parametrize(("name", "no_risk"), SLOW)
def test_astar_cost_equals_exhaustive_search_risk_slow(small_trims: TrimLibrary, name: str, no_risk: bool) -> None:
    _check(small_trims, name, no_risk)


def test_no_plan_exists_within_reach_when_astar_says_infeasible(small_trims: TrimLibrary) -> None:
    """A box too close ahead for forward-only trims: A* exhausts its tree; the enumeration to depth 4
    confirms no plan of that length exists."""
    world = World("tight", Pose(0, 0, 0), Goal(2.5, 0.0, 0.2), (_box(1.0, -0.25, 1.4, 0.25),), footprint_radius_m=R)
    planner = Planner(small_trims)
    res = planner.plan(world, no_risk=True)
    assert res.status is Status.INFEASIBLE and res.plan is None
    assert math.isinf(exhaustive(planner, world, 4, no_risk=True).cost)


@st.composite
def small_worlds(draw: st.DrawFn) -> World:
    n = draw(st.integers(1, 2))
    obs = []
    for _ in range(n):
        x0 = draw(st.floats(0.8, 2.0))
        y0 = draw(st.floats(-0.9, 0.6))
        obs.append(_box(x0, y0, x0 + draw(st.floats(0.1, 0.5)), y0 + draw(st.floats(0.1, 0.6))))
    dist = draw(st.floats(1.5, 3.0))
    ang = draw(st.floats(-0.6, 0.6))
    goal = Goal(dist * math.cos(ang), dist * math.sin(ang), 0.2)
    return World("random-small", Pose(0, 0, draw(st.floats(-0.5, 0.5))), goal, tuple(obs), footprint_radius_m=R)


@settings(max_examples=8, deadline=None, database=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(small_worlds())
def test_astar_no_risk_equals_exhaustive_on_random_small_worlds(small_trims: TrimLibrary, world: World) -> None:
    _random_case(small_trims, world, no_risk=True)


@pytest.mark.slow
@settings(max_examples=40, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much, HealthCheck.function_scoped_fixture])
@given(small_worlds(), st.booleans())
def test_astar_equals_exhaustive_on_random_small_worlds_slow(small_trims: TrimLibrary, world: World,
                                                            no_risk: bool) -> None:
    _random_case(small_trims, world, no_risk=no_risk)


def _random_case(small_trims: TrimLibrary, world: World, no_risk: bool) -> None:
    assume(world.clearance(np.array([[0.0, 0.0], [world.goal.x_m, world.goal.y_m]]))[0] > 0.0)
    planner = Planner(small_trims)
    res = planner.plan(world, no_risk=no_risk, budget=Budget(400))
    assume(res.status is not Status.TIMEOUT)
    _compare(planner, world, res, no_risk)


def _compare(planner: Planner, world: World, res: PlanResult, no_risk: bool) -> None:
    """A*'s result against the exhaustive enumeration to the depth of its plan (or to depth 2 without a plan)."""
    if res.plan is None:
        assert res.status in (Status.INFEASIBLE, Status.INVALID_GOAL)
        assert math.isinf(exhaustive(planner, world, 2, no_risk=no_risk).cost)
        return
    best = exhaustive(planner, world, plan_depth(res.plan.maneuvers), no_risk=no_risk)
    if res.heuristic_weight > 1.0:
        # the first search used up its share of the budget and the weighted fallback found the plan: within
        # its weight of the optimum, not the optimum (a hypothesis draw found bc(aw) 41.41 s against 40.74 s)
        assert best.cost * (1 - 1e-9) <= res.cost_s <= res.heuristic_weight * best.cost * (1 + 1e-9), \
            (res.plan.code(), res.cost_s, best.cost, res.heuristic_weight)
        return
    assert math.isclose(res.cost_s, best.cost, rel_tol=1e-9), (res.plan.code(), res.cost_s, best.cost)


def test_a_plan_of_the_weighted_fallback_is_held_to_its_weight_not_to_the_optimum(small_trims: TrimLibrary) -> None:
    """The world a hypothesis draw of the slow test found: with 400 expansions the first search runs out of
    its share and the fallback (weight 3) plans bc(aw) at 41.41 s, where the optimum of that depth is 40.74 s.
    The check is then best <= cost <= 3 best, which it meets; plain A* (weight 1) is held to equality."""
    world = World("random-small", Pose(0, 0, -0.5), Goal(2.108420042862324, 0.26493380844360886, 0.2),
                  (_box(1.0, 0.0, 1.5, 0.5),), footprint_radius_m=R)
    planner = Planner(small_trims)
    res = planner.plan(world, budget=Budget(400))
    assert res.status is Status.EXACT and res.heuristic_weight == 3.0
    _compare(planner, world, res, no_risk=False)


@pytest.mark.parametrize("name", sorted(WORLDS))
def test_the_start_bound_is_below_the_exhaustive_optimum(small_trims: TrimLibrary, name: str) -> None:
    """Planner.start_bound (the heuristic with the framework's bound, planner.frontier.FrameworkBound) never
    exceeds the shortest plan's duration found by the exhaustive enumeration (to the depth of A*'s plan)."""
    world = WORLDS[name]
    planner = Planner(small_trims)
    res = planner.plan(world, no_risk=True)
    assert res.plan is not None
    best = exhaustive(planner, world, plan_depth(res.plan.maneuvers), no_risk=True)
    assert planner.start_bound(world) <= best.cost + 1e-9, (planner.start_bound(world), best.cost)


def test_the_framework_bound_in_open_water(trims: TrimLibrary) -> None:
    """Open water, the goal (radius 0.25 m) 3 m ahead: the geometric bound is (3 - 0.25 - 0.02) / U = 18.2 s; a
    plan of trims alone lasts a multiple of 5 s (at least 20 s) and one with a waypoint leg passes the leg's
    waypoint, the goal's centre at the nearest, (3 - 0.02) / U = 19.87 s away.  Both bbbb and (aw) take 20 s."""
    world = World("open", Pose(0, 0, 0), Goal(3.0, 0.0, 0.25), (), footprint_radius_m=0.15)
    planner = Planner(trims)
    h_geo = planner.map_tables(world)[0](world.start.xy())
    u, slack = planner.progress.speed_mps, planner.progress.slack_m
    assert math.isclose(h_geo, (3.0 - 0.25 - slack) / u, rel_tol=1e-12)
    assert math.isclose(planner.start_bound(world), (3.0 - slack) / u, rel_tol=1e-12)
    res = planner.plan(world, no_risk=True)
    assert res.plan is not None and math.isclose(res.duration_s, 20.0, rel_tol=1e-9)
    assert planner.start_bound(world) <= res.duration_s
