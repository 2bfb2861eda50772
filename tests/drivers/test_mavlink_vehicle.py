"""MAVLink vehicle specifics, deterministic (in-memory transport, sim clock), and a scripted mavutil GCS."""

from __future__ import annotations

import math

import pytest
from _drv_common import ORIGIN, free_udp_port, wait_until
from pymavlink.dialects.v20 import common as mavlink2

from autopilot.clock import MonotonicClock, SimClock
from autopilot.messages import (
    GoalCommand,
    MissionCommand,
    Refusal,
    RefusalKind,
    SetHomeCommand,
    SetModeCommand,
    Severity,
    StatusText,
    Telemetry,
    VehicleMode,
)
from drivers.mavlink_acks import REFUSAL_RESULTS
from drivers.mavlink_core import MavEndpoint, SafeMAVLink, UdpTransport
from drivers.mavlink_nav import GeoOrigin, odometry_to_nav, quaternion_from_yaw
from drivers.mavlink_vehicle import MavlinkVehicleLink, VehicleOptions

NAN21 = [math.nan] + [0.0] * 20


class MemTransport:
    datagrams = True

    def __init__(self) -> None:
        self.out: list[bytes] = []

    def read(self, timeout_s: float) -> bytes:
        return b""

    def write(self, buf: bytes) -> None:
        self.out.append(bytes(buf))

    def close(self) -> None:
        pass


class Harness:
    def __init__(self) -> None:
        self.clock = SimClock(5_000_000_000)
        self.tr = MemTransport()
        self.ep = MavEndpoint(self.tr, self.clock, 1, 1, "veh")
        self.veh = MavlinkVehicleLink(self.ep, self.clock, VehicleOptions(ORIGIN, params={"A": 1.0, "B": 2.0}))
        self.gcs = SafeMAVLink(None, 255, 190)
        self.dec = SafeMAVLink(None, 255, 190)

    def send(self, msg) -> None:
        self.ep.feed(msg.pack(self.gcs), self.clock.now_ns())

    def decide(self, refuse=None) -> list:
        """What the loop does: take the queued commands and answer each (refuse(cmd): why not, or None)."""
        cmds = self.veh.poll()
        for c in cmds:
            self.veh.command_result(c, None if refuse is None else refuse(c))
        return cmds

    def out(self, kind: str | None = None) -> list:
        msgs = []
        for pkt in self.tr.out:
            msgs += self.dec.parse_buffer(pkt) or []
        self.tr.out.clear()
        return [m for m in msgs if kind is None or m.get_type() == kind]

    def item(self, seq: int, frame: int = mavlink2.MAV_FRAME_GLOBAL_INT, command: int = 16, x: int = 423601000,
             y: int = -710942000, count_type: int = 0):
        return self.gcs.mission_item_int_encode(1, 1, seq, frame, command, 0, 1, 0, 2.0, 0, 0, x, y, 0, count_type)


@pytest.fixture
def h() -> Harness:
    return Harness()


def test_lat_lon_use_round_not_int() -> None:
    o = GeoOrigin(10.7008, 0.0)
    assert o.to_e7(0.0, 0.0) == (107008000, 0)
    x, y = 123.4, -56.7
    assert o.to_local(*o.to_latlon(x, y)) == pytest.approx((x, y), abs=1e-6)


