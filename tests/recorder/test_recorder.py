"""Recorder behaviour: sim-clock loop read back, never blocking, disk full, rotation, metadata, Foxglove."""

from __future__ import annotations

import errno
import json
import threading
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader
from recorder_helpers import read_mcap, read_metadata
from recorder_samples import GOLDEN, SampleCycle, sample_cycle

from autopilot import foxglove as fx
from autopilot.clock import MonotonicClock, SimClock
from autopilot.recorder import STATUS_TOPIC, THREAD_NAME, Recorder, RecorderError, RecorderState

PERIOD_NS = 20_000_000  # 50 Hz


def _wait_for(pred, timeout_s: float = 5.0) -> bool:
    for _ in range(int(timeout_s / 0.01)):
        if pred():
            return True
        time.sleep(0.01)
    return pred()


def _fake_loop(rec: Recorder, clock: SimClock, n: int, start: int = 0) -> list[int]:
    """A 50 Hz loop on the sim clock: deadline, 'work', record. Returns the log times it saw."""
    times = []
    deadline = clock.now_ns()
    for i in range(start, start + n):
        deadline += PERIOD_NS
        clock.sleep_until_ns(deadline)
        t = clock.now_ns()
        assert rec.write("/cycle", sample_cycle(i, t)) is True
        times.append(t)
    return times


def test_sim_loop_is_read_back_complete_in_order_with_the_clocks_log_times(tmp_path: Path):
    clock = SimClock(start_ns=1_000_000_000)
    rec = Recorder(tmp_path, clock)
    rec.register("/cycle", SampleCycle)
    rec.start()
    assert any(t.name == THREAD_NAME for t in threading.enumerate())
    times = _fake_loop(rec, clock, 750)  # 15 s of sim time
    health = rec.close()
    assert health.state is RecorderState.CLOSED and health.dropped == 0 and health.error == ""
    assert not any(t.name == THREAD_NAME for t in threading.enumerate())
    assert health.files == (str(tmp_path / "riskpilot_0000.mcap"),)
    msgs = [m for m in read_mcap(health.files[0]) if m.topic == "/cycle"]
    assert len(msgs) == 750
    assert [m.data["cycle"] for m in msgs] == list(range(750))
    assert [m.log_time_ns for m in msgs] == times
    assert [m.publish_time_ns for m in msgs] == times  # publish time is the message's own t_ns
    assert [m.sequence for m in msgs] == list(range(750))
    assert msgs[0].schema_name == "riskpilot.SampleCycle" and msgs[0].schema_encoding == "jsonschema"
    assert msgs[5].data["pose"]["x_m"] == pytest.approx(0.05)
    status = [m for m in read_mcap(health.files[0]) if m.topic == STATUS_TOPIC]
    assert status and status[-1].data["dropped_full_count"] == 0
    with open(health.files[0], "rb") as f:
        summary = make_reader(f).get_summary()
    by_name = {s.name: s for s in summary.schemas.values()}
    assert by_name["riskpilot.SampleCycle"].data == (GOLDEN / "SampleCycle.schema.json").read_bytes()
    assert summary.statistics.message_count == 750 + len(status)


def test_log_time_can_be_given_explicitly(tmp_path: Path):
    rec = Recorder(tmp_path / "x.mcap", SimClock(), status_topic=None)
    rec.register("/cycle", SampleCycle)
    rec.start()
    rec.write("/cycle", sample_cycle(0, 5), log_time_ns=123)
    files = rec.close().files
    assert [(m.log_time_ns, m.publish_time_ns) for m in read_mcap(files[0])] == [(123, 5)]


class _StalledFile:
    """A data file whose writes block until released: the writer thread hangs like on a dead disk."""

    def __init__(self, path: str) -> None:
        self.release = threading.Event()
        self.waiting = threading.Event()
        self._f = open(path, "wb")  # noqa: SIM115

    def write(self, b: bytes) -> int:
        self.waiting.set()
        self.release.wait()
        return self._f.write(b)

    def flush(self) -> None:
        self._f.flush()

    def fileno(self) -> int:
        return self._f.fileno()

    def close(self) -> None:
        self._f.close()


