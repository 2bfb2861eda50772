"""ArduPilot's guided-mode go-to over real MAVLink/UDP on 127.0.0.1, from a plain pymavlink (mavutil) ground station:
MISSION_ITEM_INT (or the float MISSION_ITEM) with current = 2, outside any upload, as MAVProxy's `guided` sends it.
It was counted 'mission_unexpected' and not flown.  Now it is a GoalCommand(guided_only) for the loop, answered with
a MISSION_ACK once the loop has decided: ACCEPTED in GUIDED, ERROR otherwise (Rover's handle_guided_request); the
MAVProxy test (test_mavproxy_gcs.py) drives it from MAVProxy's own command."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from _drv_helpers import ORIGIN, LoopStandIn, MavutilGcs, ModeDecisions, udpin_vehicle
from pymavlink.dialects.v20 import common as mavlink2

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
    assert text is not None and text.text == "guided go-to refused: in HOLD, not GUIDED"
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
