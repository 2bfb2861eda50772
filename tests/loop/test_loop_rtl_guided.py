"""GUIDED and RTL fly, as in ArduPilot Rover (autopilot.gcs_commands): GUIDED flies the fly-to goal; RTL flies
home (where the vessel was armed) and holds there; AUTO afterwards flies on to what RTL interrupted, a goal or
the mission.  Before, both modes were accepted and reported, and the vessel only held station in them."""

from __future__ import annotations

import math
from pathlib import Path

from autopilot.messages import (
    ArmCommand,
    GcsCommand,
    GoalCommand,
    MissionCommand,
    MissionItem,
    Refusal,
    RefusalKind,
    SetHomeCommand,
    SetModeCommand,
)
from autopilot.messages import VehicleMode as M
from hil_sim.lockstep import ARM_S, GOAL_S, Mission, MissionResult, run_mission
from logs_tools.logfile import LogFile
from logs_tools.summary import summarise
from logs_tools.summary_text import format_summary

GOAL = (4.5, 0.0)           # two-islands' goal; its start (home) is the origin


def _fly(script: list[tuple[float, GcsCommand]], max_time_s: float, stop_at_goal: bool = True,
         got: dict[str, Mission] | None = None, record_path: Path | None = None) -> MissionResult:
    def keep(m: Mission) -> None:
        m.gcs.keep_telemetry = 10**6
        if got is not None:
            got["m"] = m

    return run_mission("two-islands", seed=1, script=[(ARM_S, ArmCommand(0, True)), *script], max_time_s=max_time_s,
                       stop_at_goal=stop_at_goal, injections=[(0.0, keep)], record_path=record_path)


def test_rtl_flies_home_and_holds_there() -> None:
    got: dict[str, Mission] = {}
    res = _fly([(GOAL_S, GoalCommand(0, *GOAL)), (GOAL_S, SetModeCommand(0, M.AUTO)), (12.0, SetModeCommand(0, M.RTL))],
               70.0, stop_at_goal=False, got=got)
    assert not res.collided
    tel = got["m"].gcs.telemetry
    before = [t for t in tel if t.t_ns < ARM_S * 1e9]
    assert before and (before[-1].home_x_m, before[-1].home_y_m) == (0.0, 0.0)    # the start-up world's start
    hx, hy = tel[-1].home_x_m, tel[-1].home_y_m             # the estimate when it armed (HOME_POSITION's source)
    assert math.hypot(hx, hy) < 0.05 and (hx, hy) != (0.0, 0.0)
    assert "AUTO->RTL: ground station" in res.modes
    assert res.modes[-1] == "RTL->HOLD: RTL complete: home reached", res.modes
    x, y, _ = res.end_pose
    assert math.hypot(x, y) <= 0.2 + 0.1          # home: where it armed (the start), the goal circle's radius
    assert not res.reached_goal


def test_auto_after_rtl_flies_on_to_the_interrupted_goal() -> None:
    res = _fly([(GOAL_S, GoalCommand(0, *GOAL)), (GOAL_S, SetModeCommand(0, M.AUTO)), (12.0, SetModeCommand(0, M.RTL)),
                (20.0, SetModeCommand(0, M.AUTO))], 150.0)
    assert res.reached_goal and not res.collided
    assert [m.split(":")[0] for m in res.modes] == ["HOLD->HOLD", "HOLD->AUTO", "AUTO->RTL", "RTL->AUTO", "AUTO->HOLD"]
    assert res.modes[-1] == "AUTO->HOLD: plan complete: goal reached"


def test_auto_after_rtl_resumes_the_mission_at_its_current_item() -> None:
    items = (MissionItem(0, 1.9, 1.0, 0.2), MissionItem(1, *GOAL, 0.2))
    res = _fly([(GOAL_S, MissionCommand(0, items)), (GOAL_S, SetModeCommand(0, M.AUTO)), (8.0, SetModeCommand(0, M.RTL)),
                (16.0, SetModeCommand(0, M.AUTO))], 150.0)
    assert res.reached_goal and not res.collided
    assert res.modes[-1] == "AUTO->HOLD: mission complete: goal reached (item 1)"


def test_guided_flies_the_fly_to_goal() -> None:
    res = _fly([(GOAL_S, GoalCommand(0, *GOAL)), (GOAL_S, SetModeCommand(0, M.GUIDED))], 120.0)
    assert res.reached_goal and not res.collided
    assert "HOLD->GUIDED: ground station" in res.modes
    assert res.modes[-1] == "GUIDED->HOLD: plan complete: goal reached"


def test_a_fly_to_during_rtl_switches_to_guided_and_flies_there() -> None:
    res = _fly([(GOAL_S, GoalCommand(0, 1.0, 0.0)), (GOAL_S, SetModeCommand(0, M.AUTO)), (6.0, SetModeCommand(0, M.RTL)),
                (7.0, GoalCommand(0, *GOAL))], 150.0)
    assert res.reached_goal and not res.collided
    assert "RTL->GUIDED: ground station: fly-to during RTL" in res.modes
    assert res.modes[-1] == "GUIDED->HOLD: plan complete: goal reached"


