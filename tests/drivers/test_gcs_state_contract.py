"""GroundStationLink and StateSource contracts, run against every implementation (UDP, signed UDP, serial pty,
ODOMETRY on a separate navigation link)."""

from __future__ import annotations

import math

import pytest
from _drv_common import ORIGIN, wait_until
from _drv_loop import ModeDecisions
from _drv_vehicle import VehicleRig
from pymavlink.dialects.v20 import common as mavlink2

from autopilot.messages import (
    ArmCommand,
    GnssFix,
    GoalCommand,
    HeadingMeasurement,
    MissionCommand,
    MissionSetCurrent,
    Refusal,
    RefusalKind,
    SetModeCommand,
    StatusText,
    Telemetry,
    VehicleMode,
    YawRateMeasurement,
)
from autopilot.ports import GroundStationLink, StateSource

ACCEPTED = mavlink2.MAV_RESULT_ACCEPTED


def _poll_until(rig: VehicleRig, n: int = 1, timeout_s: float = 2.0) -> list:
    got: list = []
    take = rig.loop.take if rig.loop is not None else rig.vehicle.poll
    wait_until(lambda: got.extend(take()) or len(got) >= n, timeout_s)
    return got


# ---- GroundStationLink -------------------------------------------------------------------------


def test_vehicle_implements_the_port(vehicle: VehicleRig) -> None:
    assert isinstance(vehicle.vehicle, GroundStationLink)
    assert vehicle.vehicle.poll() == []


def test_heartbeat_is_a_surface_boat_carrying_mode_and_armed(vehicle: VehicleRig) -> None:
    hb = vehicle.peer.wait("HEARTBEAT", 2.0)
    assert (hb.type, hb.autopilot) == (mavlink2.MAV_TYPE_SURFACE_BOAT, mavlink2.MAV_AUTOPILOT_GENERIC)
    assert hb.custom_mode == VehicleMode.HOLD and not hb.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
    vehicle.vehicle.send_telemetry(Telemetry(vehicle.clock.now_ns(), 0.0, 0.0, 0.0, mode=VehicleMode.AUTO,
                                             armed=True))
    hb = vehicle.peer.wait("HEARTBEAT", 2.0, pred=lambda m: m.custom_mode == VehicleMode.AUTO)
    assert hb is not None and hb.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.system_status == mavlink2.MAV_STATE_ACTIVE
    assert vehicle.peer.wait("SYS_STATUS", 2.0) is not None


def test_a_failsafe_that_stops_the_vessel_is_critical_with_its_sensor_bit_unhealthy(vehicle: VehicleRig) -> None:
    """drivers/mavlink_health.py over every transport: SYS_STATUS health and HEARTBEAT state from the telemetry."""
    motors = mavlink2.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    vehicle.vehicle.send_telemetry(Telemetry(vehicle.clock.now_ns(), 0.0, 0.0, 0.0, armed=True,
                                             failsafes=("thruster_fault",), failsafe_action="zero_thrust",
                                             prearm_ok=False))
    hb = vehicle.peer.wait("HEARTBEAT", 2.0, pred=lambda m: m.system_status == mavlink2.MAV_STATE_CRITICAL)
    assert hb is not None and hb.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
    ss = vehicle.peer.wait("SYS_STATUS", 2.0)
    assert ss is not None and ss.onboard_control_sensors_present & motors
    assert ss.onboard_control_sensors_health == ss.onboard_control_sensors_present & ~motors


def test_arm_disarm_are_acknowledged_and_queued(vehicle: VehicleRig) -> None:
    vehicle.decide()
    assert vehicle.peer.arm(True) == ACCEPTED
    assert vehicle.peer.arm(False) == ACCEPTED
    assert vehicle.peer.arm(True, force=True) == ACCEPTED
    cmds = _poll_until(vehicle, 3)
    assert [(c.arm, c.force) for c in cmds] == [(True, False), (False, False), (True, True)]
    assert all(isinstance(c, ArmCommand) and c.t_ns <= vehicle.clock.now_ns() for c in cmds)


