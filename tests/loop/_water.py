"""Open-water scenarios for the lockstep loop tests: the built-in vessel in a bounded box of water."""

from __future__ import annotations

import numpy as np

from autopilot.config import load_vessel
from autopilot.scenario import Scenario
from planner.world import Goal, Pose, World


def open_water(goal: tuple[float, float] = (3.0, 0.0), box: tuple[float, float, float, float] = (-2.0, -3.0, 8.0, 3.0),
               obstacles: tuple[np.ndarray, ...] = ()) -> Scenario:
    """Start at the origin heading north, at rest; goal region of 0.2 m; bounds the box (x0, y0, x1, y1)."""
    vessel = load_vessel(None)
    x0, y0, x1, y1 = box
    world = World("open-water", Pose(0.0, 0.0, 0.0), Goal(goal[0], goal[1], 0.2), obstacles,
                  np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]), footprint_radius_m=vessel.hull.footprint_radius_m)
    return Scenario("open-water", "<test>", world, vessel, (0.0, 0.0, 0.0))
