"""logs_tools.recover: a recorder file cut mid-chunk is salvaged; both python mcap and npm @mcap/core read it."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pytest
from mcap.reader import make_reader
from recorder_helpers import read_mcap, read_metadata
from recorder_samples import SampleCycle, sample_cycle

from autopilot.clock import SimClock
from autopilot.recorder import Recorder
from logs_tools.recover import RecoverError, recover
from logs_tools.recover_cli import add_recover_parser, main


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A complete recorder file of 2000 cycles in many small zstd chunks, with metadata and an attachment."""
    d = tmp_path_factory.mktemp("rec")
    clock = SimClock(start_ns=10**9)
    rec = Recorder(d, clock, chunk_size=8 * 1024, queue_size=4096, status_topic=None)
    rec.register("/cycle", SampleCycle)
    rec.add_config({"loop": {"rate_hz": 50}}, "0.1.0")
    rec.add_attachment("vessel.toml", "application/toml", b"[vessel]\n")
    rec.start()
    for i in range(2000):
        clock.advance_ns(20_000_000)
        assert rec.write("/cycle", sample_cycle(i, clock.now_ns()))
    return Path(rec.close().files[0])


def _chunks(path: Path) -> list:
    with open(path, "rb") as f:
        return sorted(make_reader(f).get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset)


def _cut_mid_chunk(src: Path, dst: Path, k: int) -> int:
    """Write the first bytes of src up to the middle of its k-th chunk; return messages in chunks before k."""
    chunks = _chunks(src)
    assert len(chunks) > k + 2
    cut = chunks[k].chunk_start_offset + chunks[k].chunk_length // 2
    dst.write_bytes(src.read_bytes()[:cut])
    with open(src, "rb") as f:
        msgs = list(make_reader(f).iter_messages(log_time_order=False))
    return sum(1 for _, _, m in msgs if m.log_time <= chunks[k - 1].message_end_time)


def test_cut_mid_chunk_recovers_every_complete_chunk_and_opens_in_python(recorded: Path, tmp_path: Path):
    cut = tmp_path / "cut.mcap"
    expected = _cut_mid_chunk(recorded, cut, k=6)
    with open(cut, "rb") as f, pytest.raises(Exception):  # noqa: B017 - the summary is gone
        make_reader(f).get_summary()
    report = recover(cut, tmp_path / "fixed.mcap")
    assert report.messages == expected and report.chunks == 6 and report.bad_chunks == 0
    assert not report.complete and report.lost_bytes > 0
    assert report.salvaged_bytes + report.lost_bytes == cut.stat().st_size
    assert report.schemas == 1 and report.channels == 1 and report.metadata == 1 and report.attachments == 1
    msgs = read_mcap(tmp_path / "fixed.mcap")  # indexed read through the new summary
    assert [m.data["cycle"] for m in msgs] == list(range(expected))
    assert [m.log_time_ns for m in msgs] == [10**9 + 20_000_000 * (i + 1) for i in range(expected)]
    assert "riskpilot.config" in read_metadata(tmp_path / "fixed.mcap")
    with open(tmp_path / "fixed.mcap", "rb") as f:
        stats = make_reader(f).get_summary().statistics
    assert stats.message_count == expected


def test_recovered_file_opens_in_npm_mcap_core(recorded: Path, tmp_path: Path, mcap_js):
    cut = tmp_path / "cut.mcap"
    expected = _cut_mid_chunk(recorded, cut, k=4)
    recover(cut, tmp_path / "fixed.mcap")
    fixed = mcap_js(tmp_path / "fixed.mcap")
    assert fixed["mode"] == "indexed" and fixed["messages"] == expected
    assert fixed["statistics_message_count"] == expected and fixed["topics"] == {"/cycle": expected}
    assert fixed["json_errors"] == 0
    broken = mcap_js(cut)  # the independent salvage path agrees with ours on the cut file
    assert broken["mode"] == "salvage" and broken["messages"] == expected


def test_complete_file_round_trips_unchanged(recorded: Path, tmp_path: Path):
    report = recover(recorded, tmp_path / "same.mcap")
    assert report.complete and report.lost_bytes == 0 and report.messages == 2000
    a = [(m.log_time_ns, m.data) for m in read_mcap(recorded)]
    b = [(m.log_time_ns, m.data) for m in read_mcap(tmp_path / "same.mcap")]
    assert a == b


def test_a_damaged_chunk_in_the_middle_is_skipped_and_later_chunks_survive(recorded: Path, tmp_path: Path):
    chunks = _chunks(recorded)
    data = bytearray(recorded.read_bytes())
    c = chunks[3]
    mid = c.chunk_start_offset + c.chunk_length - 40  # inside the compressed payload
    data[mid : mid + 16] = bytes(16)
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    report = recover(bad, tmp_path / "fixed.mcap")
    assert report.bad_chunks == 1 and report.chunks == len(chunks) - 1
    assert 0 < report.bad_chunk_bytes < c.chunk_length and report.complete
    assert "1 damaged chunks" in report.summary()
    cycles = [m.data["cycle"] for m in read_mcap(tmp_path / "fixed.mcap")]
    assert 0 < 2000 - len(cycles) < 400 and cycles[-1] == 1999


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda p: p, "no such file"),
        (lambda p: (p.mkdir(), p)[1], "is a directory"),
        (lambda p: (p.write_bytes(b""), p)[1], "is empty"),
        (lambda p: (p.write_text("name = 'two-islands'\n"), p)[1], "not an MCAP file"),
    ],
    ids=["missing", "directory", "empty", "foreign"],
)
def test_bad_or_foreign_inputs_get_one_clear_error(tmp_path: Path, make, match):
    bad = make(tmp_path / "in.mcap")
    with pytest.raises(RecoverError, match=match) as exc:
        recover(bad, tmp_path / "out.mcap")
    assert "\n" not in str(exc.value) and str(bad) in str(exc.value)
    assert not (tmp_path / "out.mcap").exists()


def test_cli_parser_registers_recover_and_reports(recorded: Path, tmp_path: Path, capsys):
    parser = argparse.ArgumentParser(prog="riskpilot log")
    add_recover_parser(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["recover", str(recorded), str(tmp_path / "f.mcap"), "--json"])
    assert args.func(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["messages"] == 2000 and out["complete"] is True
    assert main(["recover", str(tmp_path / "nope.mcap"), str(tmp_path / "g.mcap")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("riskpilot: error:") and "no such file" in err and len(err.splitlines()) == 1