def test_mode_change_is_acknowledged_and_bad_modes_denied(vehicle: VehicleRig) -> None:
    vehicle.decide()
    assert vehicle.peer.set_mode(VehicleMode.GUIDED) == ACCEPTED
    assert vehicle.peer.set_mode(77) == mavlink2.MAV_RESULT_DENIED
    cmds = _poll_until(vehicle, 1)
    assert cmds == [SetModeCommand(cmds[0].t_ns, VehicleMode.GUIDED)]


def test_a_request_the_loop_refuses_is_failed_with_its_reason_as_status_text(vehicle: VehicleRig) -> None:
    """ACCEPTED on receipt told a ground station that a refused AUTO or ARM had been carried out (MAVLink: ACCEPTED
    means executed; ArduPilot answers FAILED with "PreArm: ..." text); nothing said why."""
    vehicle.decide(lambda cmd: Refusal(RefusalKind.MODE, "AUTO refused: AUTO needs the vessel armed")
                   if isinstance(cmd, SetModeCommand) and cmd.mode is VehicleMode.AUTO else None)
    assert vehicle.peer.set_mode(VehicleMode.AUTO) == mavlink2.MAV_RESULT_FAILED
    texts = wait_until(lambda: [m.text for m in vehicle.peer.received("STATUSTEXT") if "AUTO refused" in m.text])
    assert texts == ["AUTO refused: AUTO needs the vessel armed"]
    assert vehicle.peer.set_mode(VehicleMode.HOLD) == ACCEPTED
    assert vehicle.peer.arm(True) == ACCEPTED


def test_a_request_nobody_decides_on_is_not_acknowledged(vehicle: VehicleRig) -> None:
    """Without a loop deciding (stalled or not started) an arming request gets no ack: the GCS retries or says
    the vehicle did not answer, rather than showing a command as done."""
    assert vehicle.peer.command_long(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, [1.0], timeout_s=0.5) is None
    assert [type(c) for c in vehicle.vehicle.poll()] == [ArmCommand]


def test_unknown_command_is_unsupported(vehicle: VehicleRig) -> None:
    assert vehicle.peer.command_long(31010, [1, 2, 3]) == mavlink2.MAV_RESULT_UNSUPPORTED
    assert vehicle.peer.command_long(mavlink2.MAV_CMD_NAV_TAKEOFF) == mavlink2.MAV_RESULT_UNSUPPORTED
    assert vehicle.vehicle.poll() == []


def test_mission_upload_then_download_round_trips(vehicle: VehicleRig) -> None:
    wps = [(ORIGIN.lat_deg + 1e-4, ORIGIN.lon_deg), (ORIGIN.lat_deg + 1e-4, ORIGIN.lon_deg + 2e-4),
           (ORIGIN.lat_deg, ORIGIN.lon_deg + 2e-4)]
    assert vehicle.peer.upload_mission(wps) == mavlink2.MAV_MISSION_ACCEPTED
    (mission,) = _poll_until(vehicle, 1)
    assert isinstance(mission, MissionCommand) and [i.seq for i in mission.items] == [0, 1, 2]
    assert mission.items[0].x_m == pytest.approx(11.132, abs=0.01) and mission.items[0].y_m == pytest.approx(0)
    assert mission.items[1].y_m == pytest.approx(2e-4 * math.pi / 180 * 6378137 * math.cos(math.radians(42.3601)),
                                                 abs=0.01)
    assert mission.items[0].acceptance_radius_m == 1.0
    items = vehicle.peer.download_mission()
    assert [(i.x, i.y) for i in items] == [(round(a * 1e7), round(b * 1e7)) for a, b in wps]


