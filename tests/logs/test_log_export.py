"""`log export` on logs written with python mcap's Writer or the Recorder and read back: file names of topics that
collide, channels that are not JSON, and a damaged log exported over an earlier good export."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
import synth

from logs_tools.cli import main

SCHEMA = json.dumps({"type": "object", "properties": {"k": {"type": "integer", "x-unit": "1"}}}).encode()


def _json_channel(topic: str, n: int, tag: int) -> tuple[str, str, str, bytes, list[bytes]]:
    return topic, "json", "jsonschema", SCHEMA, [json.dumps({"k": tag * 1000 + i}).encode() for i in range(n)]


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def test_topics_whose_file_names_collide_get_files_of_their_own(tmp_path: Path, capsys) -> None:
    """/a/b and /a_b were both a_b.csv: the second overwrote the first.  Now the first in sorted order keeps the
    plain name and the other gets the first free numbered one (a_b_2.csv is itself a topic's here), and the output
    says which file each topic went to."""
    log = tmp_path / "collide.mcap"
    synth.write_channels(log, [_json_channel("/a_b", 3, 1), _json_channel("/a/b", 4, 2),
                               _json_channel("/a_b_2", 5, 3), _json_channel("/A/B", 6, 4)])
    out = tmp_path / "csv"
    assert main(["export", str(log), "--topics", "all", "-o", str(out)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines == [f"/A/B -> {out / 'A_B.csv'} (6 rows)", f"/a/b -> {out / 'a_b_2.csv'} (4 rows)",
                     f"/a_b -> {out / 'a_b_3.csv'} (3 rows)", f"/a_b_2 -> {out / 'a_b_2_2.csv'} (5 rows)"]
    assert sorted(p.name for p in out.iterdir()) == ["A_B.csv", "a_b_2.csv", "a_b_2_2.csv", "a_b_3.csv"]
    for name, tag, n in (("A_B.csv", 4, 6), ("a_b_2.csv", 2, 4), ("a_b_3.csv", 1, 3), ("a_b_2_2.csv", 3, 5)):
        assert [int(r["k [1]"]) for r in _rows(out / name)] == [tag * 1000 + i for i in range(n)], name
    # the same names when one topic is exported on its own: they come from all the log's topics
    assert main(["export", str(log), "--topics", "/a_b", "-o", str(tmp_path / "one")]) == 0
    assert capsys.readouterr().out.splitlines() == [f"/a_b -> {tmp_path / 'one' / 'a_b_3.csv'} (3 rows)"]


def test_a_topic_that_is_not_json_is_reported_as_skipped_with_its_encoding(tmp_path: Path, capsys) -> None:
    """A CDR or protobuf channel exported 0 rows into an empty file, silently.  It is now skipped, named in one
    sentence with its encoding, and no file is written for it; asked for on its own, it is an error."""
    log = tmp_path / "mixed.mcap"
    synth.write_channels(log, [
        _json_channel("/riskpilot/cycle", 3, 1),
        ("/camera/info", "cdr", "ros2msg", b"uint32 width\n", [b"\x00\x01\x00\x00\x40\x01\x00\x00"] * 4),
        ("/gps/fix", "protobuf", "protobuf", b"\x0a\x03fix", [b"\x08\x96\x01"] * 2),
    ])
    out = tmp_path / "csv"
    assert main(["export", str(log), "--topics", "all", "-o", str(out)]) == 0
    assert capsys.readouterr().out.splitlines() == [
        f"/riskpilot/cycle -> {out / 'riskpilot_cycle.csv'} (3 rows)",
        "/camera/info: skipped, its messages are cdr-encoded, not JSON (export writes JSON-encoded topics only)",
        "/gps/fix: skipped, its messages are protobuf-encoded, not JSON (export writes JSON-encoded topics only)"]
    assert [p.name for p in out.iterdir()] == ["riskpilot_cycle.csv"]
    assert main(["export", str(log), "--topics", "/gps/fix", "-o", str(tmp_path / "none")]) == 2
    out_text, err = capsys.readouterr()
    assert out_text == "" and err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith(f"riskpilot: error: {log}: nothing to export, /gps/fix: skipped, its messages are "
                          "protobuf-encoded"), err
    assert not (tmp_path / "none").exists()


def _damage_late_chunk(src: Path, dst: Path) -> None:
    """Copy `src` with a byte in the middle of its second-last chunk flipped: the file is complete (footer, summary,
    indexes) but that chunk fails its CRC check or does not decompress."""
    from mcap.reader import make_reader

    with src.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    idx = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    assert len(idx) >= 5, "the fixture should span several chunks"
    data = bytearray(src.read_bytes())
    at = idx[-2].chunk_start_offset + idx[-2].chunk_length // 2
    data[at] ^= 0xFF
    dst.write_bytes(bytes(data))


def test_a_damaged_log_leaves_an_earlier_export_as_it_was(mission: synth.Truth, tmp_path: Path, capsys) -> None:
    """The CSVs were opened for writing before the log was read, so a chunk failing half-way replaced a good
    export with partial files.  Now they are written aside and renamed into place only when the log was read to
    its end: the damage is one sentence with exit status 2, and the earlier files are byte for byte unchanged."""
    out = tmp_path / "csv"
    topics = ["/riskpilot/cycle", "/riskpilot/plan"]
    assert main(["export", str(mission.path), "--topics", *topics, "-o", str(out)]) == 0
    capsys.readouterr()
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert sorted(before) == ["riskpilot_cycle.csv", "riskpilot_plan.csv"]
    assert len(_rows(out / "riskpilot_cycle.csv")) == 395
    bad = tmp_path / "damaged.mcap"
    _damage_late_chunk(mission.path, bad)
    assert main(["export", str(bad), "--topics", *topics, "-o", str(out)]) == 2
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before       # no temporary file left either
    stdout, err = capsys.readouterr()
    assert stdout == "" and err.count("\n") == 1 and "Traceback" not in err, err
    assert err.startswith(f"riskpilot: error: {bad}: the chunk at byte "), err
    assert "riskpilot log recover" in err and f"export wrote no CSV file (the files already in {out} are unchanged)" in err
    # a truncated log is refused before anything is written, as by every tool
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(mission.path.read_bytes()[: mission.path.stat().st_size // 2])
    assert main(["export", str(cut), "--topics", *topics, "-o", str(out)]) == 2
    assert "is truncated" in capsys.readouterr().err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    # into a new directory: none is left behind
    assert main(["export", str(bad), "--topics", "all", "-o", str(tmp_path / "new")]) == 2
    assert "the chunk at byte" in capsys.readouterr().err
    assert not (tmp_path / "new").exists()


def test_a_read_error_half_way_is_said_as_reading_not_writing(mission: synth.Truth, tmp_path: Path) -> None:
    """An OSError while reading the log (EIO from a failing disk or a dropped share) was worded 'cannot write the
    CSV files'; now it names the log and reading, and no CSV file is written."""
    import errno

    from logs_tools.export import export_csv
    from logs_tools.logfile import LogError, LogFile

    class FailingDisk(LogFile):
        def messages(self, *a, **k):  # type: ignore[no-untyped-def]
            for i, m in enumerate(super().messages(*a, **k)):
                if i == 100:
                    raise OSError(errno.EIO, "Input/output error")
                yield m

    out = tmp_path / "csv"
    with FailingDisk(mission.path) as log, pytest.raises(LogError) as e:
        export_csv(log, ["/riskpilot/cycle"], out)
    assert str(e.value) == (f"{mission.path}: cannot read the log (Input/output error); export wrote no CSV file "
                            f"(the files already in {out} are unchanged)")
    assert not out.exists()


def test_thruster_status_exports_one_row_per_report_with_its_fields(mission: synth.Truth, tmp_path: Path,
                                                                     capsys) -> None:
    out = tmp_path / "csv"
    assert main(["export", str(mission.path), "--topics", "/riskpilot/thruster_status", "-o", str(out)]) == 0
    assert "/riskpilot/thruster_status -> " in capsys.readouterr().out
    rows = _rows(out / "riskpilot_thruster_status.csv")
    assert len(rows) == synth.N_CYCLES // synth.STATUS_EVERY
    assert list(rows[0]) == ["log_time_ns", "t_ns [ns]", "status_t_ns [ns]", "thrust_n [N]", "rpm [rev/min]",
                             "azimuth_rad [rad]", "temperature_c [degC]", "fault", "fault_code [1]", "enabled",
                             "cmd_azimuth_rad [rad]"]
    hot = [r for r in rows if r["fault"] != "OK"]
    assert len(hot) == len(synth.OVERTEMP) // synth.STATUS_EVERY
    assert {(r["fault"], r["fault_code [1]"], r["enabled"]) for r in hot} == {("OVERTEMP", "1", "0")}
    r = rows[140]                                   # cycle 280
    assert int(r["t_ns [ns]"]) == synth._t(280) and int(r["status_t_ns [ns]"]) == synth._t(280) - 3_000_000
    assert float(r["temperature_c [degC]"]) == pytest.approx(48.0) and r["fault"] == "OVERTEMP"
