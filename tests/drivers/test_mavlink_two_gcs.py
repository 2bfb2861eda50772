"""Two ground stations on one vessel, over real MAVLink/UDP on 127.0.0.1: plain pymavlink (mavutil) connections with
different source system ids talking to a udpin vehicle link.

A second ground station's MISSION_COUNT during the first one's upload took the upload over: the first one's items
were then counted 'mission_unexpected', and it never got a MISSION_ACK.  As in ArduPilot, the intruder is answered
MAV_MISSION_DENIED and the first upload goes on; after it ends (here: times out) a new upload may start; the uploading
ground station's own new MISSION_COUNT restarts its upload.  During an upload a MISSION_CLEAR_ALL is answered ERROR
and a download DENIED (from anyone), and the upload goes on; a MISSION_ITEM that belongs to no upload is answered
(ERROR, DENIED or INVALID_SEQUENCE), as in ArduPilot's MissionItemProtocol."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from _drv_common import ORIGIN, wait_until
from _drv_mavutil import MavutilGcs
from _drv_vehicle import udpin_vehicle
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


def _accepted(gcs: MavutilGcs, two: Two) -> list[list[float]]:
    """`gcs`'s upload is answered ACCEPTED; the x of each item of each mission the vehicle queued since last asked."""
    ack = gcs.wait("MISSION_ACK", 2.0)
    assert ack is not None and ack.type == ACCEPTED
    return [[round(i.x_m, 1) for i in m.items] for m in _missions(two.vehicle)]


def _finish_three(two: Two) -> None:
    """a's 3-item upload (10, 20, 30 m), at item 1, completes: ACCEPTED, and the mission is the three items."""
    a = two.a
    _item(a, 1, 20.0)
    assert _request(a, 2)
    _item(a, 2, 30.0)
    assert _accepted(a, two) == [[10.0, 20.0, 30.0]]


def test_a_second_ground_station_is_denied_while_the_first_uploads(two: Two) -> None:
    a, b = two.a, two.b
    _count(a, 3)
    assert _request(a, 0)
    _item(a, 0, 10.0)
    assert _request(a, 1)
    _count(b, 1)                                       # the intruder
    ack = b.wait("MISSION_ACK", 2.0)
    assert ack is not None and ack.type == DENIED and ack.mission_type == mavlink2.MAV_MISSION_TYPE_MISSION
    _finish_three(two)                                 # the first upload goes on where it was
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
    assert _accepted(b, two) == [[5.0]]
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
    assert _accepted(a, two) == [[7.0, 8.0]]
    assert [m.type for m in a.received("MISSION_ACK")] == [ACCEPTED]
    assert "mission_denied" not in two.vehicle.stats().rejected


ERROR, INVALID_SEQUENCE = mavlink2.MAV_MISSION_ERROR, mavlink2.MAV_MISSION_INVALID_SEQUENCE


def _uploading(two: Two) -> None:
    """a has sent item 0 of a 2-item mission after a first, 1-item mission (at 1 m) was uploaded."""
    a = two.a
    _count(a, 1)
    assert _request(a, 0)
    _item(a, 0, 1.0)
    ack = a.wait("MISSION_ACK", 2.0)
    assert ack is not None and ack.type == ACCEPTED
    _count(a, 2)
    assert _request(a, 0)
    _item(a, 0, 10.0)
    assert _request(a, 1)


def _finish(two: Two) -> None:
    """a's upload goes on where it was and completes, replacing the first mission."""
    _item(two.a, 1, 20.0)
    assert _accepted(two.a, two) == [[1.0], [10.0, 20.0]]
    assert two.vehicle.mission.uploads == 2 and two.vehicle.mission.failed_uploads == 0


def test_a_clear_during_an_upload_is_answered_error_and_the_upload_goes_on(two: Two) -> None:
    """MISSION_CLEAR_ALL during an upload, from the uploader or another ground station, dropped the upload silently
    (the uploader's next item was then unexpected, and it never got a MISSION_ACK).  ArduPilot's MissionItemProtocol
    answers MAV_MISSION_ERROR to whoever asked, clears nothing and keeps receiving."""
    a, b = two.a, two.b
    _uploading(two)
    b.mav.mission_clear_all_send(1, 1, mavlink2.MAV_MISSION_TYPE_MISSION)
    ack = b.wait("MISSION_ACK", 2.0)
    assert ack is not None and ack.type == ERROR and ack.mission_type == mavlink2.MAV_MISSION_TYPE_MISSION
    a.mav.mission_clear_all_send(1, 1, mavlink2.MAV_MISSION_TYPE_MISSION)      # the uploader's own clear, too
    ack = a.wait("MISSION_ACK", 2.0)
    assert ack is not None and ack.type == ERROR
    _finish(two)
    assert [m.type for m in a.received("MISSION_ACK")] == [ACCEPTED, ERROR, ACCEPTED]
    st = two.vehicle.stats()
    assert st.rejected.get("mission_busy") == 2 and "mission_unexpected" not in st.rejected
    b.mav.mission_clear_all_send(1, 1, mavlink2.MAV_MISSION_TYPE_MISSION)      # no upload now: cleared
    ack = b.wait("MISSION_ACK", 2.0)
    assert ack is not None and ack.type == ACCEPTED and two.vehicle.mission.items == []