def test_set_mission_current_is_queued_for_an_item_of_the_mission_and_denied_otherwise(vehicle: VehicleRig) -> None:
    """MAV_CMD_DO_SET_MISSION_CURRENT (COMMAND_LONG) and the older MISSION_SET_CURRENT message: "go to waypoint N"
    for an item of the uploaded mission; an item it does not have is denied (the command) or counted (the message)."""
    peer = vehicle.peer
    assert peer.set_mission_current(0) == mavlink2.MAV_RESULT_DENIED       # no mission yet
    wps = [(ORIGIN.lat_deg + 1e-4, ORIGIN.lon_deg), (ORIGIN.lat_deg + 1e-4, ORIGIN.lon_deg + 2e-4)]
    assert peer.upload_mission(wps) == mavlink2.MAV_MISSION_ACCEPTED
    assert isinstance(_poll_until(vehicle, 1)[0], MissionCommand)
    assert peer.set_mission_current(1) == mavlink2.MAV_RESULT_ACCEPTED
    assert peer.set_mission_current(2) == mavlink2.MAV_RESULT_DENIED
    assert peer.set_mission_current(-1) == mavlink2.MAV_RESULT_DENIED
    peer.ep.send(peer.ep.mav.mission_set_current_encode(peer.target[0], peer.target[1], 0))
    peer.ep.send(peer.ep.mav.mission_set_current_encode(peer.target[0], peer.target[1], 7))
    got = _poll_until(vehicle, 2)
    assert [type(c) for c in got] == [MissionSetCurrent, MissionSetCurrent] and [c.seq for c in got] == [1, 0]
    # every refusal is counted: the three denied commands and the message for item 7
    st = wait_until(lambda: (s := vehicle.vehicle.stats()).rejected.get("mission_seq", 0) >= 4 and s, 2.0)
    assert st and st.rejected["mission_seq"] == 4


def test_position_target_is_a_guided_goal_echoed_when_taken(vehicle: VehicleRig) -> None:
    """SET_POSITION_TARGET_LOCAL_NED is a guided-only goal (Rover ignores it outside GUIDED); with no ack in MAVLink,
    the echo tells the sender it was taken, and a refused one is counted (it was echoed and taken in any mode)."""
    decisions = ModeDecisions(VehicleMode.HOLD)
    vehicle.decide(decisions)
    assert vehicle.peer.goto_local(1.0, 2.0, timeout_s=0.5) is None       # in HOLD: refused, not echoed
    (refused,) = _poll_until(vehicle, 1)
    assert isinstance(refused, GoalCommand) and refused.guided_only
    assert wait_until(lambda: vehicle.vehicle.stats().rejected.get("position_target_not_guided") == 1)
    decisions.mode = VehicleMode.GUIDED
    echo = vehicle.peer.goto_local(12.5, -3.25, yaw_rad=0.5)
    assert echo is not None and (echo.x, echo.y) == (12.5, -3.25)
    (goal,) = _poll_until(vehicle, 1)
    assert isinstance(goal, GoalCommand) and (goal.x_m, goal.y_m) == (12.5, -3.25) and goal.guided_only
    assert goal.heading_rad == pytest.approx(0.5)
    assert goal.request == "SET_POSITION_TARGET_LOCAL_NED"


def test_param_list_is_answered(vehicle: VehicleRig) -> None:
    params = vehicle.peer.params()
    assert params["MAX_THRUST_N"] == 8.0 and params["CRUISE_SPD"] == pytest.approx(0.15)
    assert len(params) == 3


