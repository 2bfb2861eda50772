"""`log replay`: the planner, re-run on the logged start of each request, makes the logged decision; a log
whose decision was not the planner's is reported with the reason."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import synth

from autopilot.clock import SimClock
from autopilot.records import PlanEventKind, PlanReason
from autopilot.replan_manager import plan_event
from logs_tools.cli import main
from logs_tools.logfile import LogFile
from logs_tools.replay import format_replay, replay
from logs_tools.summary import summarise
from planner.search import Status
from planner.world import Goal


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


def _goal_changed(path: Path, record_goal: bool) -> None:
    """A log recorded with the start-up world whose second request was planned to a goal moved in flight;
    `record_goal` False: the request's goal fields blanked, as in logs from before they were recorded."""
    world = synth.small_world()
    moved = replace(world, goal=Goal(1.0, 1.5, 0.3))
    clock = SimClock(synth.T0_NS)
    rec = synth._recorder(path, clock, world)
    rec.start()
    t = synth.T0_NS
    for rid, w in ((1, world), (2, moved)):
        req, res = synth._request(rid, PlanReason.NEW_GOAL, w, w.start, 0)
        for kind, result in ((PlanEventKind.REQUESTED, None), (PlanEventKind.RESULT, res)):
            ev = plan_event(t, req, kind, result, 0.1)
            if not record_goal:
                ev = replace(ev, goal_x_m=math.nan, goal_y_m=math.nan, goal_radius_m=math.nan)
            rec.write("/riskpilot/plan", ev, t)
            t += 1
    rec.close()


def test_replay_plans_to_the_goal_each_request_was_given(tmp_path: Path) -> None:
    """A goal changed in flight is in the request's record (goal_x_m, goal_y_m, goal_radius_m): the replay
    plans to it and makes the same decision; the mission summary judges arrival against it."""
    path = tmp_path / "moved.mcap"
    _goal_changed(path, record_goal=True)
    with LogFile(path) as log:
        r = replay(log)
        summary = summarise(log)
    assert (r["replayed"], r["same"], r["all_same"]) == (2, 2, True)
    assert r["list"][0]["replayed"]["code"] != r["list"][1]["replayed"]["code"]
    assert summary["mission"]["goal"]["x_m"] == 1.0 and summary["mission"]["goal"]["y_m"] == 1.5
    # without the goal in the record (older logs) the replay has only the start-up world's goal: it differs
    old = tmp_path / "old.mcap"
    _goal_changed(old, record_goal=False)
    with LogFile(old) as log:
        r = replay(log)
        summary = summarise(log)
    assert (r["replayed"], r["same"]) == (2, 1) and not r["list"][1]["same"]
    assert summary["mission"]["goal"]["x_m"] == 2.5


def test_a_plan_the_fallback_found_onboard_is_explained(tmp_path: Path) -> None:
    """The logged result says the fallback search (heuristic weight 3) found its plan; the replay, without the
    onboard deadline, plans with the first search: the difference is put down to that."""
    world = synth.small_world()
    path = tmp_path / "fallback.mcap"
    rec = synth._recorder(path, SimClock(synth.T0_NS), world)
    rec.start()
    req, res = synth._request(1, PlanReason.NEW_GOAL, world, world.start, 0)
    ev = plan_event(synth.T0_NS, req, PlanEventKind.RESULT, res, 0.1)
    assert ev.heuristic_weight == res.heuristic_weight == 1.0
    rec.write("/riskpilot/plan", replace(ev, code="b" + ev.code, heuristic_weight=3.0), synth.T0_NS)
    rec.close()
    with LogFile(path) as log:
        r = replay(log)
    (row,) = r["list"]
    assert not row["same"] and "heuristic weight 3" in row["why"][0] and "from 1" in row["why"][0]


def test_the_mission_map_draws_every_goal_an_adopted_plan_was_planned_to() -> None:
    from logs_tools.plots import LogSeries, _goals
    world = synth.small_world()
    moved = {"goal_x_m": 1.0, "goal_y_m": 1.5, "goal_radius_m": 0.3}
    same = {"goal_x_m": 2.5, "goal_y_m": 0.0, "goal_radius_m": 0.3}
    older = {}                                  # a log from before the goal was recorded
    ser = LogSeries(plans=[same, moved, older, dict(moved)], world=world)
    assert _goals(ser) == [(2.5, 0.0, 0.3), (1.0, 1.5, 0.3)]
    assert _goals(LogSeries(plans=[moved])) == [(1.0, 1.5, 0.3)]
