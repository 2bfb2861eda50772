"""Typed planner results instead of exceptions: invalid start, invalid goal, infeasible, timeout."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from autopilot.scenario import Scenario
from planner.search import Budget, Planner, Status
from planner.trims import TrimLibrary
from planner.vessel import VesselConfig
from planner.world import Goal, Pose, World


def _box(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])


BOUNDS = _box(-1.5, -1.5, 4.5, 1.5)
ISLAND = _box(1.0, -0.3, 1.6, 0.3)


def _no_plan(res: object) -> None:
    assert res.plan is None  # type: ignore[attr-defined]
    assert res.p_hit == 1.0 and math.isinf(res.cost_s)  # type: ignore[attr-defined]


@pytest.mark.parametrize("start", [Pose(1.3, 0.0, 0.0),       # inside the island
                                   Pose(0.9, 0.0, 0.0),       # footprint overlaps it (0.15 m radius)
                                   Pose(-3.0, 0.0, 0.0),      # outside the bounds
                                   Pose(-1.4, 0.0, 0.0)])     # footprint crosses the bounds
def test_invalid_start(trims: TrimLibrary, start: Pose) -> None:
    w = World("s", start, Goal(3.5, 0.0, 0.2), (ISLAND,), BOUNDS, footprint_radius_m=0.15)
    for no_risk in (False, True):
        res = Planner(trims).plan(w, no_risk=no_risk)
        assert res.status is Status.INVALID_START
        _no_plan(res)
        assert res.iterations == 0


def test_invalid_goal(trims: TrimLibrary) -> None:
    """The whole goal region (radius 0.2) lies inside an obstacle."""
    w = World("g", Pose(0, 0, 0), Goal(3.0, 0.0, 0.2), (_box(2.5, -0.6, 3.5, 0.6),), BOUNDS, footprint_radius_m=0.15)
    res = Planner(trims).plan(w)
    assert res.status is Status.INVALID_GOAL
    _no_plan(res)
    # a point goal inside an obstacle too
    w0 = World("g0", Pose(0, 0, 0), Goal(1.3, 0.0, 0.0), (ISLAND,), BOUNDS, footprint_radius_m=0.15)
    assert Planner(trims).plan(w0, no_risk=True).status is Status.INVALID_GOAL


def test_goal_partly_free_is_not_invalid(trims: TrimLibrary) -> None:
    """Goal centre inside an obstacle but part of the region free: planned to, not rejected."""
    w = World("gp", Pose(0, 0, 0), Goal(2.0, 0.0, 0.6), (_box(1.9, -0.1, 2.1, 0.1),), BOUNDS, footprint_radius_m=0.15)
    res = Planner(trims).plan(w, no_risk=True)
    assert res.status is not Status.INVALID_GOAL


def test_infeasible_goal_inside_a_wall_ring_is_known_at_once(trims: TrimLibrary) -> None:
    """Goal enclosed by four walls: no path around the C-space obstacles joins start and goal (the
    visibility graph says so), so the default planner answers INFEASIBLE without searching."""
    ring = (_box(2.0, -0.8, 2.2, 0.8), _box(3.6, -0.8, 3.8, 0.8), _box(2.0, -0.8, 3.8, -0.6), _box(2.0, 0.6, 3.8, 0.8))
    w = World("ring", Pose(0, 0, 0), Goal(2.9, 0.0, 0.2), ring, BOUNDS, footprint_radius_m=0.15)
    for no_risk in (True, False):
        res = Planner(trims).plan(w, no_risk=no_risk)
        assert res.status is Status.INFEASIBLE, res.status
        _no_plan(res)
        assert res.iterations == 0
    # a gap wider than the footprint opens the ring again: a plan is searched for (and found)
    gap = (_box(2.0, -0.8, 2.2, -0.25), _box(2.0, 0.25, 2.2, 0.8)) + ring[1:]
    opened = World("ring-gap", Pose(0, 0, 0), Goal(2.9, 0.0, 0.2), gap, BOUNDS, footprint_radius_m=0.15)
    assert Planner(trims).plan(opened, no_risk=True).status is Status.EXACT


def test_infeasible_goal_walled_in_by_the_bounds_exhausts_the_search(cfg: VesselConfig) -> None:
    """Three walls and the operating bounds enclose the goal: the heuristic ignores the bounds, so only the
    search can tell; it exhausts the (bounded, merged) state space and says INFEASIBLE."""
    lib = TrimLibrary(cfg.with_planner(trims="abc", merge_heading_deg=45.0, merge_position_m=0.25))
    top = float(BOUNDS[:, 1].max())
    walls = (_box(2.0, -0.8, 2.2, top + 0.5), _box(3.6, -0.8, 3.8, top + 0.5), _box(2.0, -0.8, 3.8, -0.6))
    w = World("u", Pose(0, 0, 0), Goal(2.9, 0.0, 0.2), walls, BOUNDS, footprint_radius_m=0.15)
    for no_risk in (True, False):
        res = Planner(lib).plan(w, no_risk=no_risk, budget=Budget(3000))
        assert res.status is Status.INFEASIBLE, res.status
        _no_plan(res)
        assert 0 < res.iterations < 3000


def test_timeout_after_one_expansion(two_islands: Scenario, two_islands_trims: TrimLibrary) -> None:
    res = Planner(two_islands_trims).plan(two_islands.world, budget=Budget(max_expansions=1))
    assert res.status is Status.TIMEOUT
    _no_plan(res)
    assert res.iterations == 1


def test_timeout_on_an_injected_clock(two_islands: Scenario, two_islands_trims: TrimLibrary) -> None:
    """The deadline is read from the injected clock (ns), once per loop turn; no wall time involved."""
    ticks = itertools.count()
    calls: list[int] = []

    def clock() -> int:
        t = next(ticks) * 1_000_000  # 1 ms per reading
        calls.append(t)
        return t

    res = Planner(two_islands_trims).plan(two_islands.world,
                                           budget=Budget(max_expansions=10**6, deadline_ns=5_000_000, clock_ns=clock))
    assert res.status is Status.TIMEOUT
    _no_plan(res)
    assert calls[-1] >= 5_000_000 and len(calls) == 6
    assert res.iterations <= 5
    # a far deadline on the same fake clock does not interfere
    far = Planner(two_islands_trims).plan(two_islands.world, no_risk=True,
                                           budget=Budget(10**6, deadline_ns=10**18, clock_ns=itertools.count().__next__))
    assert far.status is Status.EXACT


def test_deadline_without_clock_is_ignored(two_islands: Scenario, two_islands_trims: TrimLibrary) -> None:
    res = Planner(two_islands_trims).plan(two_islands.world, no_risk=True, budget=Budget(10**6, deadline_ns=0))
    assert res.status is Status.EXACT
