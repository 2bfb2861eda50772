"""ArduPilot's guided-mode go-to over real MAVLink/UDP on 127.0.0.1, from a plain pymavlink (mavutil) ground station:
MISSION_ITEM_INT (or the float MISSION_ITEM) with current = 2, outside any upload, as MAVProxy's `guided` sends it.
It was counted 'mission_unexpected' and not flown.  Now it is a GoalCommand(guided_only) for the loop, answered with
a MISSION_ACK once the loop has decided: ACCEPTED in GUIDED, ERROR otherwise (Rover's handle_guided_request); the
MAVProxy test (test_mavproxy_gcs.py) drives it from MAVProxy's own command."""

from __future__ import annotations

import math
from collections.abc import Iterator

import pytest
from _drv_common import ORIGIN, VESSEL_SPEED, wait_until
from _drv_loop import LoopDecisions, LoopStandIn, ModeDecisions
from _drv_mavutil import MavutilGcs
from _drv_vehicle import udpin_vehicle
from pymavlink.dialects.v20 import common as mavlink2

import drivers.mavlink_guided as guided_mod
from autopilot.messages import GoalCommand, SetModeCommand, VehicleMode
from drivers.mavlink_vehicle import MavlinkVehicleLink


@pytest.fixture
def rig(monkeypatch: pytest.MonkeyPatch) -> Iterator[tuple[MavlinkVehicleLink, MavutilGcs, LoopStandIn]]:
    monkeypatch.setenv("MAVLINK20", "1")
    vehicle, port = udpin_vehicle()
    loop = None
    try:
        gcs = MavutilGcs(port, 255)
        try:
            loop = LoopStandIn(vehicle, ModeDecisions())
            yield vehicle, gcs, loop
        finally:
            gcs.close()
    finally:
        if loop is not None:
            loop.stop()
        vehicle.close()


def _go_to(gcs: MavutilGcs, north_m: float, east_m: float) -> None:
    lat, lon = ORIGIN.to_e7(north_m, east_m)
    gcs.mav.mission_item_int_send(1, 0, 0, mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink2.MAV_CMD_NAV_WAYPOINT,
                                  2, 0, 0, 0, 0, 0, lat, lon, 0, mavlink2.MAV_MISSION_TYPE_MISSION)


def test_a_guided_go_to_is_refused_outside_guided_and_taken_in_it(rig) -> None:
    vehicle, gcs, loop = rig
    _go_to(gcs, 12.0, -3.0)                                 # in HOLD
    ack = gcs.wait("MISSION_ACK", 2.0)
    assert ack is not None and ack.type == mavlink2.MAV_MISSION_ERROR
    text = gcs.wait("STATUSTEXT", 1.0, mine=False, pred=lambda m: "go-to" in m.text)
    assert text is not None and text.text == "guided go-to refused: needs GUIDED mode"
    gcs.mav.command_long_send(1, 1, mavlink2.MAV_CMD_DO_SET_MODE, 0, mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                              VehicleMode.GUIDED, 0, 0, 0, 0, 0)
    ack = gcs.wait("COMMAND_ACK", 2.0)
    assert ack is not None and ack.result == mavlink2.MAV_RESULT_ACCEPTED
    _go_to(gcs, 12.0, -3.0)
    ack = gcs.wait("MISSION_ACK", 2.0)
    assert ack is not None and ack.type == mavlink2.MAV_MISSION_ACCEPTED
    gcs.mav.mission_item_send(1, 1, 0, mavlink2.MAV_FRAME_LOCAL_NED, mavlink2.MAV_CMD_NAV_WAYPOINT, 2, 0,
                              0, 0, 0, 0, 4.0, 1.5, 0, mavlink2.MAV_MISSION_TYPE_MISSION)     # float, local metres
    ack = gcs.wait("MISSION_ACK", 2.0)
    assert ack is not None and ack.type == mavlink2.MAV_MISSION_ACCEPTED
    cmds = loop.take()
    goals = [c for c in cmds if isinstance(c, GoalCommand)]
    assert [type(c) for c in cmds] == [GoalCommand, SetModeCommand, GoalCommand, GoalCommand]
    assert all(g.guided_only for g in goals)
    assert [(round(g.x_m, 2), round(g.y_m, 2)) for g in goals] == [(12.0, -3.0), (12.0, -3.0), (4.0, 1.5)]
    assert vehicle.stats().rejected.get("mission_unexpected", 0) == 0 and vehicle.mission.uploads == 0


