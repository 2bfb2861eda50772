"""Uploaded missions are flown item by item (autopilot.mission): each item's circle reached in order, its hold
time kept, MISSION_CURRENT / MISSION_ITEM_REACHED reported through Telemetry, HOLD at the end; an empty upload
clears a mission being flown, a fly-to goal replaces it.  Before, only the last item was flown and the two
telemetry fields stayed -1."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest

from autopilot.messages import (
    ArmCommand,
    GcsCommand,
    GoalCommand,
    MissionCommand,
    MissionItem,
    MissionSetCurrent,
    SetModeCommand,
    VehicleMode,
)
from autopilot.mission import Arrival, MissionSequencer
from hil_sim.lockstep import ARM_S, GOAL_S, Mission, MissionResult, run_mission
from riskpilot.cli import main

HOLD_S = 3.0
# two-islands: past the north island, on along its side, then the scenario's goal
ITEMS = (MissionItem(0, 1.9, 1.0, 0.0, HOLD_S), MissionItem(1, 3.4, 1.0), MissionItem(2, 4.5, 0.0))


def test_the_sequencer_steps_through_the_items_and_holds() -> None:
    s = MissionSequencer()
    assert not s.active and s.current_seq == -1 and s.reached_seq == -1
    assert s.arrived(0) is Arrival.NO_MISSION                       # a plain goal: nothing to sequence
    assert s.load(ITEMS) == ITEMS[0] and s.current_seq == 0
    assert s.arrived(10**9) is Arrival.HOLDING and s.reached_seq == 0 and s.current_seq == 0
    assert s.tick(10**9 + round(HOLD_S * 1e9) - 1) is None and s.current_seq == 0
    assert s.tick(10**9 + round(HOLD_S * 1e9)) == ITEMS[1] and s.current_seq == 1 and not s.holding
    assert s.arrived(5 * 10**9) is Arrival.NEXT and s.reached_seq == 1 and s.current == ITEMS[2]
    assert s.arrived(6 * 10**9) is Arrival.COMPLETE and s.reached_seq == 2 and s.current_seq == -1 and not s.active
    assert s.arrived(7 * 10**9) is Arrival.NO_MISSION
    # a new upload starts again from its first item; an empty one clears; a fly-to drops the mission
    assert s.load(ITEMS[1:]) == ITEMS[1] and s.reached_seq == -1
    s.drop()
    assert not s.active and s.current_seq == -1
    assert s.load(()) is None and not s.active
    # "go to waypoint N": by the item's seq, also during a hold and after the end; an unknown one changes nothing
    s.load(ITEMS)
    assert s.arrived(0) is Arrival.HOLDING and s.set_current(2) == ITEMS[2] and not s.holding and s.reached_seq == 0
    assert s.set_current(5) is None and s.current == ITEMS[2]
    assert s.arrived(0) is Arrival.COMPLETE and s.set_current(0) == ITEMS[0] and s.active


def _fly(script: list[tuple[float, GcsCommand]], seed: int = 1, log: Path | None = None) -> tuple[MissionResult, Mission]:
    got: dict[str, Mission] = {}

    def keep(m: Mission) -> None:
        m.gcs.keep_telemetry = 10**6
        got["m"] = m

    res = run_mission("two-islands", seed=seed, script=script, injections=[(0.0, keep)], max_time_s=150.0,
                      record_path=log)
    return res, got["m"]


def _logged_events(log: Path, capsys: pytest.CaptureFixture[str]) -> list[dict[str, Any]]:
    """The mission's steps as `riskpilot log summary --json` reads them back from the MCAP file."""
    capsys.readouterr()
    assert main(["log", "summary", str(log), "--json"]) == 0
    events: list[dict[str, Any]] = json.loads(capsys.readouterr().out)["mission"]["mission_events"]
    return events


def _start(*extra: tuple[float, GcsCommand]) -> list[tuple[float, GcsCommand]]:
    return [(ARM_S, ArmCommand(0, True)), (GOAL_S, MissionCommand(0, ITEMS)),
            (GOAL_S, SetModeCommand(0, VehicleMode.AUTO)), *extra]