def test_write_never_blocks_when_the_writer_is_stalled_and_drops_are_counted(tmp_path: Path):
    stalled: list[_StalledFile] = []

    def opener(path: str) -> _StalledFile:
        stalled.append(_StalledFile(path))
        return stalled[-1]

    clock = SimClock()
    rec = Recorder(tmp_path, clock, queue_size=64, opener=opener)
    rec.register("/cycle", SampleCycle)
    rec.start()
    assert _wait_for(lambda: bool(stalled) and stalled[0].waiting.is_set())
    mono = MonotonicClock()
    took_ns = []
    accepted = 0
    for i in range(2000):
        clock.advance_ns(PERIOD_NS)
        t0 = mono.now_ns()
        accepted += rec.write("/cycle", sample_cycle(i, clock.now_ns()))
        took_ns.append(mono.now_ns() - t0)
    h = rec.health()
    # A blocking write would hang here for ever (the writer never comes back); the bounds below
    # leave room only for the OS preempting this process on a shared 2-core machine.
    slow = sorted(took_ns)[-10:]
    assert sum(t > 1_000_000 for t in took_ns) <= 10, f"slowest write() calls (ns): {slow}"
    assert max(took_ns) < 50_000_000, f"slowest write() calls (ns): {slow}"
    assert sorted(took_ns)[1000] < 100_000  # median well under 0.1 ms
    assert accepted == 64 and h.dropped_full == 2000 - 64 and h.queued == 64
    assert h.state is RecorderState.RECORDING  # a slow disk is not an error, only drops
    stalled[0].release.set()
    h = rec.close()
    cycles = [m.data["cycle"] for m in read_mcap(h.files[0]) if m.topic == "/cycle"]
    assert cycles == list(range(64))
    status = [m.data for m in read_mcap(h.files[0]) if m.topic == STATUS_TOPIC]
    assert status[-1]["dropped_full_count"] == 2000 - 64  # the drops are reported in the log itself


class _FailingFile:
    """Raises OSError(err) on the n-th write, like a disk that fills up or an SD card that dies."""

    def __init__(self, path: str, n: int, err: int) -> None:
        self._f = open(path, "wb")  # noqa: SIM115
        self._n, self._err = n, err

    def write(self, b: bytes) -> int:
        self._n -= 1
        if self._n < 0:
            raise OSError(self._err, __import__("os").strerror(self._err))
        return self._f.write(b)

    def flush(self) -> None:
        self._f.flush()

    def fileno(self) -> int:
        return self._f.fileno()

    def close(self) -> None:
        self._f.close()


@pytest.mark.parametrize(
    "opener, code",
    [
        (lambda p: open("/dev/full", "wb"), "ENOSPC"),  # noqa: SIM115 - a real full device
        (lambda p: _FailingFile(p, 12, errno.EIO), "EIO"),
    ],
    ids=["dev-full-ENOSPC", "EIO"],
)
def test_full_disk_stops_logging_with_a_report_and_write_keeps_returning(tmp_path: Path, opener, code):
    if code == "ENOSPC" and not Path("/dev/full").exists():
        pytest.skip("/dev/full is not available")
    clock = SimClock()
    rec = Recorder(tmp_path / "log.mcap", clock, chunk_size=2048, opener=opener)
    rec.register("/cycle", SampleCycle)
    rec.start()
    results = []
    for i in range(400):  # 8 s at 50 Hz: several flush periods
        clock.advance_ns(PERIOD_NS)
        results.append(rec.write("/cycle", sample_cycle(i, clock.now_ns())))
        if i == 100:
            assert _wait_for(lambda: rec.state is RecorderState.FAILED), rec.health()
    h = rec.health()
    assert h.state is RecorderState.FAILED
    assert h.error.startswith(code) and "log.mcap" in h.error
    assert h.write_errors >= 1
    assert results[-1] is False and h.dropped_failed >= 299  # every write after the failure is refused
    h = rec.close()  # must not raise either
    assert h.state is RecorderState.FAILED


def test_missing_log_directories_are_created(tmp_path: Path):
    rec = Recorder(tmp_path / "a" / "b", SimClock())
    rec.register("/cycle", SampleCycle)
    rec.start()
    rec.write("/cycle", sample_cycle(0, 0))
    h = rec.close()
    assert h.files == (str(tmp_path / "a" / "b" / "riskpilot_0000.mcap"),) and h.written >= 1


def test_unwritable_log_directory_fails_on_the_writer_thread_not_the_caller(tmp_path: Path):
    (tmp_path / "plain-file").write_text("not a directory")
    rec = Recorder(tmp_path / "plain-file" / "logs", SimClock())  # ENOTDIR, even for root
    rec.register("/cycle", SampleCycle)
    rec.start()
    assert _wait_for(lambda: rec.state is RecorderState.FAILED)
    assert rec.write("/cycle", sample_cycle(0, 0)) is False
    h = rec.close()
    assert h.error.startswith("ENOTDIR") and h.write_errors == 1 and h.dropped_failed == 1


