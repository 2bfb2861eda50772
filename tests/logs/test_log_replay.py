"""`log replay`: the planner, re-run on the logged start of each request, makes the logged decision; a log
whose decision was not the planner's is reported with the reason."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import synth

from autopilot.clock import SimClock
from autopilot.records import PlanEventKind, PlanReason
from autopilot.replan_manager import plan_event
from logs_tools.cli import main
from logs_tools.logfile import LogFile
from logs_tools.replay import format_replay, replay
from planner.search import Status


def test_replay_of_the_mission_makes_the_same_decisions(mission: synth.Truth) -> None:
    with LogFile(mission.path) as log:
        r = replay(log)
    assert (r["requests"], r["replayed"], r["same"], r["all_same"]) == (2, 2, 2, True)
    assert [row["replayed"]["code"] for row in r["list"]] == mission.codes
    assert any("vessel config from the log" in n for n in r["notes"])
    assert "same      #1" in format_replay(r)


def _doctored(path: Path) -> None:
    """A log whose first result is the planner's with a different cost, whose second claims a timeout."""
    world = synth.small_world()
    clock = SimClock(synth.T0_NS)
    rec = synth._recorder(path, clock, world)
    rec.start()
    req, res = synth._request(1, PlanReason.NEW_GOAL, world, world.start, 0)
    t = synth.T0_NS
    rec.write("/riskpilot/plan", plan_event(t, req, PlanEventKind.RESULT, replace(res, cost_s=res.cost_s + 1.0)), t)
    req2 = replace(req, request_id=2)
    timeout = replace(res, status=Status.TIMEOUT, plan=None, cost_s=float("inf"))
    rec.write("/riskpilot/plan", plan_event(t + 1, req2, PlanEventKind.RESULT, timeout, 2.1), t + 1)
    rec.close()


def test_replay_explains_differences(tmp_path: Path, capsys) -> None:
    path = tmp_path / "doctored.mcap"
    _doctored(path)
    with LogFile(path) as log:
        r = replay(log)
    assert (r["replayed"], r["same"], r["all_same"]) == (2, 0, False)
    first, second = r["list"]
    assert "same maneuvers, different cost" in first["why"][0] and first["same_plan"]
    assert "hit its deadline" in second["why"][0] and second["replayed"]["status"] == "exact"
    assert main(["replay", str(path), "--strict"]) == 1
    assert "DIFFERS" in capsys.readouterr().out