def test_telemetry_reaches_the_gcs_in_standard_messages(vehicle: VehicleRig) -> None:
    since = vehicle.peer.mark()
    tel = Telemetry(vehicle.clock.now_ns(), x_m=10.0, y_m=-5.0, heading_rad=math.radians(90.0), u_mps=0.2,
                    mode=VehicleMode.AUTO, armed=True, p_hit=0.0125, plan_duration_s=42.5, plan="c(cw)c(aw)",
                    status_texts=(StatusText("replanned"),), mission_seq=1, reached_seq=0)
    vehicle.vehicle.send_telemetry(tel)
    peer = vehicle.peer
    gpi = peer.wait("GLOBAL_POSITION_INT", 2.0, since)
    lat, lon = ORIGIN.to_latlon(10.0, -5.0)
    assert (gpi.lat, gpi.lon) == (round(lat * 1e7), round(lon * 1e7))
    assert gpi.hdg == 9000 and gpi.vy == 20  # 0.2 m/s east when heading east
    lpn = peer.wait("LOCAL_POSITION_NED", 2.0, since)
    assert (lpn.x, lpn.y) == (10.0, -5.0) and lpn.vy == pytest.approx(0.2)
    att = peer.wait("ATTITUDE", 2.0, since)
    assert att.yaw == pytest.approx(math.pi / 2)
    nvf = {m.name: m.value for m in wait_until(lambda: len(peer.received("NAMED_VALUE_FLOAT", since)) >= 2
                                               and peer.received("NAMED_VALUE_FLOAT", since))}
    assert nvf["P_HIT"] == pytest.approx(0.0125) and nvf["PLAN_T"] == pytest.approx(42.5)
    texts = wait_until(lambda: len(peer.received("STATUSTEXT", since)) >= 2 and peer.received("STATUSTEXT", since))
    assert {t.text for t in texts} == {"replanned", "PLAN c(cw)c(aw)"}
    assert peer.wait("MISSION_CURRENT", 2.0, since).seq == 1
    assert peer.wait("MISSION_ITEM_REACHED", 2.0, since).seq == 0
    peer.heartbeat()
    st = wait_until(lambda: (s := vehicle.vehicle.stats()).rx > 0 and s, 2.0)
    assert st and st.tx > 5 and st.rejected_total == 0
    assert vehicle.vehicle.gcs_last_heartbeat_ns == st.last_rx_ns


# ---- StateSource --------------------------------------------------------------------------------

COV = [[(0.01 * (k + 1) if k == j else 0.0) for j in range(6)] for k in range(6)]


def test_state_source_implements_the_port(nav_rig: VehicleRig) -> None:
    assert isinstance(nav_rig.source, StateSource)
    assert nav_rig.source.latest() is None and nav_rig.source.sensors() == []


def test_odometry_becomes_a_timestamped_nav_state_with_covariance(nav_rig: VehicleRig) -> None:
    t0 = nav_rig.clock.now_ns()
    nav_rig.nav_peer.send_odometry(3.0, -4.0, math.radians(-30.0), 0.25, -0.05, 0.02, covariance=COV,
                                   time_usec=123456, reset_counter=2)
    s = wait_until(nav_rig.source.latest, 2.0)
    assert s is not None
    assert (s.x_m, s.y_m) == (3.0, -4.0)
    assert s.heading_rad == pytest.approx(math.radians(-30.0), abs=1e-6)
    assert (s.u_mps, s.v_mps, s.r_radps) == pytest.approx((0.25, -0.05, 0.02), abs=1e-6)
    assert s.covariance is not None
    assert [s.covariance[k][k] for k in range(6)] == pytest.approx([0.01 * (k + 1) for k in range(6)], rel=1e-6)
    assert s.source_time_us == 123456 and s.reset_counter == 2
    assert t0 <= s.t_ns <= nav_rig.clock.now_ns()
    st = nav_rig.source.stats()
    assert st.rx == 1 and st.last_rx_ns == s.t_ns and st.rejected_total == 0


def test_unknown_covariance_is_none(nav_rig: VehicleRig) -> None:
    nav_rig.nav_peer.send_odometry(1.0, 1.0, 0.0)
    s = wait_until(nav_rig.source.latest, 2.0)
    assert s is not None and s.covariance is None