def test_rotation_by_size_keeps_every_message_and_each_file_stands_alone(tmp_path: Path):
    clock = SimClock()
    rec = Recorder(tmp_path, clock, chunk_size=4096, rotate_bytes=16_000, queue_size=4000)
    rec.register("/cycle", SampleCycle)
    rec.add_config({"loop": {"rate_hz": 50}}, "0.1.0")
    rec.start()
    _fake_loop(rec, clock, 3000)
    h = rec.close()
    assert len(h.files) >= 3
    assert [Path(f).name for f in h.files] == [f"riskpilot_{i:04d}.mcap" for i in range(len(h.files))]
    cycles = []
    for f in h.files:
        msgs = read_mcap(f)  # each file has its own summary, schema and channel
        with open(f, "rb") as fh:
            summary = make_reader(fh).get_summary()
        names = {s.name for s in summary.schemas.values()}
        assert names == {"riskpilot.SampleCycle", "riskpilot.RecorderStatus"}
        assert {c.topic for c in summary.channels.values()} == {"/cycle", STATUS_TOPIC}
        assert "riskpilot.config" in read_metadata(f)
        cycles += [m.data["cycle"] for m in msgs if m.topic == "/cycle"]
        assert Path(f).stat().st_size < 16_000 + 3 * 4096
    assert cycles == list(range(3000))


def test_rotation_by_duration_splits_on_log_time(tmp_path: Path):
    clock = SimClock()
    rec = Recorder(tmp_path / "run.mcap", clock, rotate_ns=2_000_000_000, status_topic=None)
    rec.register("/cycle", SampleCycle)
    rec.start()
    _fake_loop(rec, clock, 500)  # 10 s
    h = rec.close()
    assert [Path(f).name for f in h.files] == [f"run_{i:04d}.mcap" for i in range(5)]
    counts = [len(read_mcap(f)) for f in h.files]
    assert counts == [100] * 5


def test_lossless_mode_for_lockstep_sims_waits_instead_of_dropping(tmp_path: Path):
    clock = SimClock()
    rec = Recorder(tmp_path, clock, queue_size=8, lossless=True)
    rec.register("/cycle", SampleCycle)
    rec.start()
    _fake_loop(rec, clock, 2000)
    h = rec.close()
    assert h.dropped == 0
    assert [m.data["cycle"] for m in read_mcap(h.files[0]) if m.topic == "/cycle"] == list(range(2000))


def test_a_restarted_recorder_continues_the_index_and_never_overwrites(tmp_path: Path):
    clock = SimClock()
    first = Recorder(tmp_path, clock)
    first.register("/cycle", SampleCycle)
    first.start()
    _fake_loop(first, clock, 10)
    a = first.close().files
    second = Recorder(tmp_path, clock)
    second.register("/cycle", SampleCycle)
    second.start()
    _fake_loop(second, clock, 10, start=10)
    b = second.close().files
    assert Path(a[0]).name == "riskpilot_0000.mcap" and Path(b[0]).name == "riskpilot_0001.mcap"
    assert [m.data["cycle"] for m in read_mcap(a[0]) if m.topic == "/cycle"] == list(range(10))


def test_explicit_existing_file_is_refused_with_a_clear_error(tmp_path: Path):
    p = tmp_path / "x.mcap"
    p.write_bytes(b"keep me")
    rec = Recorder(p, SimClock())
    with pytest.raises(RecorderError, match="already exists"):
        rec.start()
    assert p.read_bytes() == b"keep me"


def test_unregistered_topic_is_a_programming_error(tmp_path: Path):
    rec = Recorder(tmp_path, SimClock())
    with pytest.raises(KeyError, match="/nope"):
        rec.write("/nope", sample_cycle(0, 0))
    rec.close()


def test_metadata_config_hash_and_attachments_are_written(tmp_path: Path):
    rec = Recorder(tmp_path, SimClock())
    rec.register("/cycle", SampleCycle)
    digest = rec.add_config({"b": 2, "a": [1, 2]}, "riskpilot 0.1.0")
    rec.add_metadata("riskpilot.mission", {"scenario": "two-islands", "seed": 7})
    rec.add_attachment("vessel.toml", "application/toml", b"[vessel]\n")
    rec.start()
    h = rec.close()
    meta = read_metadata(h.files[0])
    cfg = meta["riskpilot.config"]
    assert cfg["config_sha256"] == digest and len(digest) == 64
    assert json.loads(cfg["config_json"]) == {"a": [1, 2], "b": 2}
    assert cfg["software_version"] == "riskpilot 0.1.0"
    assert meta["riskpilot.mission"] == {"scenario": "two-islands", "seed": "7"}
    with open(h.files[0], "rb") as f:
        atts = list(make_reader(f).iter_attachments())
    assert [(a.name, a.media_type, a.data) for a in atts] == [("vessel.toml", "application/toml", b"[vessel]\n")]