def test_a_download_during_an_upload_is_denied_and_the_upload_goes_on(two: Two) -> None:
    """A download during an upload was answered with the old mission (about to be replaced).  ArduPilot denies
    MISSION_REQUEST_LIST and MISSION_REQUEST_INT to any ground station, the uploader too, until the upload ends."""
    a, b = two.a, two.b
    _uploading(two)
    b.mav.mission_request_list_send(1, 1, mavlink2.MAV_MISSION_TYPE_MISSION)
    ack = b.wait("MISSION_ACK", 2.0)
    assert ack is not None and ack.type == DENIED
    b.mav.mission_request_int_send(1, 1, 0, mavlink2.MAV_MISSION_TYPE_MISSION)
    ack = b.wait("MISSION_ACK", 2.0)
    assert ack is not None and ack.type == DENIED
    b.mav.mission_request_send(1, 1, 0, mavlink2.MAV_MISSION_TYPE_MISSION)       # (the float request as well)
    ack = b.wait("MISSION_ACK", 2.0)
    assert ack is not None and ack.type == DENIED
    a.mav.mission_request_list_send(1, 1, mavlink2.MAV_MISSION_TYPE_MISSION)
    ack = a.wait("MISSION_ACK", 2.0)
    assert ack is not None and ack.type == DENIED
    assert b.received("MISSION_COUNT") == b.received("MISSION_ITEM_INT") == b.received("MISSION_ITEM") == []
    assert a.received("MISSION_COUNT") == []
    _finish(two)
    assert two.vehicle.stats().rejected.get("mission_busy") == 4
    b.mav.mission_request_list_send(1, 1, mavlink2.MAV_MISSION_TYPE_MISSION)     # after it: the new mission
    count = b.wait("MISSION_COUNT", 2.0)
    assert count is not None and count.count == 2


def test_a_stray_mission_item_is_answered_as_ardupilot_does_and_counted(two: Two) -> None:
    """A MISSION_ITEM(_INT) outside an upload (current 0 or 1) was only counted 'mission_unexpected'; the sender
    heard nothing.  ArduPilot answers: ERROR without an upload in progress; during another's upload INVALID_SEQUENCE
    for a seq the upload does not wait for, else DENIED.  The upload is left alone; the count is kept."""
    a, b = two.a, two.b
    _item(b, 0, 5.0)                                   # no upload at all
    ack = b.wait("MISSION_ACK", 2.0)
    assert ack is not None and ack.type == ERROR
    b.mav.mission_item_send(1, 1, 0, mavlink2.MAV_FRAME_LOCAL_NED, mavlink2.MAV_CMD_NAV_WAYPOINT, 1, 1, 0, 0, 0, 0,
                            5.0, 0.0, 0, mavlink2.MAV_MISSION_TYPE_MISSION)     # the float item, current 1
    ack = b.wait("MISSION_ACK", 2.0)
    assert ack is not None and ack.type == ERROR
    _uploading(two)
    _item(b, 1, 99.0)                                  # the seq a's upload waits for
    ack = b.wait("MISSION_ACK", 2.0)
    assert ack is not None and ack.type == DENIED
    _item(b, 0, 99.0)
    ack = b.wait("MISSION_ACK", 2.0)
    assert ack is not None and ack.type == INVALID_SEQUENCE
    _finish(two)                                       # b's items took no part in it
    assert [m.type for m in a.received("MISSION_ACK")] == [ACCEPTED, ACCEPTED]
    assert two.vehicle.stats().rejected.get("mission_unexpected") == 4


def test_the_uploaders_item_with_another_seq_is_answered_invalid_sequence_and_the_upload_goes_on(
        two: Two, monkeypatch: pytest.MonkeyPatch) -> None:
    """The uploading ground station's item with a seq other than the one requested (one ahead, or a duplicate of the
    last) was counted 'mission_seq' and the requested item asked for again at once, with no word to the sender.
    ArduPilot's MissionItemProtocol answers MISSION_ACK INVALID_SEQUENCE and keeps the upload: the item is not kept,
    and the requested one is still awaited (asked for again only by the retry, here made slow)."""
    monkeypatch.setattr(mission_mod, "REQUEST_RETRY_NS", 60_000_000_000)     # no retry request during the test
    a = two.a
    _count(a, 3)
    assert _request(a, 0)
    _item(a, 0, 10.0)
    assert _request(a, 1)
    _item(a, 2, 99.0)                                  # one ahead
    ack = a.wait("MISSION_ACK", 2.0)
    assert ack is not None and ack.type == INVALID_SEQUENCE and ack.mission_type == mavlink2.MAV_MISSION_TYPE_MISSION
    _item(a, 0, 98.0)                                  # the last item again
    ack = a.wait("MISSION_ACK", 2.0)
    assert ack is not None and ack.type == INVALID_SEQUENCE
    a.wait("MISSION_REQUEST_INT", 0.3)                 # (no request comes: before, one came at once for each)
    assert [m.seq for m in a.received("MISSION_REQUEST_INT")] == [0, 1]
    _finish_three(two)                                 # the upload goes on where it was
    assert [m.type for m in a.received("MISSION_ACK")] == [INVALID_SEQUENCE, INVALID_SEQUENCE, ACCEPTED]
    st = two.vehicle.stats()
    assert st.rejected.get("mission_seq") == 2 and "mission_unexpected" not in st.rejected
    assert two.vehicle.mission.uploads == 1 and two.vehicle.mission.failed_uploads == 0
