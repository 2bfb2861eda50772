"""Regression tests for planner bugs found while testing issue 3."""

from __future__ import annotations

import numpy as np

from planner.search import Planner, Status
from planner.trims import TrimLibrary
from planner.waypoints import goal_waypoint, waypoint_library
from planner.world import Goal, MovingObstacle, Pose, World


def _box(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])


BOUNDS = _box(-1, -2, 6, 2)
ISLANDS = (_box(1.5, -0.34, 2.3, -0.24), _box(1.5, 0.24, 2.3, 0.34))


def test_goal_left_by_a_moving_obstacle_is_valid(trims: TrimLibrary) -> None:
    ferry = MovingObstacle(_box(4.2, -0.3, 4.8, 0.3), (0.0, 0.2))   # on the goal at t = 0, leaving east
    w = World("ferry", Pose(0, 0, 0), Goal(4.5, 0.0, 0.2), (), BOUNDS, (ferry,), footprint_radius_m=0.15)
    assert Planner(trims).plan(w, no_risk=True, t0_abs=20.0).status is Status.EXACT


def test_plan_does_not_depend_on_the_planners_history(trims: TrimLibrary) -> None:
    mover = MovingObstacle(_box(2.3, 0.5, 3.1, 1.5), (0.0, 1.0))   # over two corner waypoints at t = 0 only
    with_mover = World("a", Pose(0, 0, 0), Goal(4.5, 0.0, 0.2), ISLANDS, BOUNDS, (mover,), footprint_radius_m=0.15)
    static = World("b", Pose(0, 0, 0), Goal(4.5, 0.0, 0.2), ISLANDS, BOUNDS, (), footprint_radius_m=0.15)
    used = Planner(trims)
    used.plan(with_mover, no_risk=True)
    assert len(used.map_tables(static)[1]) == len(waypoint_library(static, trims.cfg.planner.waypoint_buffer_m))
    a = used.plan(static)
    b = Planner(trims).plan(static)
    assert a.plan is not None and b.plan is not None
    assert a.plan.code() == b.plan.code()


def test_a_parked_moving_obstacle_over_the_goal_is_an_invalid_goal_at_once(trims: TrimLibrary) -> None:
    """A zero-velocity moving obstacle (a boat at anchor) on the whole goal circle never leaves: INVALID_GOAL
    before any search.  Before, the goal check ignored every moving obstacle and the search ran its whole budget
    (100 s onboard, 20000 expansions) to TIMEOUT.  The same obstacle under way is still a valid goal."""
    anchored = MovingObstacle(_box(4.2, -0.3, 4.8, 0.3), (0.0, 0.0))
    w = World("anchored", Pose(0, 0, 0), Goal(4.5, 0.0, 0.2), (), BOUNDS, (anchored,), footprint_radius_m=0.15)
    res = Planner(trims).plan(w, no_risk=True)
    assert res.status is Status.INVALID_GOAL and res.iterations == 0
    leaving = World("leaving", Pose(0, 0, 0), Goal(4.5, 0.0, 0.2), (), BOUNDS,
                    (MovingObstacle(_box(4.2, -0.3, 4.8, 0.3), (0.0, 0.2)),), footprint_radius_m=0.15)
    assert Planner(trims).plan(leaving, no_risk=True, t0_abs=20.0).status is Status.EXACT


def test_a_parked_moving_obstacle_on_part_of_the_goal_moves_its_waypoint(trims: TrimLibrary) -> None:
    """Parked over the goal's centre but not its whole circle: the goal's waypoint is the free part of the
    circle (as for a goal on a quay), and the plan ends clear of the parked obstacle; one planner, asked with and
    without it, keeps the two goal points apart (the per-map cache key holds the parked obstacles)."""
    goal = Goal(4.5, 0.0, 0.6)
    anchored = MovingObstacle(_box(4.3, -0.8, 4.7, 0.8), (0.0, 0.0))     # across the centre, east-west band free
    w = World("anchored", Pose(0, 0, 0), goal, (), BOUNDS, (anchored,), footprint_radius_m=0.15)
    planner = Planner(trims)
    free = planner.plan(World("free", Pose(0, 0, 0), goal, (), BOUNDS, (), footprint_radius_m=0.15), no_risk=True)
    res = planner.plan(w, no_risk=True)
    assert free.status is Status.EXACT and res.status is Status.EXACT and res.plan is not None
    wp = planner.map_tables(w)[1][-1]
    assert float(w.fixed().clearance(wp[None, :])[0]) > 0.0 and abs(wp[0] - 4.5) > 0.2
    assert np.array_equal(goal_waypoint(w), wp)        # what `riskpilot plan --json` reports as goal_waypoint
    end = res.plan.maneuvers[-1].end
    assert float(w.fixed().clearance(np.array([[end.x_m, end.y_m]]))[0]) > 0.0
    assert np.hypot(end.x_m - goal.x_m, end.y_m - goal.y_m) <= goal.radius_m