def test_set_home_moves_rtls_goal() -> None:
    """DO_SET_HOME to a position (here 1 m north of the start), then RTL: the vessel holds there.  "Here"
    (`current`) takes the estimate of the cycle before: telemetry reports it as home from then on."""
    got: dict[str, Mission] = {}
    res = _fly([(GOAL_S, GoalCommand(0, *GOAL)), (GOAL_S, SetModeCommand(0, M.AUTO)), (5.0, SetHomeCommand(0, 1.0, 0.0)),
                (12.0, SetModeCommand(0, M.RTL))], 70.0, stop_at_goal=False, got=got)
    assert not res.collided and res.modes[-1] == "RTL->HOLD: RTL complete: home reached", res.modes
    x, y, _ = res.end_pose
    assert math.hypot(x - 1.0, y) <= 0.2 + 0.1
    assert (got["m"].gcs.telemetry[-1].home_x_m, got["m"].gcs.telemetry[-1].home_y_m) == (1.0, 0.0)
    got = {}
    _fly([(GOAL_S, GoalCommand(0, *GOAL)), (GOAL_S, SetModeCommand(0, M.AUTO)), (9.0, SetHomeCommand(0, current=True))],
         10.0, stop_at_goal=False, got=got)
    tel = got["m"].gcs.telemetry
    at = next(t for t in tel if t.t_ns >= 9.0e9)
    assert math.hypot(tel[-1].home_x_m - at.x_m, tel[-1].home_y_m - at.y_m) < 0.02 and tel[-1].home_x_m > 0.2


def test_a_guided_only_go_to_is_refused_outside_guided_and_flown_in_it(tmp_path: Path) -> None:
    """MAVLink's guided-mode go-to (MISSION_ITEM current = 2, MAVProxy's `guided`) is taken in GUIDED only, as in
    ArduPilot Rover: in HOLD it is refused (the link answers MISSION_ACK ERROR) and changes nothing; in GUIDED it is
    the fly-to goal.  (Ordered within a cycle: the mode request before it counts.)  The refusal is one sentence, also
    in the log summary (it read "guided go-to refused in HOLD: in HOLD, not GUIDED")."""
    got: dict[str, Mission] = {}
    early, late = (3.0, -1.0), (1.9, 1.0)     # (neither is the start-up goal, GOAL)
    res = _fly([(1.0, GoalCommand(0, *early, guided_only=True)),      # disarmed, HOLD
                (GOAL_S, GoalCommand(0, *early, guided_only=True)),   # armed, HOLD
                (GOAL_S + 1.0, SetModeCommand(0, M.GUIDED)), (GOAL_S + 1.0, GoalCommand(0, *late, guided_only=True))],
               120.0, got=got, record_path=tmp_path / "m.mcap")
    why = [w for _c, w in got["m"].gcs.refusals]
    assert why == [Refusal(RefusalKind.GUIDED_ONLY, "guided go-to refused: needs GUIDED mode")] * 2, why
    refusals = got["m"].autopilot.modes.refusals          # recorded as mode refusals (/riskpilot/mode_refusal)
    assert [(r.requested, r.refused_because, r.source) for r in refusals] == [
        ("guided go-to", "needs GUIDED mode", "gcs")] * 2
    with LogFile(tmp_path / "m.mcap") as log:
        text = format_summary(summarise(log))
    lines = [ln.strip() for ln in text.splitlines() if "guided go-to refused" in ln]
    assert len(lines) == 2 and all(ln.endswith("s  guided go-to refused in HOLD: needs GUIDED mode") for ln in lines), \
        lines
    assert res.reached_goal and not res.collided
    assert res.modes[-1] == "GUIDED->HOLD: plan complete: goal reached", res.modes
    x, y, _ = res.end_pose
    assert math.hypot(x - late[0], y - late[1]) <= 0.2 + 0.1
    goal = got["m"].autopilot.manager.world.goal
    assert (goal.x_m, goal.y_m) == late


def test_a_goal_that_enters_guided_switches_to_guided_and_is_flown() -> None:
    """MAVLink's DO_REPOSITION with MAV_DO_REPOSITION_FLAGS_CHANGE_MODE (MAVProxy's `guided`) switches to GUIDED and
    flies the goal, as Rover's handle_command_int_do_reposition: in HOLD the goal was set but not flown.  When GUIDED
    cannot be entered (disarmed) it is refused with the mode's reason, and the goal is not taken."""
    got: dict[str, Mission] = {}
    early, late = (3.0, -1.0), (1.9, 1.0)
    res = _fly([(1.0, GoalCommand(0, *early, enter_guided=True, request="DO_REPOSITION")),      # disarmed
                (GOAL_S, GoalCommand(0, *late, enter_guided=True, request="DO_REPOSITION"))],  # armed, HOLD
               120.0, got=got)
    why = [w for _c, w in got["m"].gcs.refusals]
    assert why == [Refusal(RefusalKind.MODE, "GUIDED refused: GUIDED needs the vessel armed")], why
    assert [r.requested for r in got["m"].autopilot.modes.refusals] == ["GUIDED"]
    assert "HOLD->GUIDED: ground station: DO_REPOSITION" in res.modes, res.modes
    assert res.reached_goal and not res.collided
    assert res.modes[-1] == "GUIDED->HOLD: plan complete: goal reached", res.modes
    x, y, _ = res.end_pose
    assert math.hypot(x - late[0], y - late[1]) <= 0.2 + 0.1
