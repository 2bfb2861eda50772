"""Open-water worlds of 20, 50 and 100 m with one or a few islands between start and goal, shared by
tests/planning/test_planning_scale.py and bench/bench_planner_scale.py."""

from __future__ import annotations

import numpy as np

from planner.world import Goal, Pose, World


def _box(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])


def _world(name: str, length_m: float, obstacles: tuple[np.ndarray, ...], half_width_m: float) -> World:
    bounds = _box(-2.0, -half_width_m, length_m + 2.0, half_width_m)
    return World(name, Pose(0.0, 0.0, 0.0), Goal(length_m, 0.0, 0.25), obstacles, bounds, footprint_radius_m=0.15)


def scale_worlds() -> dict[str, World]:
    """The start at the origin heading north, straight at the first island; the goal (radius 0.25 m) L m north;
    bounds 2 m beyond both ends (x north, y east)."""
    worlds = [
        # 20 m: one 2 m x 1.6 m island across the straight line, a little to the east of it
        _world("open-20", 20.0, (_box(9.0, -0.6, 11.0, 1.0),), 6.0),
        # 20 m: a 4 m square island centred on the straight line (both ways round it cost the same)
        _world("open-20-wide", 20.0, (_box(8.0, -2.0, 12.0, 2.0),), 6.0),
        # 50 m: a 5 m island on the line and a smaller one beyond it to the west
        _world("open-50", 50.0, (_box(22.0, -2.0, 27.0, 3.0), _box(36.0, -4.0, 38.0, -1.5)), 12.0),
        # 100 m: three islands, the first across the line
        _world("open-100", 100.0, (_box(40.0, -4.0, 50.0, 6.0), _box(65.0, -12.0, 70.0, -3.0),
                                   _box(80.0, 2.0, 84.0, 8.0)), 25.0),
    ]
    return {w.name: w for w in worlds}
