"""A goal drawn on a quay, flown by the unchanged onboard loop in the lockstep SIL: the harbour from (10, 0) heading
90 deg to a goal of radius 0.3 m centred on the west breakwater's seaward face, (2, -6), a 0.15-m band of its
circle free of the hull.  The plan ends at the goal's waypoint, 9 cm off the wall and 6 cm inside the circle
(planner.waypoints.goal_waypoint): the vessel arrives without touching.  Seeds 2, 7 and 14 grazed the breakwater
with the waypoint of most clearance (1.5 cm inside the circle: it ended outside, replanned hops beside the wall);
bench/bench_quay_goal_sil.py flies seeds 1-18 with both rules."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from autopilot.scenario import load_scenario
from hil_sim.lockstep import run_mission, waves_config
from planner.world import Goal, Pose


@pytest.mark.parametrize("seed", [2, 7, 14])
def test_a_goal_on_the_breakwater_is_reached_without_touching_it(seed: int) -> None:
    sc = load_scenario("harbour")
    sc = replace(sc, world=replace(sc.world, start=Pose(10.0, 0.0, math.radians(90.0)), goal=Goal(2.0, -6.0, 0.3)),
                 start_nu=(0.0, 0.0, 0.0))
    res = run_mission(sc, waves_config("paper", seed), seed, max_time_s=300.0)
    assert res.reached_goal and not res.collided, (res.plan_codes, res.min_clearance_m)
    assert res.min_clearance_m > 0.0 and res.time_s < 130.0
    assert res.plan_codes[0] == "(aw1)(aw)"