def test_foxglove_topics_use_the_well_known_schema_names(tmp_path: Path):
    clock = SimClock(start_ns=2_000_000_000)
    rec = Recorder(tmp_path, clock, status_topic=None)
    rec.register_foxglove("/vessel/pose", fx.POSE_IN_FRAME)
    rec.register_foxglove("/map/scene", fx.SCENE_UPDATE)
    rec.register_foxglove("/tf", fx.FRAME_TRANSFORM)
    rec.start()
    t = clock.now_ns()
    rec.write("/tf", fx.ned_in_map(t))
    rec.write("/vessel/pose", fx.vessel_pose(t, 1.0, 2.0, 0.5))
    obstacles = fx.obstacles_entity(t, [[(1.5, -0.9), (2.6, -0.9), (2.6, -0.25), (1.5, -0.25)]])
    rec.write("/map/scene", fx.scene_update([obstacles, fx.plan_entity(t, [(0, 0), (2, 0), (4.5, 0)])]))
    msgs = read_mcap(rec.close().files[0])
    assert {(m.topic, m.schema_name, m.schema_encoding) for m in msgs} == {
        ("/tf", "foxglove.FrameTransform", "jsonschema"),
        ("/vessel/pose", "foxglove.PoseInFrame", "jsonschema"),
        ("/map/scene", "foxglove.SceneUpdate", "jsonschema"),
    }
    pose = next(m for m in msgs if m.topic == "/vessel/pose").data
    assert pose["timestamp"] == {"sec": 2, "nsec": 0} and pose["pose"]["position"]["x"] == 1.0


def test_recorder_files_open_in_npm_mcap_core(tmp_path: Path, mcap_js):
    clock = SimClock(start_ns=10**9)
    rec = Recorder(tmp_path, clock, status_topic=None)
    rec.register("/cycle", SampleCycle)
    rec.register_foxglove("/vessel/pose", fx.POSE_IN_FRAME)
    rec.start()
    for i in range(300):
        clock.advance_ns(PERIOD_NS)
        rec.write("/cycle", sample_cycle(i, clock.now_ns()))
        rec.write("/vessel/pose", fx.vessel_pose(clock.now_ns(), 0.01 * i, 0.0, 0.0))
    out = mcap_js(rec.close().files[0])
    assert out["mode"] == "indexed" and out["json_errors"] == 0
    assert out["topics"] == {"/cycle": 300, "/vessel/pose": 300} and out["statistics_message_count"] == 600


class _SlowSyncFile:
    """A log file whose fsync takes 300 ms of the sim clock (a loaded SD card); records when each one starts."""

    def __init__(self, path: str, clock: SimClock, starts: list[int]) -> None:
        self._f = open(path, "wb")  # noqa: SIM115
        self._clock, self._starts = clock, starts

    def write(self, b: bytes) -> int:
        return self._f.write(b)

    def flush(self) -> None:
        self._f.flush()

    def fileno(self) -> int:            # called once per flush_and_sync, for the fsync
        self._starts.append(self._clock.now_ns())
        self._clock.advance_ns(300_000_000)
        return self._f.fileno()

    def close(self) -> None:
        self._f.close()


def test_a_slow_fsync_does_not_stretch_the_flush_period(tmp_path: Path):
    """The next flush was due flush_period after the previous one *ended*: with a 300 ms fsync the flushes came
    every 1.3 s and a kill -9 lost up to 1.3 s (the slow tier's kill test lost 61 cycles > 60 on a loaded machine).
    The period now runs from each flush's start."""
    clock = SimClock()
    starts: list[int] = []
    rec = Recorder(tmp_path / "log.mcap", clock, opener=lambda p: _SlowSyncFile(p, clock, starts))
    rec.register("/cycle", SampleCycle)
    rec.start()
    for i in range(400):                # 8 s of sim time at 50 Hz, plus the fsyncs' own time
        clock.advance_ns(PERIOD_NS)
        rec.write("/cycle", sample_cycle(i, clock.now_ns()))
        assert _wait_for(lambda i=i: rec.health().written >= i + 1)
    n = len(starts)
    rec.close()
    gaps = [(b - a) / 1e9 for a, b in zip(starts[: n], starts[1:n])]
    assert len(gaps) >= 5, starts
    # each gap moves by a few 20-ms steps (the test thread advances the clock while the writer thread flushes);
    # with the period run from each flush's end they were 1.3 s
    assert 0.95 <= sorted(gaps)[len(gaps) // 2] <= 1.1, gaps
