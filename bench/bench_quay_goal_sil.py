"""A goal drawn on a quay, flown by the onboard loop in the lockstep SIL: does the vessel arrive, and does it touch?

The harbour from (10, 0) heading 90 deg to a goal of radius 0.3 m centred on the seaward face of the west
breakwater, (2, -6): with the hull (0.15 m) only a 0.15-m band of the circle is free.  The planner ends the plan
at the goal's waypoint (planner.waypoints.goal_waypoint).  Each seed is one lockstep mission in the paper's waves
(`riskpilot sim lockstep harbour --start 10,0,90 --goal 2,-6 --seed N`, 300 s allowed), once with the waypoint
rule as configured (max min(clearance, CLEARANCE_OVER_MARGIN x margin inside the circle)) and once with the
point of most clearance alone (CLEARANCE_OVER_MARGIN = inf), the rule it replaced.

    python bench/bench_quay_goal_sil.py [--seeds 18]      (~1 min for 18)

Prints per rule: the waypoint, missions that reached the goal, missions that touched the breakwater, the least
clearance, the median mission time and plans adopted.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import planner.waypoints as waypoints  # noqa: E402
from autopilot.scenario import load_scenario  # noqa: E402
from hil_sim.lockstep import run_mission, waves_config  # noqa: E402
from planner.world import Goal, Pose  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=18, help="missions per rule (seeds 1..N)")
    args = ap.parse_args()
    sc = load_scenario("harbour")
    sc = replace(sc, world=replace(sc.world, start=Pose(10.0, 0.0, math.radians(90.0)), goal=Goal(2.0, -6.0, 0.3)),
                 start_nu=(0.0, 0.0, 0.0))
    configured = waypoints.CLEARANCE_OVER_MARGIN
    for label, weight in ((f"clearance over margin {configured:g} (configured)", configured),
                          ("most clearance alone (before)", math.inf)):
        waypoints.CLEARANCE_OVER_MARGIN = weight     # goal_waypoint reads it at each call; the lockstep plans in-line
        wp = waypoints.goal_waypoint(sc.world)
        clear = float(sc.world.clearance(wp[None, :])[0])
        inside = sc.world.goal.radius_m - math.hypot(wp[0] - 2.0, wp[1] + 6.0)
        runs = [run_mission(sc, waves_config("paper", s), s, max_time_s=300.0) for s in range(1, args.seeds + 1)]
        reached = sum(r.reached_goal and not r.collided for r in runs)
        touched = [i + 1 for i, r in enumerate(runs) if r.collided]
        print(f"{label}: waypoint ({wp[0]:.3f}, {wp[1]:.3f}), {clear * 100:.1f} cm clear, {inside * 100:.1f} cm inside "
              f"the circle; reached {reached}/{len(runs)}, touched the breakwater {len(touched)} "
              f"(seeds {touched or '-'}); least clearance {min(r.min_clearance_m for r in runs):.3f} m; median time "
              f"{statistics.median(r.time_s for r in runs):.1f} s, median plans adopted "
              f"{statistics.median(len(r.plan_codes) for r in runs):g}")
    waypoints.CLEARANCE_OVER_MARGIN = configured
    return 0


if __name__ == "__main__":
    sys.exit(main())
