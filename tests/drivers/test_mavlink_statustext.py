"""Long STATUSTEXT over real MAVLink/UDP on 127.0.0.1, read by a plain pymavlink (mavutil) ground station that joins
the chunks as the MAVLink 2 spec says (_drv_mavutil.MavutilGcs.status_text): a text longer than the 50-byte field
goes out as chunks with one non-zero id and chunk_seq 0, 1, ..., every field but the last full, the last ended by a
NUL, an empty one when the text fills its fields exactly (as ArduPilot's GCS::send_textv).  A text of exactly 100
bytes ended on a full field: a ground station could not tell it was complete."""

from __future__ import annotations

import threading
from collections.abc import Iterator

import pytest
from _drv_mavutil import MavutilGcs
from _drv_vehicle import udpin_vehicle_and_gcs

from autopilot.messages import Severity
from drivers.mavlink_vehicle import STATUSTEXT_MAX_CHUNKS, MavlinkVehicleLink


@pytest.fixture
def rig(monkeypatch: pytest.MonkeyPatch) -> Iterator[tuple[MavlinkVehicleLink, MavutilGcs]]:
    monkeypatch.setenv("MAVLINK20", "1")
    with udpin_vehicle_and_gcs() as rig:
        yield rig


def _sent(vehicle: MavlinkVehicleLink, gcs: MavutilGcs, text: str) -> tuple[str | None, list]:
    """`text` sent as a WARNING: what the ground station joined, and the STATUSTEXT messages it came in."""
    since = len(gcs.seen)
    vehicle.send_status_text(text, Severity.WARNING)
    got = gcs.status_text(5.0, since=since)
    return got, [m for m in gcs.seen[since:] if m.get_type() == "STATUSTEXT"]


def _fields(msgs: list) -> list[bytes]:
    return [bytes(m._text_raw).split(b"\0", 1)[0] for m in msgs]


@pytest.mark.parametrize(("n", "lengths"), [(50, [50]), (51, [50, 1]), (100, [50, 50, 0]), (137, [50, 50, 37])])
def test_a_long_text_is_chunked_and_joined_whole(rig, n: int, lengths: list[int]) -> None:
    vehicle, gcs = rig
    text = "".join(chr(ord("a") + i % 26) for i in range(n))
    got, msgs = _sent(vehicle, gcs, text)
    assert got == text
    assert [len(f) for f in _fields(msgs)] == lengths
    assert [m.chunk_seq for m in msgs] == list(range(len(lengths)))
    ids = {m.id for m in msgs}
    assert len(ids) == 1 and (ids != {0}) == (n > 50)          # id 0: a text of one field
    assert all(m.severity == Severity.WARNING for m in msgs)


def test_a_character_is_never_split_between_chunks(rig) -> None:
    """Each field decodes on its own (a ground station may show chunks as they come): a two-byte character that
    would straddle the 50-byte boundary starts the next chunk, the field before it padded with a space."""
    vehicle, gcs = rig
    text = "x" * 49 + "\u00e9" + "y" * 10
    got, msgs = _sent(vehicle, gcs, text)
    assert _fields(msgs) == [b"x" * 49 + b" ", "\u00e9".encode() + b"y" * 10]
    assert all(f.decode("utf-8") for f in _fields(msgs))
    assert got == "x" * 49 + " \u00e9" + "y" * 10


def test_a_very_long_text_is_cut_to_its_chunks_and_still_ends(rig) -> None:
    vehicle, gcs = rig
    text = "0123456789" * 100
    got, msgs = _sent(vehicle, gcs, text)
    limit = STATUSTEXT_MAX_CHUNKS * 50 - 1
    assert got == text[:limit] and len(msgs) == STATUSTEXT_MAX_CHUNKS
    assert len(_fields(msgs)[-1]) == 49


def test_texts_from_two_threads_are_each_joined_whole(rig) -> None:
    """The loop's thread (refusals, plans) and the rx thread (link reports) both send texts: each keeps its own id."""
    vehicle, gcs = rig
    texts = [f"{who} text {k:02d} " + who * 100 for who in ("A", "B") for k in range(10)]
    since = len(gcs.seen)
    threads = [threading.Thread(target=lambda mine=mine: [vehicle.send_status_text(t) for t in mine])
               for mine in (texts[:10], texts[10:])]
    for t in threads:
        t.start()
    for t in threads:
        t.join(5.0)
    got = gcs.status_texts(len(texts), 10.0, since=since)
    assert sorted(got) == sorted(texts)
    ids = [m.id for m in gcs.seen if m.get_type() == "STATUSTEXT" and m.chunk_seq == 0]
    assert len(ids) == len(set(ids)) == len(texts)
