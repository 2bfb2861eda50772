"""Recorder(inline=True), lockstep simulation's mode: no writer thread, every write handled at once on the
caller's thread, the file a function of the calls and the clock, I/O errors a state as with the thread."""

from __future__ import annotations

import hashlib
import threading
from pathlib import Path

import pytest
from recorder_helpers import read_mcap, read_metadata
from recorder_samples import SampleCycle, sample_cycle

from autopilot.clock import SimClock
from autopilot.recorder import STATUS_TOPIC, THREAD_NAME, Recorder, RecorderState

PERIOD_NS = 20_000_000  # 50 Hz


def _record(path: Path, n: int, **kw) -> Recorder:
    """n cycles of a 50 Hz loop on a sim clock, config metadata queued before start, one attachment."""
    clock = SimClock(start_ns=1_000_000_000)
    rec = Recorder(path, clock, inline=True, **kw)
    rec.register("/cycle", SampleCycle)
    rec.add_config({"loop": {"rate_hz": 50}}, "0.1.0")
    rec.start()
    rec.add_attachment("scenario.toml", "text/plain", b"[start]\n")
    for i in range(n):
        clock.advance_ns(PERIOD_NS)
        assert rec.write("/cycle", sample_cycle(i, clock.now_ns())) is True
    return rec


def test_inline_recording_has_no_thread_and_writes_each_message_at_once(tmp_path: Path):
    before = {t.ident for t in threading.enumerate()}
    rec = _record(tmp_path / "a.mcap", 750)     # 15 s of sim time
    assert not any(t.name == THREAD_NAME for t in threading.enumerate())
    assert {t.ident for t in threading.enumerate()} <= before
    h = rec.health()
    assert h.state is RecorderState.RECORDING and h.queued == 0
    assert h.written == 750 + 15          # every cycle already handed to the writer, and a status per second
    h = rec.close()
    assert h.state is RecorderState.CLOSED and h.dropped == 0 and h.error == ""
    msgs = read_mcap(h.files[0])
    assert [m.data["cycle"] for m in msgs if m.topic == "/cycle"] == list(range(750))
    status = [m for m in msgs if m.topic == STATUS_TOPIC]
    # the status is written by the write() that finds a second of the clock elapsed, before its flush:
    # at 2 s, 3 s, ... of the clock (started at 1 s), each counting the messages before it
    assert [m.log_time_ns for m in status] == [(2 + k) * 1_000_000_000 for k in range(15)]
    assert [m.data["written_count"] for m in status] == [50 * (k + 1) + k for k in range(15)]
    assert all(m.data["queue_depth_count"] == 0 for m in status)
    assert "riskpilot.config" in read_metadata(h.files[0])


def test_the_same_calls_on_the_same_clock_give_the_same_bytes(tmp_path: Path):
    digests = set()
    for name in ("a.mcap", "b.mcap"):
        h = _record(tmp_path / name, 400).close()
        digests.add(hashlib.sha256(Path(h.files[0]).read_bytes()).hexdigest())
    assert len(digests) == 1


def test_inline_rotation_keeps_every_message(tmp_path: Path):
    h = _record(tmp_path, 3000, chunk_size=4096, rotate_bytes=16_000).close()
    assert len(h.files) >= 3
    cycles = [m.data["cycle"] for f in h.files for m in read_mcap(f) if m.topic == "/cycle"]
    assert cycles == list(range(3000))
    assert all("riskpilot.config" in read_metadata(f) for f in h.files)


def test_a_full_disk_stops_inline_logging_at_once_without_raising(tmp_path: Path):
    if not Path("/dev/full").exists():
        pytest.skip("/dev/full is not available")
    clock = SimClock()
    rec = Recorder(tmp_path / "log.mcap", clock, chunk_size=2048, inline=True,
                   opener=lambda p: open("/dev/full", "wb"))  # noqa: SIM115 - a real full device
    rec.register("/cycle", SampleCycle)
    rec.start()
    results = []
    for i in range(400):
        clock.advance_ns(PERIOD_NS)
        results.append(rec.write("/cycle", sample_cycle(i, clock.now_ns())))
    h = rec.health()
    assert h.state is RecorderState.FAILED and h.error.startswith("ENOSPC") and "log.mcap" in h.error
    assert h.write_errors == 1
    # the write() whose flush met the full device still returned True (it was queued); every later one is refused
    first_refused = results.index(False)
    assert not any(results[first_refused:]) and h.dropped_failed == 400 - first_refused
    assert rec.close().state is RecorderState.FAILED


def test_an_unwritable_directory_fails_in_start_without_raising(tmp_path: Path):
    (tmp_path / "plain-file").write_text("not a directory")
    rec = Recorder(tmp_path / "plain-file" / "logs", SimClock(), inline=True)
    rec.register("/cycle", SampleCycle)
    rec.add_metadata("queued before start", {"k": 1})       # never written: counted when the log is closed
    rec.start()
    assert rec.state is RecorderState.FAILED      # at once: there is no thread to wait for
    assert rec.write("/cycle", sample_cycle(0, 0)) is False
    h = rec.close()
    assert h.error.startswith("ENOTDIR") and h.write_errors == 1 and h.dropped_failed == 2 and h.queued == 0
