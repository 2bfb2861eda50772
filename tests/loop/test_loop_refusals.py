"""What the loop does with requests it cannot carry out, and after a goal the planner cannot reach (found by a
ground-station probe of the running service): a planner failure used to latch planner_failed until a plan
succeeded, which no longer happened (plans are asked for only while flying, and that failsafe's HOLD stopped
the flying), so every later mode request and arming was refused until a restart; arming in HOLD drove the
vessel back to the hold point latched when it was disarmed; AUTO with nothing to fly was entered."""

from __future__ import annotations

import math

from autopilot.messages import ArmCommand, GcsCommand, GoalCommand, Refusal, RefusalKind, SetModeCommand
from autopilot.messages import VehicleMode as M
from hil_sim.lockstep import ARM_S, GOAL_S, Mission, MissionResult, run_mission

UNREACHABLE = (40.0, 0.0)       # outside two-islands' bounds: invalid_goal
GOAL = (4.5, 0.0)


def _fly(script: list[tuple[float, GcsCommand]], max_time_s: float, got: dict[str, Mission],
         stop_at_goal: bool = True) -> MissionResult:
    def keep(m: Mission) -> None:
        m.gcs.keep_telemetry = 10**6
        got["m"] = m

    return run_mission("two-islands", seed=1, script=[(ARM_S, ArmCommand(0, True)), *script], max_time_s=max_time_s,
                       stop_at_goal=stop_at_goal, injections=[(0.0, keep)])


def test_after_an_unreachable_goal_a_new_goal_and_mode_request_fly_again() -> None:
    got: dict[str, Mission] = {}
    res = _fly([(GOAL_S, GoalCommand(0, *UNREACHABLE)), (GOAL_S, SetModeCommand(0, M.GUIDED)),
                (8.0, GoalCommand(0, *GOAL)), (8.0, SetModeCommand(0, M.GUIDED))], 90.0, got)
    assert "planner_failed" in res.failsafes
    assert any(m.startswith("GUIDED->HOLD: failsafe: planner_failed") for m in res.modes), res.modes
    assert res.reached_goal and not res.collided, res.modes
    assert got["m"].gcs.refusals == []


def test_a_planner_failure_does_not_block_the_next_arming() -> None:
    got: dict[str, Mission] = {}
    res = _fly([(GOAL_S, GoalCommand(0, *UNREACHABLE)), (GOAL_S, SetModeCommand(0, M.GUIDED)),
                (8.0, ArmCommand(0, False)), (9.0, ArmCommand(0, True)), (9.5, GoalCommand(0, *GOAL)),
                (9.5, SetModeCommand(0, M.AUTO))], 90.0, got)
    assert got["m"].gcs.refusals == [], got["m"].gcs.refusals
    assert res.reached_goal and not res.collided, res.modes


def test_refused_requests_are_answered_with_their_reason_and_recorded() -> None:
    got: dict[str, Mission] = {}
    res = _fly([(1.0, SetModeCommand(0, M.GUIDED)),          # disarmed
                (GOAL_S, SetModeCommand(0, M.AUTO)),          # armed, but nothing to fly
                (GOAL_S, SetModeCommand(0, M.MANUAL))], 6.0, got, stop_at_goal=False)
    assert {w.kind for _c, w in got["m"].gcs.refusals} == {RefusalKind.MODE}
    why = [w.text for _c, w in got["m"].gcs.refusals]
    assert why == ["GUIDED refused: GUIDED needs the vessel armed",
                   "AUTO refused: no mission item or goal to fly (upload a mission or send a fly-to first)",
                   "MANUAL refused: MANUAL is not supported (no manual control link)"], why
    assert [m.split(":")[0] for m in res.modes] == ["HOLD->HOLD"]          # only the arming
    refusals = got["m"].autopilot.modes.refusals
    assert [r.requested for r in refusals] == ["GUIDED", "AUTO", "MANUAL"]


def test_arming_holds_where_the_vessel_is_not_where_it_was_disarmed() -> None:
    got: dict[str, Mission] = {}
    _fly([(GOAL_S, GoalCommand(0, *GOAL)), (GOAL_S, SetModeCommand(0, M.GUIDED)), (8.0, ArmCommand(0, False)),
          (20.0, ArmCommand(0, True))], 21.0, got, stop_at_goal=False)
    ex = got["m"].autopilot.executor
    hold = ex.hold_point
    last = got["m"].autopilot.last
    assert hold is not None and last is not None
    # latched at the estimate when it armed again (it coasted on for 12 s, disarmed, from where it stopped)
    assert math.hypot(float(hold[0]) - last.state.x_m, float(hold[1]) - last.state.y_m) < 0.05


def test_auto_after_an_rtl_that_interrupted_nothing_is_refused() -> None:
    """RTL sets home as the goal, so 'a goal is set' let AUTO in after an RTL that had interrupted nothing; AUTO
    then had nothing to fly."""
    got: dict[str, Mission] = {}
    res = _fly([(GOAL_S, SetModeCommand(0, M.RTL)), (12.0, SetModeCommand(0, M.AUTO))], 14.0, got,
               stop_at_goal=False)
    assert "HOLD->RTL: ground station" in res.modes and not any(m.startswith("RTL->AUTO") for m in res.modes), \
        res.modes
    assert [w for _c, w in got["m"].gcs.refusals] == [Refusal(
        RefusalKind.MODE, "AUTO refused: no mission item or goal to fly (upload a mission or send a fly-to first)")]


def test_arming_needs_a_position_and_names_the_active_failsafes() -> None:
    """Arming before the first GNSS fix (it arrives at 0.1 s) is refused by `position_fresh`: the boat waiting
    for its first fix is not in a failsafe, but it must not fly on an estimate that has no position.  While a
    failsafe is active the refusal names it (it said only 'no_failsafe')."""
    got: dict[str, Mission] = {}

    def cut_thruster(m: Mission) -> None:
        m.sim.set_faults(thruster_failed=True)

    run_mission("two-islands", seed=1, script=[(0.05, ArmCommand(0, True)), (4.0, ArmCommand(0, True))],
                max_time_s=5.0, stop_at_goal=False,
                injections=[(0.0, lambda m: got.setdefault("m", m)), (2.0, cut_thruster)])
    assert {w.kind for _c, w in got["m"].gcs.refusals} == {RefusalKind.ARMING}
    why = [w.text for _c, w in got["m"].gcs.refusals]
    assert len(why) == 2, why
    assert why[0] == "ARM refused: pre-arm checks failed: position_fresh", why
    assert "no_failsafe (thruster_fault)" in why[1], why
    assert not got["m"].autopilot.modes.armed
