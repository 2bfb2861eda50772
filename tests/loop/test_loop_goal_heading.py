"""A goal's heading in the loop: a GoalCommand's yaw becomes the world goal's heading (NaN: any), the loop
declares the goal reached only on that heading, a lockstep mission to a scenario goal with heading_deg arrives
on it, and the recorded world carries it so that `log replay` replans the logged requests the same."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from autopilot.replan_manager import ReplanManager, ReplanSettings
from autopilot.scenario import load_scenario
from autopilot.world_meta import world_dict, world_metadata
from hil_sim.lockstep import run_mission
from logs_tools.logfile import LogFile
from logs_tools.replay import replay
from logs_tools.world_meta import world_from_dict
from planner.geometry import wrap_pi
from planner.world import Goal, Pose, World

ROOT = Path(__file__).resolve().parents[2]
TWO_ISLANDS = (ROOT / "autopilot" / "data" / "scenarios" / "two-islands.toml").read_text(encoding="utf-8")
HEADING_DEG, TOL_DEG = 315.0, 2.0


class _Idle:
    busy = False

    def submit(self, request: object) -> None: ...


def test_set_goal_carries_the_heading_and_keeps_the_tolerance() -> None:
    world = World("w", Pose(0, 0, 0), Goal(1.0, 1.0, 0.3, math.nan, math.radians(4.0)), ())
    mgr = ReplanManager(world, _Idle(), ReplanSettings())    # type: ignore[arg-type]
    mgr.set_goal(2.0, 3.0, heading_rad=1.25)
    assert mgr.world.goal == Goal(2.0, 3.0, 0.3, 1.25, math.radians(4.0))
    mgr.set_goal(4.0, 5.0, 0.5)                 # a mission item: no heading
    assert math.isnan(mgr.world.goal.heading_rad) and mgr.world.goal.radius_m == 0.5


def test_the_recorded_world_carries_the_goal_heading_and_older_logs_load() -> None:
    plain = World("w", Pose(0, 0, 0), Goal(1.0, 1.0, 0.3), ())
    d = world_dict(plain)
    assert set(d["goal"]) == {"x_m", "y_m", "radius_m"}        # as before goal headings
    assert world_from_dict(d, "log").goal == plain.goal
    headed = World("w", Pose(0, 0, 0), Goal(1.0, 1.0, 0.3, -0.5, 0.05), ())
    assert "NaN" not in world_metadata(plain)["world_json"]
    assert world_from_dict(world_dict(headed), "log").goal == headed.goal


def test_lockstep_mission_arrives_on_the_goal_heading(tmp_path: Path) -> None:
    text = TWO_ISLANDS.replace("radius_m = 0.2", f"radius_m = 0.2\nheading_deg = {HEADING_DEG}\n"
                                                  f"heading_tol_deg = {TOL_DEG}")
    assert text != TWO_ISLANDS
    path = tmp_path / "two-islands-heading.toml"
    path.write_text(text, encoding="utf-8")
    sc = load_scenario(path)
    assert sc.world.goal.heading_rad == math.radians(HEADING_DEG)
    log = tmp_path / "heading.mcap"
    res = run_mission(sc, seed=1, max_time_s=60.0, record_path=log)
    assert res.reached_goal and not res.collided, res.summary()
    x, y, psi = res.end_pose
    g = sc.world.goal
    assert math.hypot(x - g.x_m, y - g.y_m) <= g.radius_m + 0.05
    assert abs(wrap_pi(psi - g.heading_rad)) <= math.radians(TOL_DEG + 3.0), math.degrees(psi)
    assert any(code.endswith(("[d]", "[f]")) for code in res.plan_codes), res.plan_codes
    assert not res.log_error and res.log_files
    with LogFile(Path(res.log_files[0])) as lf:
        r = replay(lf)
    assert r["replayed"] >= 1 and r["all_same_plan"], [row.get("why") for row in r["list"]]
    assert np.isfinite(psi)
