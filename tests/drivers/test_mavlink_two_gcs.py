"""Two ground stations on one vessel, over real MAVLink/UDP on 127.0.0.1: plain pymavlink (mavutil) connections with
different source system ids talking to a udpin vehicle link.

A second ground station's MISSION_COUNT during the first one's upload took the upload over: the first one's items
were then counted 'mission_unexpected', and it never got a MISSION_ACK.  As in ArduPilot, the intruder is answered
MAV_MISSION_DENIED and the first upload goes on; after it ends (here: times out) a new upload may start; the uploading
ground station's own new MISSION_COUNT restarts its upload."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from _drv_helpers import ORIGIN, MavutilGcs, udpin_vehicle, wait_until
from pymavlink.dialects.v20 import common as mavlink2

import drivers.mavlink_mission as mission_mod
from autopilot.messages import MissionCommand
from drivers.mavlink_vehicle import MavlinkVehicleLink

GLOBAL = mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
ACCEPTED, DENIED = mavlink2.MAV_MISSION_ACCEPTED, mavlink2.MAV_MISSION_DENIED


class Two:
    def __init__(self, vehicle: MavlinkVehicleLink, a: MavutilGcs, b: MavutilGcs) -> None:
        self.vehicle, self.a, self.b = vehicle, a, b


@pytest.fixture
def two(monkeypatch: pytest.MonkeyPatch) -> Iterator[Two]:
    monkeypatch.setenv("MAVLINK20", "1")
    vehicle, port = udpin_vehicle()
    gcs: list[MavutilGcs] = []
    try:
        gcs.append(MavutilGcs(port, 255))
        gcs.append(MavutilGcs(port, 2))
        yield Two(vehicle, gcs[0], gcs[1])
    finally:
        for g in gcs:
            g.close()
        vehicle.close()


def _count(g: MavutilGcs, n: int) -> None:
    g.mav.mission_count_send(1, 1, n, mavlink2.MAV_MISSION_TYPE_MISSION)


def _item(g: MavutilGcs, seq: int, north_m: float) -> None:
    lat, lon = ORIGIN.to_e7(north_m, 0.0)
    g.mav.mission_item_int_send(1, 1, seq, GLOBAL, mavlink2.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 1.0, 0, 0, lat, lon, 0,
                                mavlink2.MAV_MISSION_TYPE_MISSION)


def _request(g: MavutilGcs, seq: int, timeout_s: float = 2.0) -> bool:
    return g.wait("MISSION_REQUEST_INT", timeout_s, lambda m: m.seq == seq) is not None


def _missions(vehicle: MavlinkVehicleLink) -> list[MissionCommand]:
    got: list = []
    wait_until(lambda: got.extend(vehicle.poll()) or got)
    return [c for c in got if isinstance(c, MissionCommand)]


def test_a_second_ground_station_is_denied_while_the_first_uploads(two: Two) -> None:
    a, b = two.a, two.b
    _count(a, 3)
    assert _request(a, 0)
    _item(a, 0, 10.0)
    assert _request(a, 1)
    _count(b, 1)                                       # the intruder
    ack = b.wait("MISSION_ACK", 2.0)
    assert ack is not None and ack.type == DENIED and ack.mission_type == mavlink2.MAV_MISSION_TYPE_MISSION
    _item(a, 1, 20.0)                                  # the first upload goes on where it was
    assert _request(a, 2)
    _item(a, 2, 30.0)
    ack = a.wait("MISSION_ACK", 2.0)
    assert ack is not None and ack.type == ACCEPTED
    (mission,) = _missions(two.vehicle)
    assert [round(i.x_m, 1) for i in mission.items] == [10.0, 20.0, 30.0]
    assert [m.type for m in a.received("MISSION_ACK")] == [ACCEPTED]       # no other ack reached the uploader
    b.wait("MISSION_REQUEST_INT", 0.2)
    assert b.received("MISSION_REQUEST_INT") == [] and [m.type for m in b.received("MISSION_ACK")] == [DENIED]
    st = two.vehicle.stats()
    assert st.rejected.get("mission_denied") == 1 and "mission_unexpected" not in st.rejected
    assert two.vehicle.mission.uploads == 1 and two.vehicle.mission.failed_uploads == 0


def test_after_the_first_upload_times_out_a_second_ground_station_may_upload(
        two: Two, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(mission_mod, "REQUEST_RETRY_NS", 100_000_000)     # (1 s and 5 retries on the boat)
    monkeypatch.setattr(mission_mod, "MAX_RETRIES", 2)
    a, b = two.a, two.b
    _count(a, 2)
    assert _request(a, 0)                              # ... and a falls silent
    _count(b, 1)
    ack = b.wait("MISSION_ACK", 2.0)
    assert ack is not None and ack.type == DENIED
    ack = a.wait("MISSION_ACK", 2.0)                   # a's upload times out
    assert ack is not None and ack.type == mavlink2.MAV_MISSION_OPERATION_CANCELLED
    _count(b, 1)
    assert _request(b, 0)
    _item(b, 0, 5.0)
    ack = b.wait("MISSION_ACK", 2.0)
    assert ack is not None and ack.type == ACCEPTED
    (mission,) = _missions(two.vehicle)
    assert [round(i.x_m, 1) for i in mission.items] == [5.0]
    assert a.received("MISSION_REQUEST_INT")[-1].seq == 0 and len(a.received("MISSION_ACK")) == 1
    assert two.vehicle.stats().rejected.get("mission_denied") == 1


def test_the_uploading_ground_station_may_restart_its_upload(two: Two) -> None:
    """A new MISSION_COUNT from the ground station that is uploading starts its upload over (ArduPilot): the new
    count, from item 0, and nothing of the abandoned upload is kept."""
    a = two.a
    _count(a, 3)
    assert _request(a, 0)
    _item(a, 0, 10.0)
    assert _request(a, 1)
    _count(a, 2)
    assert _request(a, 0)
    _item(a, 0, 7.0)
    assert _request(a, 1)
    _item(a, 1, 8.0)
    ack = a.wait("MISSION_ACK", 2.0)
    assert ack is not None and ack.type == ACCEPTED
    (mission,) = _missions(two.vehicle)
    assert [round(i.x_m, 1) for i in mission.items] == [7.0, 8.0]
    assert [m.type for m in a.received("MISSION_ACK")] == [ACCEPTED]
    assert "mission_denied" not in two.vehicle.stats().rejected