def test_unusable_odometry_is_rejected_counted_and_keeps_the_last_state(nav_rig: VehicleRig) -> None:
    nav_rig.nav_peer.send_odometry(1.0, 2.0, 0.1)
    good = wait_until(nav_rig.source.latest, 2.0)
    mav, ep = nav_rig.nav_peer.ep.mav, nav_rig.nav_peer.ep
    nan21 = [math.nan] + [0.0] * 20
    ep.send(mav.odometry_encode(0, mavlink2.MAV_FRAME_LOCAL_NED, mavlink2.MAV_FRAME_BODY_FRD, math.nan, 0, 0,
                                [1, 0, 0, 0], 0, 0, 0, 0, 0, 0, nan21, nan21))
    ep.send(mav.odometry_encode(0, mavlink2.MAV_FRAME_LOCAL_NED, mavlink2.MAV_FRAME_BODY_FRD, 0, 0, 0,
                                [0.1, 0, 0, 0], 0, 0, 0, 0, 0, 0, nan21, nan21))
    ep.send(mav.odometry_encode(0, mavlink2.MAV_FRAME_GLOBAL, mavlink2.MAV_FRAME_BODY_FRD, 0, 0, 0,
                                [1, 0, 0, 0], 0, 0, 0, 0, 0, 0, nan21, nan21))
    st = wait_until(lambda: (s := nav_rig.source.stats()).rejected_total >= 3 and s, 2.0)
    assert st.rejected == {"non_finite": 1, "bad_quaternion": 1, "odometry_frame": 1}
    assert nav_rig.source.latest() == good


def test_raw_sensors_are_drained_in_order(nav_rig: VehicleRig) -> None:
    mav, ep = nav_rig.nav_peer.ep.mav, nav_rig.nav_peer.ep
    lat, lon = ORIGIN.to_e7(20.0, 10.0)
    ep.send(mav.gps_input_encode(0, 0, 0, 0, 0, 3, lat, lon, 0, 1, 1, 0, 0, 0, 0, 0.5, 1, 10))
    ep.send(mav.attitude_encode(0, 0, 0, 1.25, 0, 0, -0.1))
    got: list = []
    wait_until(lambda: got.extend(nav_rig.source.sensors()) or len(got) >= 3, 2.0)
    assert [type(g) for g in got] == [GnssFix, HeadingMeasurement, YawRateMeasurement]
    assert (got[0].x_m, got[0].y_m) == pytest.approx((20.0, 10.0), abs=0.02)
    assert got[0].horizontal_sd_m == 0.5
    assert got[1].heading_rad == pytest.approx(1.25) and got[2].r_radps == pytest.approx(-0.1)
    assert nav_rig.source.sensors() == []


def test_udpin_replies_only_to_senders_of_valid_mavlink() -> None:
    """Any datagram, one junk byte, made its sender a reply peer (8 at most, oldest evicted): junk from 8 sockets
    pushed the real ground station out and halved its telemetry."""
    import socket

    from autopilot.clock import MonotonicClock
    from drivers.mavlink_core import MavEndpoint, UdpTransport
    from drivers.mavlink_gcs import MavlinkPeer

    clock = MonotonicClock()
    tr = UdpTransport("udpin", "127.0.0.1", 0)
    ep = MavEndpoint(tr, clock, 1, 1, "veh")
    ep.start()
    junk = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(3)]
    gcs_ep = MavEndpoint(UdpTransport("udpout", "127.0.0.1", tr.local_port), clock, 255, 190, "gcs")
    gcs_ep.start()
    try:
        for s in junk:
            s.sendto(b"x", ("127.0.0.1", tr.local_port))
        wait_until(lambda: ep.stats().rejected_total >= 3 or None)
        assert tr.peers == []
        MavlinkPeer(gcs_ep, clock).heartbeat()
        assert wait_until(lambda: tr.peers or None) == [("127.0.0.1", gcs_ep.transport.local_port)]
    finally:
        for s in junk:
            s.close()
        gcs_ep.close()
        ep.close()
