"""Bad ground-station traffic against the running service (real processes, MAVLink over UDP on 127.0.0.1).

A ground station sends `riskpilot run` a burst of bad datagrams and commands: bytes without a MAVLink
prefix, a frame with a broken checksum, half a frame, an unknown message id, commands for another
vehicle, an unknown mode, a NaN position target, a parameter write, a mission item nobody asked for,
an arm request with a bad parameter and a mission with a NaN waypoint; another node on the CAN bus
sends thruster-status frames of the wrong length and with an unknown fault code, and frames of other
ids.  The service must stay up, answer each command as MAVLink says (DENIED, a MISSION_ACK error),
still take a good mission and arm, and its MCAP log must count every bad frame by reason on
/riskpilot/link/gcs and /riskpilot/link/thruster, as `log summary` reports them.
"""

from __future__ import annotations

import struct
import time
from typing import Any

import can
from _service_helpers import Rig, arm_when_allowed
from pymavlink.dialects.v20 import common as mavlink2

from riskpilot import rig


def _summary(path: Any) -> dict[str, Any]:
    from logs_tools.logfile import LogFile
    from logs_tools.summary import summarise

    with LogFile(path) as log:
        return summarise(log)


def _unknown_msgid_frame(seq: int) -> bytes:
    """A MAVLink 2 frame of message id 0xABCDE (in no dialect), 4 payload bytes, any checksum."""
    msgid = 0xABCDE
    head = struct.pack("<BBBBBBB", 0xFD, 4, 0, 0, seq & 0xFF, 255, 190) + struct.pack("<I", msgid)[:3]
    return head + b"\x01\x02\x03\x04" + b"\x00\x00"


def _send_bad(peer: Any) -> dict[str, int]:
    """Write the bad frames straight onto the GCS socket; the rejections they must cause, by reason."""
    mav, write = peer.ep.mav, peer.ep.transport.write
    sysid, compid = peer.target

    def frame(msg: Any) -> bytes:
        return bytes(msg.pack(mav))

    write(b"hello")                # no MAVLink prefix: pymavlink reports one run of junk bytes as one BAD_DATA
    hb = bytearray(frame(mav.heartbeat_encode(mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, 0)))
    hb[-1] ^= 0x5A                                           # checksum broken
    write(bytes(hb))
    whole = frame(mav.heartbeat_encode(mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, 0))
    write(whole[:7])                                         # half a frame in one datagram
    write(_unknown_msgid_frame(7))
    write(frame(mav.command_long_encode(77, 1, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)))
    write(frame(mav.set_mode_encode(sysid, mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 99)))
    write(frame(mav.set_position_target_local_ned_encode(
        0, sysid, compid, mavlink2.MAV_FRAME_LOCAL_NED, 0b0000_1111_1111_1000, float("nan"), 1.0, 0.0,
        0, 0, 0, 0, 0, 0, 0, 0)))
    write(frame(mav.param_set_encode(sysid, compid, b"RATE_HZ", 5.0, mavlink2.MAV_PARAM_TYPE_REAL32)))
    write(frame(mav.mission_item_int_encode(sysid, compid, 0, mavlink2.MAV_FRAME_LOCAL_NED,
                                            mavlink2.MAV_CMD_NAV_WAYPOINT, 1, 1, 0, 0.2, 0, 0, 6000, 0, 0, 0)))
    return {"bad_prefix": 1, "crc": 1, "truncated": 1, "unknown_msgid": 1, "not_for_us": 1, "bad_mode": 1,
            "non_finite": 1, "param_read_only": 1, "mission_unexpected": 1}


