"""A goal's heading and the onboard loop: the loop flies position goals only (ReplanManager.position_goal drops an
arrival heading; a ground station's yaw is not passed on), a lockstep mission to a scenario goal with heading_deg
flies its circle and replays the same, `sim lockstep` refuses such a goal in one sentence, and the recorded world
carries a heading when a world has one, so that older logs still load."""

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
from planner.world import Goal, Pose, World

ROOT = Path(__file__).resolve().parents[2]
TWO_ISLANDS = (ROOT / "autopilot" / "data" / "scenarios" / "two-islands.toml").read_text(encoding="utf-8")
HEADING_DEG, TOL_DEG = 315.0, 2.0


class _Idle:
    busy = False

    def submit(self, request: object) -> None: ...


def test_the_loop_flies_position_goals_only() -> None:
    world = World("w", Pose(0, 0, 0), Goal(1.0, 1.0, 0.3, 0.7, math.radians(4.0)), ())
    mgr = ReplanManager(world, _Idle(), ReplanSettings())    # type: ignore[arg-type]
    assert mgr.world.goal == Goal(1.0, 1.0, 0.3) and not mgr.world.goal.has_heading
    mgr.set_goal(2.0, 3.0)
    assert mgr.world.goal == Goal(2.0, 3.0, 0.3)
    mgr.set_goal(4.0, 5.0, 0.5)                 # a mission item's acceptance radius
    assert mgr.world.goal == Goal(4.0, 5.0, 0.5)


def test_the_recorded_world_carries_the_goal_heading_and_older_logs_load() -> None:
    plain = World("w", Pose(0, 0, 0), Goal(1.0, 1.0, 0.3), ())
    d = world_dict(plain)
    assert set(d["goal"]) == {"x_m", "y_m", "radius_m"}        # as before goal headings
    assert world_from_dict(d, "log").goal == plain.goal
    headed = World("w", Pose(0, 0, 0), Goal(1.0, 1.0, 0.3, -0.5, 0.05), ())
    assert "NaN" not in world_metadata(plain)["world_json"]
    assert world_from_dict(world_dict(headed), "log").goal == headed.goal


def _heading_scenario(tmp_path: Path) -> Path:
    text = TWO_ISLANDS.replace("radius_m = 0.2", f"radius_m = 0.2\nheading_deg = {HEADING_DEG}\n"
                                                  f"heading_tol_deg = {TOL_DEG}")
    assert text != TWO_ISLANDS
    path = tmp_path / "two-islands-heading.toml"
    path.write_text(text, encoding="utf-8")
    return path


def test_a_lockstep_mission_to_a_goal_with_a_heading_flies_its_circle(tmp_path: Path) -> None:
    sc = load_scenario(_heading_scenario(tmp_path))
    assert sc.world.goal.heading_rad == math.radians(HEADING_DEG)
    log = tmp_path / "heading.mcap"
    res = run_mission(sc, seed=1, max_time_s=60.0, record_path=log)
    assert res.reached_goal and not res.collided, res.summary()
    x, y, psi = res.end_pose
    g = sc.world.goal
    assert math.hypot(x - g.x_m, y - g.y_m) <= g.radius_m + 0.05 and np.isfinite(psi)
    assert not any("[" in code for code in res.plan_codes), res.plan_codes      # no arrival alignment
    with LogFile(Path(res.log_files[0])) as lf:
        assert not lf.world()[0].goal.has_heading          # the world the loop flew
        r = replay(lf)
    assert r["replayed"] >= 1 and r["all_same_plan"], [row.get("why") for row in r["list"]]


def test_sim_lockstep_refuses_a_goal_with_a_heading_in_one_sentence(tmp_path: Path, capsys) -> None:
    from riskpilot.cli import main

    for args in ([str(_heading_scenario(tmp_path))], ["two-islands", "--goal", "4.5,0,0.2,90"]):
        assert main(["sim", "lockstep", *args]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "flies position goals only" in err[0], err