@pytest.fixture
def loop_rig(monkeypatch: pytest.MonkeyPatch) -> Iterator[tuple[MavlinkVehicleLink, MavutilGcs, LoopDecisions]]:
    """The vehicle link over UDP, its commands decided by the loop's own GcsCommands and ModeManager."""
    monkeypatch.setenv("MAVLINK20", "1")
    vehicle, port = udpin_vehicle()
    decisions = LoopDecisions()
    loop = LoopStandIn(vehicle, decisions)
    try:
        gcs = MavutilGcs(port, 255)
        try:
            yield vehicle, gcs, decisions
        finally:
            gcs.close()
    finally:
        loop.stop()
        vehicle.close()


def _command_ack(gcs: MavutilGcs, command: int) -> int | None:
    ack = gcs.wait("COMMAND_ACK", 2.0, lambda m: m.command == command)
    return None if ack is None else int(ack.result)


def _arm(gcs: MavutilGcs) -> None:
    gcs.mav.command_long_send(1, 1, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    assert _command_ack(gcs, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM) == mavlink2.MAV_RESULT_ACCEPTED


def _reposition(gcs: MavutilGcs, north_m: float, east_m: float, change_mode: bool, speed_mps: float = -1.0,
                e7: tuple[int, int] | None = None) -> int | None:
    """DO_REPOSITION as MAVProxy's `guided` sends it (change_mode: its MAV_DO_REPOSITION_FLAGS_CHANGE_MODE; param1 the
    ground speed, -1 the default), to (north_m, east_m) or to latitude and longitude `e7` (degE7)."""
    lat, lon = ORIGIN.to_e7(north_m, east_m) if e7 is None else e7
    flags = mavlink2.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE if change_mode else 0
    gcs.mav.command_int_send(1, 0, mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink2.MAV_CMD_DO_REPOSITION, 0, 0,
                             speed_mps, flags, 0, 0, lat, lon, 0)
    return _command_ack(gcs, mavlink2.MAV_CMD_DO_REPOSITION)


def _goal(decisions: LoopDecisions) -> tuple[float, float] | None:
    m = decisions.manager
    return (round(m.world.goal.x_m, 2), round(m.world.goal.y_m, 2)) if m.goal_set else None


def test_do_reposition_switches_to_guided_as_rover_and_its_ack_is_the_loop_decision(loop_rig) -> None:
    """DO_REPOSITION was ACCEPTED in any mode and did not switch to GUIDED: in HOLD the goal was set but not flown.
    As Rover's handle_command_int_do_reposition, with MAV_DO_REPOSITION_FLAGS_CHANGE_MODE it switches to GUIDED (FAILED,
    with the reason, when the switch is refused), and without it it is DENIED outside GUIDED; the COMMAND_ACK is the
    loop's decision."""
    vehicle, gcs, decisions = loop_rig
    assert _reposition(gcs, 12.0, -3.0, change_mode=True) == mavlink2.MAV_RESULT_FAILED        # disarmed
    text = gcs.wait("STATUSTEXT", 1.0, mine=False, pred=lambda m: "refused" in m.text)
    assert text is not None and text.text == "GUIDED refused: GUIDED needs the vessel armed"
    assert decisions.modes.mode is VehicleMode.HOLD and _goal(decisions) is None
    _arm(gcs)
    assert _reposition(gcs, 12.0, -3.0, change_mode=False) == mavlink2.MAV_RESULT_DENIED       # HOLD, no flag
    assert decisions.modes.mode is VehicleMode.HOLD and _goal(decisions) is None
    assert _reposition(gcs, 12.0, -3.0, change_mode=True) == mavlink2.MAV_RESULT_ACCEPTED
    assert decisions.modes.mode is VehicleMode.GUIDED and _goal(decisions) == (12.0, -3.0)
    assert decisions.modes.history[-1].reason == "ground station: DO_REPOSITION"
    assert _reposition(gcs, 5.0, 1.0, change_mode=False) == mavlink2.MAV_RESULT_ACCEPTED       # in GUIDED
    assert _goal(decisions) == (5.0, 1.0)
    gcs.mav.command_long_send(1, 1, mavlink2.MAV_CMD_DO_REPOSITION, 0, -1, 0, 0, 0, *ORIGIN.to_latlon(7.0, 0.0), 0)
    assert _command_ack(gcs, mavlink2.MAV_CMD_DO_REPOSITION) == mavlink2.MAV_RESULT_ACCEPTED   # COMMAND_LONG too
    goal = _goal(decisions)
    assert goal is not None and goal == pytest.approx((7.0, 0.0), abs=0.5)     # (float32 degrees)
    assert [r.requested for r in decisions.modes.refusals] == ["GUIDED", "DO_REPOSITION"]


def _text(gcs: MavutilGcs) -> str | None:
    """The next refusal's STATUSTEXT, its MAVLink 2 chunks (id, chunk_seq) joined."""
    return gcs.status_text(2.0, lambda t: "refused" in t)


def test_position_targets_are_taken_in_guided_only_as_rover(loop_rig) -> None:
    """SET_POSITION_TARGET_LOCAL_NED was taken (and echoed) in any mode; _GLOBAL_INT was not handled at all.  Rover
    ignores both outside GUIDED.  With no ack in MAVLink, a refused one is counted, recorded as a mode refusal and
    said in a STATUSTEXT; a taken one is echoed as POSITION_TARGET_*."""
    vehicle, gcs, decisions = loop_rig
    _arm(gcs)
    mask = 0x0FF8                                       # position only
    gcs.mav.set_position_target_local_ned_send(0, 1, 1, mavlink2.MAV_FRAME_LOCAL_NED, mask, 12.0, -3.0, 0,
                                               0, 0, 0, 0, 0, 0, 0, 0)
    assert _text(gcs) == "SET_POSITION_TARGET_LOCAL_NED refused: needs GUIDED mode"
    lat, lon = ORIGIN.to_e7(6.0, 2.0)
    gcs.mav.set_position_target_global_int_send(0, 1, 1, mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mask, lat, lon,
                                                0, 0, 0, 0, 0, 0, 0, 0, 0)
    assert _text(gcs) == "SET_POSITION_TARGET_GLOBAL_INT refused: needs GUIDED mode"
    assert wait_until(lambda: vehicle.stats().rejected.get("position_target_not_guided") == 2)
    assert [r.requested for r in decisions.modes.refusals] == ["SET_POSITION_TARGET_LOCAL_NED",
                                                               "SET_POSITION_TARGET_GLOBAL_INT"]
    assert _goal(decisions) is None and decisions.modes.mode is VehicleMode.HOLD
    assert [m for m in gcs.seen if m.get_type().startswith("POSITION_TARGET")] == []           # not echoed
    gcs.mav.command_long_send(1, 1, mavlink2.MAV_CMD_DO_SET_MODE, 0, mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                              VehicleMode.GUIDED, 0, 0, 0, 0, 0)
    assert _command_ack(gcs, mavlink2.MAV_CMD_DO_SET_MODE) == mavlink2.MAV_RESULT_ACCEPTED
    gcs.mav.set_position_target_local_ned_send(0, 1, 1, mavlink2.MAV_FRAME_LOCAL_NED, mask, 12.0, -3.0, 0,
                                               0, 0, 0, 0, 0, 0, 0, 0)
    echo = gcs.wait("POSITION_TARGET_LOCAL_NED", 2.0, mine=False)
    assert echo is not None and (echo.x, echo.y) == (12.0, -3.0) and _goal(decisions) == (12.0, -3.0)
    gcs.mav.set_position_target_global_int_send(0, 1, 1, mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mask, lat, lon,
                                                0, 0, 0, 0, 0, 0, 0, 0, 0)
    echo = gcs.wait("POSITION_TARGET_GLOBAL_INT", 2.0, mine=False)
    assert echo is not None and (echo.lat_int, echo.lon_int) == (lat, lon) and _goal(decisions) == (6.0, 2.0)
    assert vehicle.stats().rejected.get("position_target_not_guided") == 2


POS_IGNORED, VEL_IGNORED, ACC_IGNORED, YAW_IGNORED, RATE_IGNORED = 0b111, 0b111 << 3, 0b111 << 6, 1 << 10, 1 << 11


def test_velocity_yaw_and_other_non_position_targets_are_refused_and_said(loop_rig, monkeypatch) -> None:
    """SET_POSITION_TARGET_* that asks for a velocity, a yaw or a yaw rate (x and y masked), in a frame the link does not
    take, or with its acceleration not masked (Rover: "set ACC_IGNORE in mask") was only counted, with no word to the
    sender.  Each is counted 'position_target_unsupported' and said in a STATUSTEXT warning naming what was not
    supported; none reaches the loop (no goal at 0,0, no echo); the same text is not repeated within 5 s."""
    monkeypatch.setattr(guided_mod, "UNSUPPORTED_TEXT_PERIOD_NS", 600_000_000_000)    # (so no repeat can be due)
    vehicle, gcs, decisions = loop_rig
    _arm(gcs)
    gcs.mav.command_long_send(1, 1, mavlink2.MAV_CMD_DO_SET_MODE, 0, mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                              VehicleMode.GUIDED, 0, 0, 0, 0, 0)
    assert _command_ack(gcs, mavlink2.MAV_CMD_DO_SET_MODE) == mavlink2.MAV_RESULT_ACCEPTED
    local, glob = gcs.mav.set_position_target_local_ned_send, gcs.mav.set_position_target_global_int_send
    ned, rel = mavlink2.MAV_FRAME_LOCAL_NED, mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    since = len(gcs.seen)
    local(0, 1, 1, ned, POS_IGNORED | ACC_IGNORED | YAW_IGNORED | RATE_IGNORED, 0, 0, 0, 1.0, 0.5, 0, 0, 0, 0, 0, 0)
    local(0, 1, 1, ned, POS_IGNORED | VEL_IGNORED | ACC_IGNORED | RATE_IGNORED, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1.2, 0)
    glob(0, 1, 1, rel, POS_IGNORED | VEL_IGNORED | ACC_IGNORED | YAW_IGNORED, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0.3)
    glob(0, 1, 1, rel, POS_IGNORED | ACC_IGNORED | YAW_IGNORED, 0, 0, 0, 1.0, 0, 0, 0, 0, 0, 0, 0.3)
    local(0, 1, 1, mavlink2.MAV_FRAME_BODY_FRD, 0x0FF8, 3.0, 1.0, 0, 0, 0, 0, 0, 0, 0, 0, 0)     # (Rover: not taken)
    local(0, 1, 1, ned, VEL_IGNORED | YAW_IGNORED | RATE_IGNORED, 3.0, 1.0, 0, 0, 0, 0, 0.2, 0, 0, 0, 0)
    local(0, 1, 1, ned, POS_IGNORED, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0)     # nothing masked but the position
    local(0, 1, 1, ned, 0b10 | VEL_IGNORED | ACC_IGNORED | YAW_IGNORED | RATE_IGNORED, 3.0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0)
    local(0, 1, 1, ned, POS_IGNORED | ACC_IGNORED | YAW_IGNORED | RATE_IGNORED, 0, 0, 0, 1.0, 0.5, 0, 0, 0, 0, 0, 0)
    assert wait_until(lambda: vehicle.stats().rejected.get("position_target_unsupported") == 9, 5.0)
    texts = gcs.status_texts(8, 5.0, lambda t: " ignored: " in t, since=since)
    assert texts == [
        "SET_POSITION_TARGET_LOCAL_NED ignored: velocity target not supported (position only)",
        "SET_POSITION_TARGET_LOCAL_NED ignored: yaw target not supported (position only)",
        "SET_POSITION_TARGET_GLOBAL_INT ignored: yaw rate target not supported (position only)",
        "SET_POSITION_TARGET_GLOBAL_INT ignored: velocity and yaw rate targets not supported (position only)",
        "SET_POSITION_TARGET_LOCAL_NED ignored: frame BODY_FRD not supported (LOCAL_NED, LOCAL_OFFSET_NED, BODY_NED or "
        "BODY_OFFSET_NED only)",
        "SET_POSITION_TARGET_LOCAL_NED ignored: set ACC_IGNORE in type_mask",
        "SET_POSITION_TARGET_LOCAL_NED ignored: velocity and acceleration and yaw and yaw rate targets not supported "
        "(position only)",
        "SET_POSITION_TARGET_LOCAL_NED ignored: a position needs both x and y",
    ]
    assert gcs.status_text(0.5, lambda t: " ignored: " in t) is None          # the repeated velocity: counted only
    assert _goal(decisions) is None and decisions.modes.mode is VehicleMode.GUIDED
    assert [m for m in gcs.seen if m.get_type().startswith("POSITION_TARGET")] == []
    assert "position_target_not_guided" not in vehicle.stats().rejected
    gcs.mav.set_position_target_local_ned_send(0, 1, 1, ned, 0x0FF8, 3.0, 1.0, 0, 0, 0, 0, 0, 0, 0, 0, 0)
    echo = gcs.wait("POSITION_TARGET_LOCAL_NED", 2.0, mine=False)         # a position target is still taken
    assert echo is not None and _goal(decisions) == (3.0, 1.0)


def test_do_reposition_to_latitude_longitude_0_or_at_another_ground_speed_is_denied(loop_rig) -> None:
    """Rover's handle_command_int_do_reposition: latitude and longitude both 0 is DENIED (no position given), before any
    mode change; param1 > 0 is a ground speed, -1 or 0 the default.  Both were ignored: 0, 0 was flown (to the Gulf of
    Guinea) and any speed was ACCEPTED and flown at the trims' one speed.  The vessel cannot fly another speed (its
    trims are planned at one), so a speed other than its own is DENIED, at once and said; its own, 0, -1 or NaN is
    flown."""
    vehicle, gcs, decisions = loop_rig
    _arm(gcs)
    assert _reposition(gcs, 0, 0, change_mode=True, e7=(0, 0)) == mavlink2.MAV_RESULT_DENIED
    assert gcs.status_text(2.0, lambda t: "refused" in t) == \
        "DO_REPOSITION refused: latitude and longitude are 0 (no position)"
    gcs.mav.command_long_send(1, 1, mavlink2.MAV_CMD_DO_REPOSITION, 0, -1, mavlink2.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE,
                              0, 0, 0.0, 0.0, 0)
    assert _command_ack(gcs, mavlink2.MAV_CMD_DO_REPOSITION) == mavlink2.MAV_RESULT_DENIED          # COMMAND_LONG
    assert decisions.modes.mode is VehicleMode.HOLD and _goal(decisions) is None
    assert _reposition(gcs, 12.0, -3.0, change_mode=True, speed_mps=2.0) == mavlink2.MAV_RESULT_DENIED
    assert gcs.status_text(2.0, lambda t: "refused" in t) == \
        "DO_REPOSITION refused: ground speed 2 m/s not supported, the vessel's is 0.5 m/s (param1 -1 for it)"
    assert decisions.modes.mode is VehicleMode.HOLD and _goal(decisions) is None     # not switched to GUIDED
    assert _reposition(gcs, 12.0, -3.0, change_mode=True, speed_mps=VESSEL_SPEED) == mavlink2.MAV_RESULT_ACCEPTED
    assert decisions.modes.mode is VehicleMode.GUIDED and _goal(decisions) == (12.0, -3.0)
    for k, speed in enumerate((0.0, float("nan"), -1.0)):
        assert _reposition(gcs, 5.0, k, change_mode=False, speed_mps=speed) == mavlink2.MAV_RESULT_ACCEPTED
        assert _goal(decisions) == (5.0, k)
    assert _reposition(gcs, 6.0, 0.0, change_mode=False, speed_mps=0.3) == mavlink2.MAV_RESULT_DENIED  # in GUIDED too
    assert _goal(decisions) == (5.0, 2)
    assert [r.requested for r in decisions.modes.refusals] == []        # (refused by the link, before the loop)


def test_offset_and_body_frame_position_targets_are_measured_from_the_vessel_as_rover(loop_rig) -> None:
    """SET_POSITION_TARGET_LOCAL_NED in LOCAL_OFFSET_NED, BODY_NED and BODY_OFFSET_NED was refused as an unsupported
    frame.  Rover's handle_set_position_target_local_ned takes them as an offset from the vehicle's current location:
    north, east in LOCAL_OFFSET_NED; forward, starboard rotated by its yaw in both body frames.  Decided by the loop's
    GcsCommands with the pose the loop passes (here the vessel at (10, -4) heading 30 deg); guided-only as the
    LOCAL_NED one, and refused, counted and said while the pose is unknown."""
    vehicle, gcs, decisions = loop_rig
    decisions.position, decisions.heading_rad = (10.0, -4.0), math.radians(30.0)
    _arm(gcs)
    local = gcs.mav.set_position_target_local_ned_send
    mask = 0x0FF8                                       # position only
    local(0, 1, 1, mavlink2.MAV_FRAME_LOCAL_OFFSET_NED, mask, 2.0, 1.0, 0, 0, 0, 0, 0, 0, 0, 0, 0)     # in HOLD
    assert _text(gcs) == "SET_POSITION_TARGET_LOCAL_NED refused: needs GUIDED mode"
    assert wait_until(lambda: vehicle.stats().rejected.get("position_target_not_guided") == 1)
    assert _goal(decisions) is None
    gcs.mav.command_long_send(1, 1, mavlink2.MAV_CMD_DO_SET_MODE, 0, mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                              VehicleMode.GUIDED, 0, 0, 0, 0, 0)
    assert _command_ack(gcs, mavlink2.MAV_CMD_DO_SET_MODE) == mavlink2.MAV_RESULT_ACCEPTED
    c, s = math.cos(math.radians(30.0)), math.sin(math.radians(30.0))
    for frame, (x, y), want in (
        (mavlink2.MAV_FRAME_LOCAL_OFFSET_NED, (2.0, 1.0), (12.0, -3.0)),
        (mavlink2.MAV_FRAME_BODY_NED, (4.0, 0.0), (10.0 + 4.0 * c, -4.0 + 4.0 * s)),       # 4 m ahead
        (mavlink2.MAV_FRAME_BODY_OFFSET_NED, (0.0, 2.0), (10.0 - 2.0 * s, -4.0 + 2.0 * c)),  # 2 m to starboard
        (mavlink2.MAV_FRAME_BODY_OFFSET_NED, (-3.0, -1.0), (10.0 - 3.0 * c + s, -4.0 - 3.0 * s - c)),
    ):
        local(0, 1, 1, frame, mask, x, y, 0, 0, 0, 0, 0, 0, 0, 0, 0)
        echo = gcs.wait("POSITION_TARGET_LOCAL_NED", 2.0, mine=False)
        assert echo is not None and (echo.coordinate_frame, echo.x, echo.y) == (frame, x, y)     # as sent
        assert _goal(decisions) == pytest.approx(want, abs=0.01), mavlink2.enums["MAV_FRAME"][frame].name
    decisions.position = None                                                   # no estimate yet
    since = len(gcs.seen)
    local(0, 1, 1, mavlink2.MAV_FRAME_BODY_NED, mask, 4.0, 0.0, 0, 0, 0, 0, 0, 0, 0, 0, 0)
    assert gcs.status_text(2.0, lambda t: "refused" in t, since=since) == (
        "SET_POSITION_TARGET_LOCAL_NED refused: the vessel's position and heading are not known yet (the goal is an "
        "offset from it)")
    assert wait_until(lambda: vehicle.stats().rejected.get("position_target_no_position") == 1)
    local(0, 1, 1, mavlink2.MAV_FRAME_LOCAL_NED, mask, 7.0, 1.0, 0, 0, 0, 0, 0, 0, 0, 0, 0)      # needs no pose
    echo = gcs.wait("POSITION_TARGET_LOCAL_NED", 2.0, mine=False)
    assert echo is not None and echo.coordinate_frame == mavlink2.MAV_FRAME_LOCAL_NED and _goal(decisions) == (7.0, 1.0)
    assert [m.coordinate_frame for m in gcs.seen if m.get_type() == "POSITION_TARGET_LOCAL_NED"] == [
        mavlink2.MAV_FRAME_LOCAL_OFFSET_NED, mavlink2.MAV_FRAME_BODY_NED, mavlink2.MAV_FRAME_BODY_OFFSET_NED,
        mavlink2.MAV_FRAME_BODY_OFFSET_NED, mavlink2.MAV_FRAME_LOCAL_NED]       # the refused ones not echoed
    rejected = vehicle.stats().rejected
    assert rejected.get("position_target_not_guided") == 1 and "position_target_unsupported" not in rejected
    assert decisions.modes.mode is VehicleMode.GUIDED