@pytest.mark.parametrize("seed", [1, 3])
def test_a_three_item_mission_is_flown_in_order_with_its_hold(seed: int, tmp_path: Path,
                                                             capsys: pytest.CaptureFixture[str]) -> None:
    res, m = _fly(_start(), seed, tmp_path / "m.mcap")
    assert res.reached_goal and not res.collided
    assert res.modes[-1] == "AUTO->HOLD: mission complete: goal reached (item 2)"
    tel = m.gcs.telemetry
    # each change of the reported (current, reached) pair, in order
    steps = [(t.mission_seq, t.reached_seq) for k, t in enumerate(tel)
             if k == 0 or (t.mission_seq, t.reached_seq) != (tel[k - 1].mission_seq, tel[k - 1].reached_seq)]
    assert steps[:5] == [(-1, -1), (0, -1), (0, 0), (1, 0), (2, 1)] and steps[5:] in ([], [(-1, 2)])
    first = {}
    for t in tel:
        first.setdefault(t.reached_seq, t)
    for item in ITEMS:         # reported on arrival, inside the item's circle (the start-up goal's 0.2 m)
        # the run stops at the goal, which can come before the next telemetry report: the end pose then
        last_unreported = item is ITEMS[-1] and item.seq not in first
        xy = res.end_pose[:2] if last_unreported else (first[item.seq].x_m, first[item.seq].y_m)
        assert math.hypot(xy[0] - item.x_m, xy[1] - item.y_m) <= 0.2 + 0.03
    # held at item 0 for its hold time (to the telemetry period) before item 1 became current
    t_reached = first[0].t_ns
    t_next = next(t.t_ns for t in tel if t.mission_seq == 1)
    assert HOLD_S <= (t_next - t_reached) * 1e-9 <= HOLD_S + 0.3
    held = [t for t in tel if t_reached <= t.t_ns < t_next]
    assert max(math.hypot(t.x_m - ITEMS[0].x_m, t.y_m - ITEMS[0].y_m) for t in held) <= 0.35
    assert all(t.mode is VehicleMode.AUTO for t in held)
    # the log has every step, with the loop's times (the telemetry reports them at its next cycle)
    ev = _logged_events(tmp_path / "m.mcap", capsys)
    assert [(e["event"], e["seq"]) for e in ev] == [("loaded", -1), ("current", 0), ("reached", 0), ("current", 1),
                                                    ("reached", 1), ("current", 2), ("reached", 2), ("complete", 2)]
    assert ev[0]["items"] == 3 and ev[1]["hold_s"] == HOLD_S and ev[1]["radius_m"] == 0.2
    assert (ev[1]["x_m"], ev[1]["y_m"]) == (1.9, 1.0) and (ev[6]["x_m"], ev[6]["y_m"]) == (4.5, 0.0)
    assert ev[3]["t_s"] - ev[2]["t_s"] == pytest.approx(HOLD_S, abs=0.06)        # the hold, to a control cycle
    assert ev[5]["t_s"] == ev[4]["t_s"]                                          # no hold at item 1
    assert main(["log", "summary", str(tmp_path / "m.mcap")]) == 0
    text = capsys.readouterr().out
    assert "item 0 (1.9, 1) r 0.2 m, hold 3 s: flying to it" in text and "mission complete (last item 2)" in text


def test_an_empty_upload_stops_the_mission_being_flown(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    res, m = _fly(_start((8.0, MissionCommand(0, ()))), log=tmp_path / "m.mcap")
    assert not res.reached_goal and not res.collided
    assert "AUTO->HOLD: mission cleared" in res.modes
    assert m.gcs.telemetry[-1].mission_seq == -1 and m.gcs.telemetry[-1].mode is VehicleMode.HOLD
    assert not m.autopilot.manager.goal_set
    ev = _logged_events(tmp_path / "m.mcap", capsys)
    assert [e["event"] for e in ev] == ["loaded", "current", "cleared"] and ev[2]["t_s"] == pytest.approx(8.0, abs=0.06)
    # each port's counters are in the log (/riskpilot/link/*, the last message of each is the whole run's)
    capsys.readouterr()
    assert main(["log", "summary", str(tmp_path / "m.mcap"), "--json"]) == 0
    links = json.loads(capsys.readouterr().out)["links"]["topics"]
    assert links["/riskpilot/link/gcs"]["rx"] == 4                             # arm, mission, AUTO, empty mission
    assert links["/riskpilot/link/gcs"]["tx"] == len(m.gcs.telemetry)
    assert links["/riskpilot/link/thruster"]["tx"] == m.autopilot.cycle       # one setpoint per control cycle
    assert links["/riskpilot/link/state"]["rx"] > m.autopilot.cycle           # GNSS, heading and gyro readings
    assert all(v["rejected_total"] == 0 and v["bus_errors"] == 0 for v in links.values())


def test_a_fly_to_goal_replaces_the_mission(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    res, m = _fly(_start((8.0, GoalCommand(0, 4.5, 0.0))), log=tmp_path / "m.mcap")
    assert res.reached_goal and not res.collided
    assert res.modes[-1] == "AUTO->HOLD: plan complete: goal reached"
    after = [t for t in m.gcs.telemetry if t.t_ns >= 8.1e9]
    assert after and all(t.mission_seq == -1 and t.reached_seq == -1 for t in after)
    assert [e["event"] for e in _logged_events(tmp_path / "m.mcap", capsys)] == ["loaded", "current", "replaced"]


def test_go_to_item_skips_ahead() -> None:
    """MissionSetCurrent (MAV_CMD_DO_SET_MISSION_CURRENT) at 8 s, on the way to item 0: on to item 2 at once;
    items 0 and 1 are never reported reached."""
    res, m = _fly(_start((8.0, MissionSetCurrent(0, 2))))
    assert res.reached_goal and not res.collided
    assert res.modes[-1] == "AUTO->HOLD: mission complete: goal reached (item 2)"
    tel = m.gcs.telemetry
    # (the run stops at the goal: the telemetry cycle after the end may or may not come first)
    assert list(dict.fromkeys(t.mission_seq for t in tel)) in ([-1, 0, 2], [-1, 0, 2, -1])
    assert next(t.t_ns for t in tel if t.mission_seq == 2) <= 8.3e9        # at the next telemetry cycle
    assert set(t.reached_seq for t in tel) <= {-1, 2}



def test_an_item_behind_the_vessel_is_reached_without_drifting_off_reverse_trims() -> None:
    """After the hold at item 0 the planner backs up towards item 1 (back across the islands) with the reverse
    trims; with their position feedback ([lqr] position_feedback 'abcghi') the mission takes 67 s on seed 1.
    With the paper's velocity-only reverse trims ('abc') the vessel drifted off them and replanned: 171 s."""
    items = (ITEMS[0], MissionItem(1, 3.4, -1.0), ITEMS[2])
    script = [(ARM_S, ArmCommand(0, True)), (GOAL_S, MissionCommand(0, items)),
              (GOAL_S, SetModeCommand(0, VehicleMode.AUTO))]
    res = run_mission("two-islands", seed=1, script=script, max_time_s=200.0)
    assert res.reached_goal and not res.collided
    assert any(ch in code for code in res.plan_codes for ch in "ghi")       # it did back up
    assert res.time_s < 90.0, (res.time_s, res.plan_codes)
