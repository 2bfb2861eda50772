"""Regression tests for planner bugs found while testing issue 3."""

from __future__ import annotations

import numpy as np

from planner.search import Planner, Status
from planner.trims import TrimLibrary
from planner.waypoints import waypoint_library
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