def test_commands_for_another_system_are_ignored_and_counted(h: Harness) -> None:
    h.send(h.gcs.command_long_encode(7, 1, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
    assert h.out("COMMAND_ACK") == [] and h.veh.poll() == []
    assert h.ep.stats().rejected == {"not_for_us": 1}
    h.send(h.gcs.command_long_encode(1, 0, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
    assert h.out("COMMAND_ACK") == []       # acknowledged when the loop has decided
    assert len(h.decide()) == 1
    (ack,) = h.out("COMMAND_ACK")  # target_component 0 (broadcast) is for us
    assert (ack.result, ack.progress, ack.target_system, ack.target_component) == (0, 255, 255, 190)


def test_arm_with_a_bad_param_is_denied(h: Harness) -> None:
    h.send(h.gcs.command_long_encode(1, 1, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0.5, 0, 0, 0, 0, 0, 0))
    assert h.out("COMMAND_ACK")[0].result == mavlink2.MAV_RESULT_DENIED and h.veh.poll() == []


def test_set_mode_message_and_reposition_command(h: Harness) -> None:
    """DO_REPOSITION waits for the loop, as Rover's handle_command_int_do_reposition: with the change-mode flag the
    loop enters GUIDED (FAILED if it cannot), without it the goal is guided-only (DENIED outside GUIDED).  It was
    ACCEPTED on receipt in any mode.  COMMAND_LONG carries the position in param5/6 (degrees)."""
    h.send(h.gcs.set_mode_encode(1, mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, VehicleMode.MANUAL))
    lat, lon = ORIGIN.to_e7(30.0, 40.0)
    h.send(h.gcs.command_int_encode(1, 1, mavlink2.MAV_FRAME_GLOBAL_INT, mavlink2.MAV_CMD_DO_REPOSITION, 0, 0,
                                    -1, 0, 0, 90.0, lat, lon, 0))
    assert h.out("COMMAND_ACK") == []                  # not before the loop has decided
    mode, goal = h.decide(refuse=lambda c: Refusal(RefusalKind.GUIDED_ONLY, "DO_REPOSITION refused: needs GUIDED mode")
                          if isinstance(c, GoalCommand) else None)
    assert mode == SetModeCommand(mode.t_ns, VehicleMode.MANUAL)
    assert isinstance(goal, GoalCommand) and (goal.x_m, goal.y_m) == pytest.approx((30.0, 40.0), abs=0.02)
    assert goal.heading_rad == pytest.approx(math.pi / 2)
    assert (goal.guided_only, goal.enter_guided, goal.request) == (True, False, "DO_REPOSITION")
    acks = h.out("COMMAND_ACK")
    assert [(a.command, a.result) for a in acks] == [(mavlink2.MAVLINK_MSG_ID_SET_MODE, mavlink2.MAV_RESULT_ACCEPTED),
                                                     (mavlink2.MAV_CMD_DO_REPOSITION, mavlink2.MAV_RESULT_DENIED)]
    change = mavlink2.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
    h.send(h.gcs.command_long_encode(1, 1, mavlink2.MAV_CMD_DO_REPOSITION, 0, -1, change, 0, 0,
                                     ORIGIN.lat_deg, ORIGIN.lon_deg, 0))
    (goal,) = h.decide(refuse=lambda c: Refusal(RefusalKind.MODE, "GUIDED refused: GUIDED needs the vessel armed"))
    assert (goal.guided_only, goal.enter_guided) == (False, True)
    assert (goal.x_m, goal.y_m) == pytest.approx((0.0, 0.0), abs=0.05)
    assert [a.result for a in h.out("COMMAND_ACK")] == [mavlink2.MAV_RESULT_FAILED]
    h.send(h.gcs.command_int_encode(1, 1, mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink2.MAV_CMD_DO_REPOSITION,
                                    0, 0, -1, change, 0, 0, lat, lon, 0))
    (goal,) = h.decide()
    assert goal.enter_guided and [a.result for a in h.out("COMMAND_ACK")] == [mavlink2.MAV_RESULT_ACCEPTED]
    h.send(h.gcs.command_long_encode(1, 1, mavlink2.MAV_CMD_DO_REPOSITION, 0, -1, change, 0, 0, 91.0, 0, 0))
    assert [a.result for a in h.out("COMMAND_ACK")] == [mavlink2.MAV_RESULT_DENIED] and h.veh.poll() == []


def test_the_answer_to_a_refusal_follows_its_kind_not_its_text(h: Harness) -> None:
    """The link answers by Refusal.kind (it told a guided-only refusal from a no-pose one by the end of the text):
    DENIED for a guided-only DO_REPOSITION, FAILED for the others; a refused SET_POSITION_TARGET_* counted by kind; an
    arming refusal said CRITICAL, any other WARNING; the text said as the loop wrote it."""
    assert set(REFUSAL_RESULTS) == set(RefusalKind)          # every kind has its COMMAND_ACK result
    lat, lon = ORIGIN.to_e7(30.0, 40.0)
    answers = [Refusal(RefusalKind.GUIDED_ONLY, "first"), Refusal(RefusalKind.MODE, "second: needs GUIDED mode"),
               Refusal(RefusalKind.NO_POSE, "third")]
    for refusal in answers:
        h.send(h.gcs.command_int_encode(1, 1, mavlink2.MAV_FRAME_GLOBAL_INT, mavlink2.MAV_CMD_DO_REPOSITION, 0, 0,
                                        -1, 0, 0, 0, lat, lon, 0))
        h.decide(refuse=lambda c, refusal=refusal: refusal)
    out = h.out()
    assert [m.result for m in out if m.get_type() == "COMMAND_ACK"] == [
        mavlink2.MAV_RESULT_DENIED, mavlink2.MAV_RESULT_FAILED, mavlink2.MAV_RESULT_FAILED]
    assert [(m.severity, m.text) for m in out if m.get_type() == "STATUSTEXT"] == [
        (4, "first"), (4, "second: needs GUIDED mode"), (4, "third")]
    position_only = 0xDF8       # velocity, acceleration, yaw and yaw rate ignored
    for refusal in (Refusal(RefusalKind.NO_POSE, "a refused: needs GUIDED mode"), Refusal(RefusalKind.GUIDED_ONLY, "b"),
                    Refusal(RefusalKind.MODE, "c")):
        h.send(h.gcs.set_position_target_local_ned_encode(0, 1, 1, mavlink2.MAV_FRAME_LOCAL_NED, position_only,
                                                          1.0, 2.0, 0, 0, 0, 0, 0, 0, 0, 0, 0))
        h.decide(refuse=lambda c, refusal=refusal: refusal)
    rejected = h.veh.stats().rejected
    assert (rejected["position_target_no_position"], rejected["position_target_not_guided"],
            rejected["position_target_refused"]) == (1, 1, 1)
    assert h.out("POSITION_TARGET_LOCAL_NED") == []
    h.send(h.gcs.command_long_encode(1, 1, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
    h.decide(refuse=lambda c: Refusal(RefusalKind.ARMING, "ARM refused: pre-arm checks failed: position_fresh"))
    out = h.out()
    assert [m.result for m in out if m.get_type() == "COMMAND_ACK"] == [mavlink2.MAV_RESULT_FAILED]
    assert [(m.severity, m.text) for m in out if m.get_type() == "STATUSTEXT"] == [
        (2, "ARM refused: pre-arm checks failed: position_fresh")]


def test_return_to_launch_command_is_the_rtl_mode(h: Harness) -> None:
    """MAV_CMD_NAV_RETURN_TO_LAUNCH (a generic ground station's RTL button) asks for RTL as SET_MODE would."""
    h.send(h.gcs.command_long_encode(1, 1, mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, 0, 0, 0, 0, 0, 0, 0))
    (mode,) = h.decide()
    assert mode == SetModeCommand(mode.t_ns, VehicleMode.RTL)
    assert h.out("COMMAND_ACK")[0].result == mavlink2.MAV_RESULT_ACCEPTED


def test_home_position_is_sent_when_it_changes_and_on_request(h: Harness) -> None:
    """HOME_POSITION (RTL's goal) goes out with the first telemetry that knows home and when it moves, and on
    GET_HOME_POSITION / REQUEST_MESSAGE(242); before home is known the request is TEMPORARILY_REJECTED."""
    h.send(h.gcs.command_long_encode(1, 1, mavlink2.MAV_CMD_GET_HOME_POSITION, 0, 0, 0, 0, 0, 0, 0, 0))
    assert h.out("COMMAND_ACK")[0].result == mavlink2.MAV_RESULT_TEMPORARILY_REJECTED
    tel = Telemetry(h.clock.now_ns(), 1.0, 0.0, 0.0, home_x_m=30.0, home_y_m=40.0)
    h.veh.send_telemetry(tel)
    (home,) = h.out("HOME_POSITION")
    assert (home.x, home.y) == (30.0, 40.0)
    assert (home.latitude, home.longitude) == ORIGIN.to_e7(30.0, 40.0)
    h.veh.send_telemetry(tel)
    assert h.out("HOME_POSITION") == []                      # unchanged: not repeated
    h.send(h.gcs.command_long_encode(1, 1, mavlink2.MAV_CMD_REQUEST_MESSAGE, 0,
                                     mavlink2.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0))
    out = h.out()
    assert [m.get_type() for m in out if m.get_type() in ("HOME_POSITION", "COMMAND_ACK")] == \
        ["HOME_POSITION", "COMMAND_ACK"] and out[-1].result == mavlink2.MAV_RESULT_ACCEPTED


def test_set_home_here_or_at_a_position_and_refused_when_bad(h: Harness) -> None:
    """MAV_CMD_DO_SET_HOME: param1 1 is "here" (the loop takes its estimate); else lat/lon, in COMMAND_LONG as
    degrees and in COMMAND_INT as degE7 of a global frame; an impossible latitude is DENIED."""
    h.send(h.gcs.command_long_encode(1, 1, mavlink2.MAV_CMD_DO_SET_HOME, 0, 1, 0, 0, 0, 0, 0, 0))
    lat, lon = ORIGIN.to_latlon(12.0, -3.0)
    h.send(h.gcs.command_long_encode(1, 1, mavlink2.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, 0, lat, lon, 0))
    lat7, lon7 = ORIGIN.to_e7(-4.0, 5.0)
    h.send(h.gcs.command_int_encode(1, 1, mavlink2.MAV_FRAME_GLOBAL_INT, mavlink2.MAV_CMD_DO_SET_HOME, 0, 0,
                                    0, 0, 0, 0, lat7, lon7, 0))
    here, at, at_int = h.decide()
    assert here == SetHomeCommand(here.t_ns, current=True)
    # COMMAND_LONG carries float32 degrees: 4e-6 deg, about 0.4 m, at 42 deg north (COMMAND_INT is exact)
    assert (at.x_m, at.y_m, at.current) == (pytest.approx(12.0, abs=0.5), pytest.approx(-3.0, abs=0.5), False)
    assert (at_int.x_m, at_int.y_m) == (pytest.approx(-4.0, abs=0.02), pytest.approx(5.0, abs=0.02))
    assert [a.result for a in h.out("COMMAND_ACK")] == [mavlink2.MAV_RESULT_ACCEPTED] * 3
    h.send(h.gcs.command_long_encode(1, 1, mavlink2.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, 0, 95.0, 0.0, 0))
    h.send(h.gcs.command_long_encode(1, 1, mavlink2.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, 0, math.nan, 0.0, 0))
    h.send(h.gcs.command_int_encode(1, 1, mavlink2.MAV_FRAME_LOCAL_NED, mavlink2.MAV_CMD_DO_SET_HOME, 0, 0,
                                    0, 0, 0, 0, 10, 10, 0))
    assert h.veh.poll() == []
    assert [a.result for a in h.out("COMMAND_ACK")] == [mavlink2.MAV_RESULT_DENIED, mavlink2.MAV_RESULT_DENIED,
                                                        mavlink2.MAV_RESULT_UNSUPPORTED]


def test_autopilot_capabilities_are_reported(h: Harness) -> None:
    h.send(h.gcs.command_long_encode(1, 1, mavlink2.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 0, 1, 0, 0, 0, 0, 0, 0))
    (ver,) = h.out("AUTOPILOT_VERSION")
    assert ver.capabilities & mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    assert ver.capabilities & mavlink2.MAV_PROTOCOL_CAPABILITY_MAVLINK2


def test_param_set_is_refused_with_the_unchanged_value(h: Harness) -> None:
    h.send(h.gcs.param_set_encode(1, 1, b"B", 9.0, mavlink2.MAV_PARAM_TYPE_REAL32))
    (pv,) = h.out("PARAM_VALUE")
    assert (pv.param_id, pv.param_value, pv.param_index, pv.param_count) == ("B", 2.0, 1, 2)
    h.send(h.gcs.param_request_read_encode(1, 1, b"", 0))
    assert h.out("PARAM_VALUE")[0].param_id == "A"
    assert h.ep.stats().rejected == {"param_read_only": 1}


def test_mission_refuses_what_the_boat_cannot_fly(h: Harness) -> None:
    h.send(h.gcs.mission_count_encode(1, 1, 2, mavlink2.MAV_MISSION_TYPE_FENCE))
    assert h.out("MISSION_ACK")[0].type == mavlink2.MAV_MISSION_UNSUPPORTED
    for bad, result in ((dict(command=mavlink2.MAV_CMD_NAV_LOITER_UNLIM), mavlink2.MAV_MISSION_UNSUPPORTED),
                        (dict(frame=mavlink2.MAV_FRAME_BODY_FRD), mavlink2.MAV_MISSION_UNSUPPORTED_FRAME),
                        (dict(x=95 * 10**7), mavlink2.MAV_MISSION_INVALID_PARAM5_X)):
        h.send(h.gcs.mission_count_encode(1, 1, 2, 0))
        assert h.out("MISSION_REQUEST_INT")[0].seq == 0
        h.send(h.item(0, **bad))
        assert h.out("MISSION_ACK")[0].type == result
    assert h.veh.poll() == [] and h.veh.mission.failed_uploads == 3


def test_mission_out_of_order_item_is_answered_invalid_sequence_and_lost_items_retried(h: Harness) -> None:
    h.send(h.gcs.mission_count_encode(1, 1, 2, 0))
    h.out()
    h.send(h.item(1))  # seq 0 expected: ArduPilot's answer, and the upload goes on (re-requested by the retry)
    assert [(m.get_type(), getattr(m, "type", None)) for m in h.out()] == [
        ("MISSION_ACK", mavlink2.MAV_MISSION_INVALID_SEQUENCE)]
    h.send(h.item(0))
    assert h.out("MISSION_REQUEST_INT")[0].seq == 1
    h.clock.advance_ns(999_000_000)
    h.veh._tick(h.clock.now_ns())
    assert h.out("MISSION_REQUEST_INT") == []
    h.clock.advance_ns(2_000_000)
    h.veh._tick(h.clock.now_ns())
    assert h.out("MISSION_REQUEST_INT")[0].seq == 1  # retried after 1 s
    for _ in range(5):
        h.clock.advance_ns(1_000_000_000)
        h.veh._tick(h.clock.now_ns())
    (ack,) = h.out("MISSION_ACK")
    assert ack.type == mavlink2.MAV_MISSION_OPERATION_CANCELLED
    assert h.ep.stats().rejected == {"mission_seq": 1, "mission_timeout": 1} and h.veh.poll() == []


def test_mission_upload_is_kept_from_another_component_and_restarted_by_its_own(h: Harness) -> None:
    """One upload at a time per (system, component), as in ArduPilot: another component of the same system is
    DENIED (tests/drivers/test_mavlink_two_gcs.py has two systems over UDP); the uploader's own new count, even one
    refused as too long, ends its upload."""
    other = SafeMAVLink(None, 255, 191)
    h.send(h.gcs.mission_count_encode(1, 1, 2, 0))
    h.send(h.item(0))
    h.out()
    h.ep.feed(other.mission_count_encode(1, 1, 1, 0).pack(other), h.clock.now_ns())
    (ack,) = h.out("MISSION_ACK")
    assert (ack.type, ack.target_system, ack.target_component) == (mavlink2.MAV_MISSION_DENIED, 255, 191)
    h.send(h.item(1))
    (ack,) = h.out("MISSION_ACK")
    assert (ack.type, ack.target_component) == (mavlink2.MAV_MISSION_ACCEPTED, 190)
    assert len(h.veh.poll()[0].items) == 2
    h.send(h.gcs.mission_count_encode(1, 1, 2, 0))
    h.send(h.gcs.mission_count_encode(1, 1, 501, 0))
    assert h.out("MISSION_ACK")[0].type == mavlink2.MAV_MISSION_NO_SPACE
    h.ep.feed(other.mission_count_encode(1, 1, 1, 0).pack(other), h.clock.now_ns())
    assert h.out("MISSION_REQUEST_INT")[0].target_component == 191     # nothing left to keep it from uploading
    assert h.ep.stats().rejected == {"mission_denied": 1}


def test_mission_in_local_frame_and_float_items_and_clear(h: Harness) -> None:
    h.send(h.gcs.mission_count_encode(1, 1, 2, 0))
    h.send(h.item(0, frame=mavlink2.MAV_FRAME_LOCAL_NED, x=52500, y=-12500))
    h.send(h.gcs.mission_item_encode(1, 1, 1, mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT, 16, 0, 1, 3.0, 1.5, 0, 0,
                                     ORIGIN.lat_deg, ORIGIN.lon_deg, 0))
    (m,) = h.veh.poll()
    assert (m.items[0].x_m, m.items[0].y_m) == pytest.approx((5.25, -1.25), abs=1e-6)
    # float32 lat/lon (MISSION_ITEM) resolve about 0.4 m at 42 deg: why MISSION_ITEM_INT exists
    assert (m.items[1].x_m, m.items[1].y_m) == pytest.approx((0.0, 0.0), abs=0.5)
    assert (m.items[1].hold_s, m.items[1].acceptance_radius_m) == (3.0, 1.5)
    h.out()
    h.send(h.gcs.mission_request_encode(1, 1, 1, 0))  # float download of an int-stored item
    assert h.out("MISSION_ITEM")[0].x == pytest.approx(ORIGIN.lat_deg)
    h.send(h.gcs.mission_request_int_encode(1, 1, 5, 0))
    assert h.out("MISSION_ACK")[0].type == mavlink2.MAV_MISSION_INVALID_SEQUENCE
    h.send(h.gcs.mission_clear_all_encode(1, 1, 0))
    assert h.veh.poll() == [MissionCommand(h.clock.now_ns(), ())]
    h.send(h.gcs.mission_request_list_encode(1, 1, 0))
    assert h.out("MISSION_COUNT")[0].count == 0


def test_a_guided_mode_item_is_a_goal_the_loop_decides_on_answered_with_a_mission_ack(h: Harness) -> None:
    """MISSION_ITEM(_INT) with current = 2 (MAVProxy's `guided`): not an upload item but ArduPilot's guided-mode go-to,
    a GoalCommand(guided_only) whose MISSION_ACK waits for the loop (ERROR when refused, as in Rover; a STATUSTEXT
    says why)."""
    lat, lon = ORIGIN.to_e7(30.0, -40.0)
    h.send(h.gcs.mission_item_int_encode(1, 0, 0, mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                                         mavlink2.MAV_CMD_NAV_WAYPOINT, 2, 0, 0, 0, 0, 0, lat, lon, 0, 0))
    assert h.out("MISSION_ACK") == []                  # not before the loop has decided
    (goal,) = h.decide(refuse=lambda c: Refusal(RefusalKind.GUIDED_ONLY, "guided go-to refused: needs GUIDED mode"))
    assert isinstance(goal, GoalCommand) and goal.guided_only and math.isnan(goal.heading_rad)
    assert (goal.x_m, goal.y_m) == pytest.approx((30.0, -40.0), abs=0.02)
    out = h.out()
    (ack,) = [m for m in out if m.get_type() == "MISSION_ACK"]
    assert (ack.type, ack.mission_type, ack.target_system, ack.target_component) == (
        mavlink2.MAV_MISSION_ERROR, 0, 255, 190)
    assert [m.text for m in out if m.get_type() == "STATUSTEXT"] == [
        "guided go-to refused: needs GUIDED mode"]
    assert h.out("COMMAND_ACK") == []
    h.send(h.gcs.mission_item_encode(1, 1, 0, mavlink2.MAV_FRAME_LOCAL_NED, mavlink2.MAV_CMD_NAV_WAYPOINT, 2, 0,
                                     0, 0, 0, 0, 5.5, -2.25, 0, 0))        # float MISSION_ITEM, local metres
    (goal,) = h.decide()
    assert (goal.x_m, goal.y_m, goal.guided_only) == (5.5, -2.25, True)
    assert [m.type for m in h.out("MISSION_ACK")] == [mavlink2.MAV_MISSION_ACCEPTED]
    assert h.ep.stats().rejected == {} and h.veh.mission.uploads == 0


def test_a_guided_mode_item_the_vessel_cannot_fly_is_refused_at_once(h: Harness) -> None:
    for bad, result in ((dict(frame=mavlink2.MAV_FRAME_BODY_FRD), mavlink2.MAV_MISSION_UNSUPPORTED_FRAME),
                        (dict(command=mavlink2.MAV_CMD_NAV_LOITER_UNLIM), mavlink2.MAV_MISSION_UNSUPPORTED),
                        (dict(y=181 * 10**7), mavlink2.MAV_MISSION_INVALID_PARAM6_Y)):
        it = dict(frame=mavlink2.MAV_FRAME_GLOBAL_INT, command=16, x=423601000, y=-710942000) | bad
        h.send(h.gcs.mission_item_int_encode(1, 1, 0, it["frame"], it["command"], 2, 0, 0, 0, 0, 0, it["x"], it["y"],
                                             0, 0))
        assert [m.type for m in h.out("MISSION_ACK")] == [result]
    assert h.veh.poll() == []


def test_a_guided_mode_item_during_an_upload_leaves_the_upload_alone(h: Harness) -> None:
    """current = 2 is looked at first, as in ArduPilot: a go-to carrying the seq the upload expects is no upload item."""
    h.send(h.gcs.mission_count_encode(1, 1, 2, 0))
    h.send(h.item(0))
    h.out()
    h.send(h.gcs.mission_item_int_encode(1, 1, 1, mavlink2.MAV_FRAME_GLOBAL_INT, 16, 2, 0, 0, 0, 0, 0, 423602000,
                                         -710942000, 0, 0))
    (goal,) = h.decide()
    assert goal.guided_only
    assert [m.type for m in h.out("MISSION_ACK")] == [mavlink2.MAV_MISSION_ACCEPTED]
    h.send(h.item(1))
    (ack,) = h.out("MISSION_ACK")
    assert ack.type == mavlink2.MAV_MISSION_ACCEPTED
    (mission,) = h.veh.poll()
    assert isinstance(mission, MissionCommand) and len(mission.items) == 2


def test_long_status_text_is_chunked(h: Harness) -> None:
    text = "x" * 120
    h.veh.send_status_text(text)
    chunks = h.out("STATUSTEXT")
    assert [c.chunk_seq for c in chunks] == [0, 1, 2] and len({c.id for c in chunks}) == 1 and chunks[0].id > 0
    assert "".join(c.text for c in chunks) == text
    h.veh.send_status_text("y" * 100)           # fills two fields: an empty third ends it (ArduPilot's send_textv)
    chunks = h.out("STATUSTEXT")
    assert [(c.chunk_seq, c.text) for c in chunks] == [(0, "y" * 50), (1, "y" * 50), (2, "")]


def test_each_status_transition_of_a_telemetry_is_said_in_order_and_dropped_ones_are_counted(h: Harness) -> None:
    """Every (text, severity) a telemetry message carries is one STATUSTEXT, in order (a long one chunked); none is
    repeated by the next telemetry; when the loop dropped older transitions since its last telemetry, a WARNING says
    how many before them."""
    long = "thruster_fault OVERTEMP (code 1) -> zero_thrust; gcs_lost -> hold; hold impossible"
    h.veh.send_telemetry(Telemetry(h.clock.now_ns(), 0, 0, 0, status_texts=(
        StatusText("gcs_lost -> hold", Severity.WARNING), StatusText(long, Severity.CRITICAL),
        StatusText("failsafe cleared: gcs_lost"))))
    msgs = h.out("STATUSTEXT")
    assert [(m.severity, m.chunk_seq) for m in msgs] == [(4, 0), (2, 0), (2, 1), (6, 0)]
    assert msgs[0].text == "gcs_lost -> hold" and msgs[1].text + msgs[2].text == long
    assert msgs[3].text == "failsafe cleared: gcs_lost"
    h.veh.send_telemetry(Telemetry(h.clock.now_ns(), 0, 0, 0))
    assert h.out("STATUSTEXT") == []
    h.veh.send_telemetry(Telemetry(h.clock.now_ns(), 0, 0, 0, status_texts_dropped=3,
                                   status_texts=(StatusText("gcs_lost -> hold", Severity.WARNING),)))
    assert [(m.severity, m.text) for m in h.out("STATUSTEXT")] == [
        (4, "3 older failsafe texts not sent (too many)"), (4, "gcs_lost -> hold")]
    h.veh.send_telemetry(Telemetry(h.clock.now_ns(), 0, 0, 0, status_texts_dropped=3))    # none dropped since
    assert h.out("STATUSTEXT") == []


def test_heartbeat_and_sys_status_on_the_configured_period(h: Harness) -> None:
    h.veh.send_telemetry(Telemetry(h.clock.now_ns(), 0, 0, 0, mode=VehicleMode.GUIDED, armed=False,
                                   battery_v=12.6))
    h.out()
    beats = 0
    for _ in range(50):  # 5 s in 0.1 s steps at 1 Hz
        h.clock.advance_ns(100_000_000)
        h.veh._tick(h.clock.now_ns())
        beats += len(h.out("HEARTBEAT"))
    assert beats == 5
    h.veh._next_heartbeat_ns = 0
    h.veh._tick(h.clock.now_ns())
    out = h.out()
    hb = next(m for m in out if m.get_type() == "HEARTBEAT")
    ss = next(m for m in out if m.get_type() == "SYS_STATUS")
    assert hb.custom_mode == VehicleMode.GUIDED and hb.base_mode & mavlink2.MAV_MODE_FLAG_GUIDED_ENABLED
    assert ss.voltage_battery == 12600


def test_a_heartbeat_built_while_the_loop_reports_carries_one_mode_and_one_armed_state(
        h: Harness, monkeypatch: pytest.MonkeyPatch) -> None:
    """The rx thread's heartbeat races the loop thread's send_telemetry: here the loop's report (armed, AUTO) lands
    while the heartbeat is being built (inside its system_status).  It read self.mode and self.armed field by field,
    so one HEARTBEAT said custom_mode AUTO with neither AUTO_ENABLED nor SAFETY_ARMED in base_mode; it is now the
    state before the report, whole."""
    import drivers.mavlink_vehicle as vehicle_mod

    real = vehicle_mod.system_status
    reported: list[bool] = []

    def loop_reports_meanwhile(tel, armed, stalled):
        if not reported:
            reported.append(True)
            h.veh.send_telemetry(Telemetry(h.clock.now_ns(), 0, 0, 0, mode=VehicleMode.AUTO, armed=True))
        return real(tel, armed, stalled)

    h.veh.send_telemetry(Telemetry(h.clock.now_ns(), 0, 0, 0, mode=VehicleMode.HOLD, armed=False))
    h.out()
    monkeypatch.setattr(vehicle_mod, "system_status", loop_reports_meanwhile)
    h.veh.send_heartbeat()
    (hb,) = h.out("HEARTBEAT")
    assert reported
    assert (hb.custom_mode, hb.base_mode & mavlink2.MAV_MODE_FLAG_AUTO_ENABLED,
            hb.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED, hb.system_status) == (
        VehicleMode.HOLD, 0, 0, mavlink2.MAV_STATE_STANDBY)
    h.veh.send_heartbeat()                  # the next one: the report, whole
    (hb,) = h.out("HEARTBEAT")
    assert hb.custom_mode == VehicleMode.AUTO and hb.base_mode & mavlink2.MAV_MODE_FLAG_AUTO_ENABLED
    assert hb.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED and hb.system_status == mavlink2.MAV_STATE_ACTIVE


def test_odometry_with_world_frame_velocity_is_rotated_into_the_body(h: Harness) -> None:
    psi = math.radians(90.0)
    m = h.gcs.odometry_encode(1, mavlink2.MAV_FRAME_LOCAL_NED, mavlink2.MAV_FRAME_LOCAL_NED, 0, 0, 0,
                              quaternion_from_yaw(psi), 0.0, 0.5, 0, 0, 0, 0, NAN21, NAN21)
    s = odometry_to_nav(m, 1)
    assert (s.u_mps, s.v_mps) == pytest.approx((0.5, 0.0), abs=1e-6)  # moving east while heading east


def test_scripted_mavutil_gcs_detects_arms_and_uploads(monkeypatch: pytest.MonkeyPatch) -> None:
    """A plain pymavlink (mavutil) GCS, as operators script it, against the vehicle link over UDP."""
    from pymavlink import mavutil

    monkeypatch.setenv("MAVLINK20", "1")
    port = free_udp_port()
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190,
                                     dialect="common")
    clock = MonotonicClock()
    ep = MavEndpoint(UdpTransport("udpout", "127.0.0.1", port), clock, 1, 1, "veh")
    veh = MavlinkVehicleLink(ep, clock, VehicleOptions(ORIGIN, heartbeat_period_ns=200_000_000))
    ep.start()
    try:
        hb = gcs.wait_heartbeat(timeout=3)
        assert hb is not None and gcs.target_system == 1 and hb.type == mavlink2.MAV_TYPE_SURFACE_BOAT
        gcs.mav.command_long_send(1, 1, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        got: list = []
        wait_until(lambda: got.extend(veh.poll()) or got)
        assert got[0].arm is True
        veh.command_result(got[0], None)             # the loop armed: now the ack
        ack = gcs.recv_match(type="COMMAND_ACK", blocking=True, timeout=3)
        assert ack is not None and ack.result == mavlink2.MAV_RESULT_ACCEPTED
        veh.send_telemetry(Telemetry(clock.now_ns(), 0, 0, 0, mode=VehicleMode.HOLD, armed=True))
        hb = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=3,
                            condition="HEARTBEAT.base_mode & 128")
        assert hb is not None and gcs.motors_armed()
        gcs.mav.mission_count_send(1, 1, 1, 0)
        req = gcs.recv_match(type="MISSION_REQUEST_INT", blocking=True, timeout=3)
        assert req is not None and req.seq == 0
        gcs.mav.mission_item_int_send(1, 1, 0, mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 16, 1, 1, 0, 1, 0, 0,
                                      423611000, -710942000, 0, 0)
        mack = gcs.recv_match(type="MISSION_ACK", blocking=True, timeout=3)
        assert mack is not None and mack.type == mavlink2.MAV_MISSION_ACCEPTED
        got.clear()
        wait_until(lambda: got.extend(veh.poll()) or got)
        assert got[0].items[0].x_m == pytest.approx(111.32, abs=0.05)
    finally:
        veh.close()
        gcs.close()


def test_heartbeat_turns_critical_when_the_loop_stops_reporting(h: Harness) -> None:
    h.veh.send_telemetry(Telemetry(h.clock.now_ns(), 0, 0, 0, armed=True))
    h.veh._tick(h.clock.now_ns())
    assert h.out("HEARTBEAT")[0].system_status == mavlink2.MAV_STATE_ACTIVE
    h.clock.advance_ns(2_100_000_000)
    h.veh._tick(h.clock.now_ns())
    assert h.out("HEARTBEAT")[0].system_status == mavlink2.MAV_STATE_CRITICAL
    h.veh.send_telemetry(Telemetry(h.clock.now_ns(), 0, 0, 0, armed=True))
    h.clock.advance_ns(1_000_000_000)
    h.veh._tick(h.clock.now_ns())
    assert h.out("HEARTBEAT")[0].system_status == mavlink2.MAV_STATE_ACTIVE


def test_refused_packets_are_reported_to_the_operator_at_most_every_10_s(h: Harness) -> None:
    h.ep.mav.sig_rejects.update({"unsigned": 3, "bad_signature": 1})
    h.veh._tick(h.clock.now_ns())
    (txt,) = h.out("STATUSTEXT")
    assert txt.severity == mavlink2.MAV_SEVERITY_WARNING
    assert txt.text == "link rejected 1 bad_signature, 3 unsigned"
    h.ep.mav.sig_rejects.update({"unsigned": 2})
    h.clock.advance_ns(5_000_000_000)
    h.veh._tick(h.clock.now_ns())
    assert h.out("STATUSTEXT") == []
    h.clock.advance_ns(5_000_000_000)
    h.veh._tick(h.clock.now_ns())
    assert h.out("STATUSTEXT")[0].text == "link rejected 2 unsigned"
    h.clock.advance_ns(20_000_000_000)
    h.veh._tick(h.clock.now_ns())
    assert h.out("STATUSTEXT") == []  # nothing new


def test_an_empty_parameter_table_still_answers_with_the_system_id() -> None:
    clock = SimClock()
    tr = MemTransport()
    ep = MavEndpoint(tr, clock, 7, 1, "veh")
    MavlinkVehicleLink(ep, clock, VehicleOptions(ORIGIN))
    gcs, dec = SafeMAVLink(None, 255, 190), SafeMAVLink(None, 255, 190)
    ep.feed(gcs.param_request_list_encode(7, 1).pack(gcs), 0)
    (pv,) = [m for b in tr.out for m in dec.parse_buffer(b) or [] if m.get_type() == "PARAM_VALUE"]
    assert (pv.param_id, pv.param_value, pv.param_count) == ("SYSID_THISMAV", 7.0, 1)


def test_gcs_liveness_is_its_heartbeat_once_one_was_seen(h: Harness) -> None:
    """gcs_lost used any traffic: a ground station whose heartbeat stopped while a script kept polling a parameter
    was never lost (docs/onboard.md: 'no ground-station heartbeat for gcs_lost_s').  Before any heartbeat, any
    valid message keeps the link alive (a heartbeat-less script)."""
    h.send(h.gcs.param_request_read_encode(1, 1, b"A", -1))
    st = h.veh.stats()
    assert st.last_heartbeat_ns is None and st.liveness_ns == st.last_rx_ns == h.clock.now_ns()
    h.send(h.gcs.heartbeat_encode(mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, 0))
    t_hb = h.clock.now_ns()
    h.clock.advance_ns(3_000_000_000)
    h.send(h.gcs.param_request_read_encode(1, 1, b"A", -1))
    st = h.veh.stats()
    assert st.last_rx_ns == h.clock.now_ns() and st.liveness_ns == st.last_heartbeat_ns == t_hb


def test_do_reposition_with_a_ground_speed_when_the_vessels_is_not_known_is_denied(h: Harness) -> None:
    """No VehicleOptions.speed_mps (open_gcs_link takes it from the WP_SPEED param): only the default (param1 <= 0) is
    flown."""
    lat, lon = 423601000, -710942000
    for speed, result in ((0.5, mavlink2.MAV_RESULT_DENIED), (-1.0, None)):
        h.send(h.gcs.command_int_encode(1, 1, mavlink2.MAV_FRAME_GLOBAL_INT, mavlink2.MAV_CMD_DO_REPOSITION, 0, 0,
                                        speed, 0, 0, 0, lat, lon, 0))
        out = h.out()
        assert [a.result for a in out if a.get_type() == "COMMAND_ACK"] == ([] if result is None else [result])
        assert "".join(m.text for m in out if m.get_type() == "STATUSTEXT") == (
            "" if result is None else "DO_REPOSITION refused: ground speed 0.5 m/s not supported (param1 -1 for the "
                                      "default)")
    assert [type(c) for c in h.veh.poll()] == [GoalCommand]