def _send_bad_can(port: int) -> dict[str, int]:
    """Frames from another node on the rig's CAN bus; the rejections the service's thruster link must count."""
    from drivers.can_thruster import ThrusterCodec, checksum

    codec = ThrusterCodec()
    good = {"ThrustN": 1.0, "Rpm": 100, "AzimuthRad": 0.1, "TemperatureC": 30, "Fault": 0, "Enabled": 1,
            "Counter": 0, "Checksum": 0}
    bad_fault = bytearray(codec.status.encode(dict(good, Fault=12), strict=False))   # no such ThrusterFault
    bad_fault[7] = checksum(codec.status_id, bytes(bad_fault))                         # (sealed: only the fault is bad)
    unsealed_ok = bytes(codec.status.encode(good))                                     # Fault=0, Enabled=1, checksum 0
    with can.Bus(interface="remote", channel=f"ws://127.0.0.1:{port}/") as bus:
        bus.send(can.Message(arbitration_id=codec.status_id, data=b"\x01\x02\x03", is_extended_id=False))
        bus.send(can.Message(arbitration_id=codec.status_id, data=bytes(bad_fault), is_extended_id=False))
        bus.send(can.Message(arbitration_id=codec.status_id, data=unsealed_ok, is_extended_id=False))
        bus.send(can.Message(arbitration_id=0x123, data=bytes(8), is_extended_id=False))
        bus.send(can.Message(arbitration_id=codec.status_id, data=bytes(8), is_extended_id=True))
        time.sleep(0.3)
    return {"length": 1, "fault_code": 1, "checksum": 1, "foreign": 2}


def _upload_nan_item(peer: Any) -> int | None:
    """A one-item upload whose item is a float MISSION_ITEM at x = NaN; the MISSION_ACK type (None: no ack)."""
    mav, (sysid, compid) = peer.ep.mav, peer.target
    since = peer.mark()
    peer.ep.send(mav.mission_count_encode(sysid, compid, 1, 0))
    req = peer.wait("MISSION_REQUEST_INT", 3.0, since)
    if req is None:
        return None
    since = peer.mark()
    peer.ep.send(mav.mission_item_encode(sysid, compid, 0, mavlink2.MAV_FRAME_LOCAL_NED, mavlink2.MAV_CMD_NAV_WAYPOINT,
                                         1, 1, 0.0, 0.2, 0.0, float("nan"), float("nan"), 0.0, 0.0))
    ack = peer.wait("MISSION_ACK", 3.0, since)
    return None if ack is None else int(ack.type)


def test_bad_ground_station_frames_are_counted_and_the_service_stays_in_command(hil_rig: Rig):
    svc = hil_rig.service()
    gcs = rig.ScriptedGcs(hil_rig.ports.gcs)
    try:
        assert gcs.peer.wait_vehicle(30.0) is not None, "no heartbeat from the service"
        expected = _send_bad(gcs.peer)
        expected_can = _send_bad_can(hil_rig.ports.can)
        # commands with bad parameters are answered, not dropped
        assert gcs.peer.command_long(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, [7.0]) == mavlink2.MAV_RESULT_DENIED
        assert gcs.peer.set_mode(99) == mavlink2.MAV_RESULT_DENIED
        bad_upload = _upload_nan_item(gcs.peer)
        assert bad_upload is not None and bad_upload != mavlink2.MAV_MISSION_ACCEPTED, bad_upload
        # and it still takes a good mission and arms
        assert gcs.peer.upload_mission([(0.6, 0.0)], frame=mavlink2.MAV_FRAME_LOCAL_NED,
                                       acceptance_radius_m=0.2) == mavlink2.MAV_MISSION_ACCEPTED
        items = gcs.peer.download_mission()
        assert items is not None and len(items) == 1 and items[0].x == 6000
        assert arm_when_allowed(gcs, 10.0) == mavlink2.MAV_RESULT_ACCEPTED
        assert gcs.peer.arm(False) == mavlink2.MAV_RESULT_ACCEPTED
        assert svc.poll() is None, "the service died"
    finally:
        gcs.close()
        rc, _out, err = rig.stop_process(svc)
    assert rc == 0, err
    assert "Traceback" not in err, err
    logs = hil_rig.logs()
    assert len(logs) == 1
    links = _summary(logs[0])["links"]
    assert set(links["topics"]) == {"/riskpilot/link/gcs", "/riskpilot/link/thruster", "/riskpilot/link/state"}
    got = links["topics"]["/riskpilot/link/gcs"]["rejected"]
    assert {k: got.get(k, 0) for k in expected} == expected, got
    assert "handler_error" not in got and "parse_error" not in got, got
    assert links["topics"]["/riskpilot/link/gcs"]["rx"] > 0
    got_can = links["topics"]["/riskpilot/link/thruster"]["rejected"]
    assert got_can == expected_can, got_can
    assert links["topics"]["/riskpilot/link/thruster"]["rx"] > 0          # the simulated thruster's status
    assert links["topics"]["/riskpilot/link/state"]["rx"] > 0          # the simulator's odometry
