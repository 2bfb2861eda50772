"""Uploaded missions flown by the onboard loop in the lockstep SIL, and what the reverse trims' controllers do to them.

Two-islands in the paper's waves, each seed one lockstep mission of three items uploaded as one MissionCommand
(autopilot.mission): (1.9, 1.0) held 3 s, then the second item, then the scenario's goal (4.5, 0), 200 s allowed.
"ahead": the second item is (3.4, 1.0), on along the islands; "behind": it is (3.4, -1.0), back across them, so
after the hold the planner backs up with the reverse trims g h i.  Each mission set is flown with three vessel
configs: the default (`[lqr] position_feedback = "abcghi"`: the reverse trims regulate position too), the paper's
controllers ("abc": the reverse trims control the velocity only) and no reverse trims at all (`[planner] trims =
"abcdef"`, with the default controllers).

    python bench/bench_mission_sil.py [--seeds 10]      (~1 min for 10)

Prints per mission set and config: missions complete (all three items, in order) without contact, those that
touched an island (the SIL accepts plans up to P(hit) 0.35: `hil_sim.lockstep.sil_config`), the median mission
time (an incomplete one counts as infinite) and the largest complete one, the median plans adopted, and the
missions whose plans used a reverse trim.
"""

from __future__ import annotations

import argparse
import statistics
import sys
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from autopilot.messages import ArmCommand, MissionCommand, MissionItem, SetModeCommand, VehicleMode  # noqa: E402
from autopilot.scenario import Scenario, load_scenario  # noqa: E402
from hil_sim.lockstep import ARM_S, GOAL_S, run_mission, waves_config  # noqa: E402

MISSIONS = {
    "ahead": (MissionItem(0, 1.9, 1.0, 0.0, 3.0), MissionItem(1, 3.4, 1.0), MissionItem(2, 4.5, 0.0)),
    "behind": (MissionItem(0, 1.9, 1.0, 0.0, 3.0), MissionItem(1, 3.4, -1.0), MissionItem(2, 4.5, 0.0)),
}


def configs(sc: Scenario) -> dict[str, Scenario]:
    v = sc.vessel
    return {
        'default ("abcghi")': sc,
        'paper ("abc")': replace(sc, vessel=replace(v, lqr=replace(v.lqr, position_feedback="abc"))),
        'no reverse trims': replace(sc, vessel=v.with_planner(trims="abcdef")),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10, help="missions per set and config (seeds 1..N)")
    args = ap.parse_args()
    if args.seeds < 1:
        ap.error(f"--seeds must be at least 1, got {args.seeds}")
    sc = load_scenario("two-islands")
    print(f"two-islands, paper waves, seeds 1..{args.seeds}, three-item missions, 200 s allowed")
    for name, items in MISSIONS.items():
        script = [(ARM_S, ArmCommand(0, True)), (GOAL_S, MissionCommand(0, items)),
                  (GOAL_S, SetModeCommand(0, VehicleMode.AUTO))]
        for label, scen in configs(sc).items():
            done, times, plans, reverse, hit = 0, [], [], 0, []
            for seed in range(1, args.seeds + 1):
                res = run_mission(scen, waves_config("paper", seed), seed, script=script, max_time_s=200.0)
                ok = res.reached_goal and not res.collided
                done += ok
                if res.collided:
                    hit.append(seed)
                times.append(res.time_s if ok else float("inf"))
                plans.append(res.plans_adopted)
                reverse += any(ch in code for code in res.plan_codes for ch in "ghi")
            finite = [t for t in times if t != float("inf")]
            timing = (f"median {statistics.median(times):.1f} s, max {max(finite):.1f} s" if finite else "none complete")
            print(f"{name:6s} {label:20s}: complete {done}/{args.seeds}, collided {len(hit)} (seeds {hit or '-'}); "
                  f"time {timing}; median plans adopted {statistics.median(plans):g}; missions backing up (g h i) "
                  f"{reverse}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
