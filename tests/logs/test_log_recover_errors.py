"""Truncated logs: cut mid-chunk, `log recover`, and the result opens in python mcap and npm @mcap/core.
Bad or foreign files: one clear line on stderr, exit 2, no traceback, for every subcommand."""

from __future__ import annotations

from pathlib import Path

import pytest
import synth
from _logs_helpers import run_cli
from mcap.reader import make_reader

from logs_tools.chunks import iter_json_messages
from logs_tools.cli import main
from logs_tools.logfile import LogFile
from logs_tools.summary import summarise


def _cut_mid_chunk(src: Path, dst: Path) -> tuple[int, int]:
    """Copy `src` cut in the middle of its third-last chunk; (messages in the complete chunks, cycles in them)."""
    with src.open("rb") as f:
        summary = make_reader(f).get_summary()
        idx = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
        assert len(idx) >= 5, "the fixture should span several chunks"
        victim = idx[-3]
        cut = victim.chunk_start_offset + victim.chunk_length // 2
        ids = {cid: ch.topic for cid, ch in summary.channels.items()}
        kept = list(iter_json_messages(f, src, idx[:-3], ids))      # the chunks before the cut
        f.seek(0)
        dst.write_bytes(f.read(cut))
    return len(kept), sum(1 for t, _, _ in kept if t == "/riskpilot/cycle")


def test_cut_log_is_refused_then_recovered_and_read_by_both_readers(mission: synth.Truth, tmp_path: Path,
                                                                    mcap_js, capsys) -> None:
    broken, fixed = tmp_path / "broken.mcap", tmp_path / "fixed.mcap"
    n_msgs, n_cycles = _cut_mid_chunk(mission.path, broken)
    assert main(["summary", str(broken)]) == 2
    err = capsys.readouterr().err
    assert "truncated" in err and "riskpilot log recover" in err and len(err.strip().splitlines()) == 1
    assert main(["recover", str(broken), str(fixed)]) == 0
    assert "recovered" in capsys.readouterr().out
    with fixed.open("rb") as f:                       # python mcap: indexed read
        r = make_reader(f)
        assert r.get_summary().statistics.message_count == n_msgs
        assert sum(1 for _ in r.iter_messages()) == n_msgs
    with LogFile(fixed) as log:                       # and our analysis
        s = summarise(log)
    assert s["mission"]["cycles"] == n_cycles > 100
    assert s["config_recorded"] and s["world_source"] == "metadata riskpilot.world"
    js = mcap_js(fixed)                               # npm @mcap/core: indexed read, same counts
    assert js["mode"] == "indexed" and js["messages"] == n_msgs
    assert js["topics"]["/riskpilot/cycle"] == n_cycles and js["json_errors"] == 0


@pytest.mark.parametrize("cut_from_end", [1, 30, 60])
def test_a_log_cut_inside_its_summary_section_is_recovered_whole(mission: synth.Truth, tmp_path: Path, capsys,
                                                                  cut_from_end: int) -> None:
    """Cut within the last few dozen bytes (the summary section, a record header cut short): the stream
    reader's struct.error ends the salvage like any other framing error, and every message is kept."""
    with mission.path.open("rb") as f:
        n_msgs = make_reader(f).get_summary().statistics.message_count
    data = mission.path.read_bytes()
    broken, fixed = tmp_path / "broken.mcap", tmp_path / "fixed.mcap"
    broken.write_bytes(data[:-cut_from_end])
    assert main(["recover", str(broken), str(fixed)]) == 0
    assert "recovered" in capsys.readouterr().out
    with fixed.open("rb") as f:
        assert make_reader(f).get_summary().statistics.message_count == n_msgs


def test_recover_does_not_overwrite_an_existing_file_unless_forced(mission: synth.Truth, tmp_path: Path,
                                                                    capsys: pytest.CaptureFixture[str]) -> None:
    """FIXED already there (a good log, or the original with the arguments swapped) is refused in one sentence
    and left as it was; --force overwrites it."""
    data = mission.path.read_bytes()
    broken, fixed = tmp_path / "broken.mcap", tmp_path / "good.mcap"
    broken.write_bytes(data[: len(data) // 2])
    fixed.write_bytes(data)
    assert main(["recover", str(broken), str(fixed)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "good.mcap: already exists" in err and "--force" in err
    assert fixed.read_bytes() == data
    assert main(["recover", str(broken), str(fixed), "--force"]) == 0
    assert "recovered" in capsys.readouterr().out and fixed.read_bytes() != data


def test_an_output_that_cannot_be_opened_is_one_sentence_and_leaves_no_file_open(mission: synth.Truth,
                                                                                  tmp_path: Path) -> None:
    import gc
    import warnings

    from logs_tools.recover import RecoverError, recover
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with pytest.raises(RecoverError, match="cannot be opened"):
            recover(mission.path, tmp_path / "no" / "such" / "dir" / "fixed.mcap")
        gc.collect()
    assert not [w for w in caught if issubclass(w.category, ResourceWarning)]


def _bad_files(tmp: Path, mission: Path) -> dict[str, tuple[Path, str]]:
    empty = tmp / "empty.mcap"
    empty.write_bytes(b"")
    foreign = tmp / "notes.mcap"
    foreign.write_text("this is not a log\n")
    cut = tmp / "cut.mcap"
    cut.write_bytes(mission.read_bytes()[: mission.stat().st_size // 2])
    return {"missing": (tmp / "nope.mcap", "no such file"), "directory": (tmp, "is a directory"),
            "empty": (empty, "is empty"), "foreign": (foreign, "not an MCAP file"),
            "truncated": (cut, "riskpilot log recover")}


SUBCOMMANDS = {
    "summary": lambda f, o: ["summary", f],
    "plot": lambda f, o: ["plot", f, "-o", o],
    "report": lambda f, o: ["report", f, "-o", o + "/r.html"],
    "calibrate": lambda f, o: ["calibrate", f],
    "replay": lambda f, o: ["replay", f],
    "export": lambda f, o: ["export", f, "--topics", "/riskpilot/cycle", "-o", o],
}


@pytest.mark.parametrize("sub", sorted(SUBCOMMANDS))
def test_every_subcommand_gives_one_line_for_bad_files(sub: str, mission: synth.Truth, tmp_path: Path, capsys) -> None:
    for kind, (path, expected) in _bad_files(tmp_path, mission.path).items():
        rc = main(SUBCOMMANDS[sub](str(path), str(tmp_path / "out")))
        err = capsys.readouterr().err
        assert rc == 2, (sub, kind)
        assert err.startswith("riskpilot: error: ") and expected in err, (sub, kind, err)
        assert len(err.strip().splitlines()) == 1 and "Traceback" not in err


@pytest.mark.parametrize(("kind", "module"), [("truncated", "riskpilot"), ("foreign", "logs_tools"),
                                             ("empty", "logs_tools")])
def test_console_script_errors_have_no_traceback(kind: str, module: str, mission: synth.Truth, tmp_path: Path) -> None:
    path, expected = _bad_files(tmp_path, mission.path)[kind]
    args = ("log", "summary") if module == "riskpilot" else ("summary",)
    proc = run_cli(*args, str(path), "--json", module=module)
    assert proc.returncode == 2 and proc.stdout == ""
    assert "Traceback" not in proc.stderr and expected in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def test_other_user_errors(mission: synth.Truth, runs: list[Path], tmp_path: Path, capsys) -> None:
    assert main(["export", str(mission.path), "--topics", "/nope", "-o", str(tmp_path)]) == 2
    assert "has no topic /nope" in capsys.readouterr().err
    bare = tmp_path / "bare.mcap"
    synth.write_run(bare, 0.01, False, world=False)
    assert main(["replay", str(bare)]) == 2
    assert "records no world" in capsys.readouterr().err
    assert main(["summary", str(mission.path), "--scenario", str(tmp_path / "none.toml")]) == 2
    assert "none.toml" in capsys.readouterr().err


@pytest.mark.parametrize(("args", "fragment"), [
    (["summary", "--near-miss-m", "-1"], "--near-miss-m: must be a finite distance >= 0 m"),
    (["summary", "--near-miss-m", "nan"], "--near-miss-m: must be a finite distance >= 0 m"),
    (["report", "-o", "r.html", "--near-miss-m", "inf"], "--near-miss-m: must be a finite distance >= 0 m"),
    (["replay", "--max-expansions", "0"], "--max-expansions: must be at least 1, got 0"),
    (["replay", "--limit", "-1"], "--limit: must be at least 0, got -1"),
])
def test_a_meaningless_option_value_is_a_usage_error(mission: synth.Truth, tmp_path: Path, capsys,
                                                     args: list[str], fragment: str) -> None:
    args = [str(tmp_path / a) if a == "r.html" else a for a in args]
    with pytest.raises(SystemExit) as info:
        main([*args, str(mission.path)])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert fragment in err and "Traceback" not in err
    assert not list(tmp_path.iterdir())     # nothing written (the report's -o is in tmp_path)


@pytest.mark.parametrize("sub", ["summary", "plot", "report", "calibrate", "replay"])
def test_a_log_with_a_damaged_metadata_record_is_one_line(sub: str, mission: synth.Truth, tmp_path: Path,
                                                          capsys) -> None:
    """A complete file (footer, summary, chunks intact) whose riskpilot.world metadata record holds bytes that
    are not UTF-8: mcap's reader raises UnicodeDecodeError, which was a traceback."""
    data = bytearray(mission.path.read_bytes())
    at = data.find(b"riskpilot.world")          # the record itself (its index in the summary comes later)
    assert at > 0
    data[at] = 0xFF
    bad = tmp_path / "badmeta.mcap"
    bad.write_bytes(bytes(data))
    rc = main(SUBCOMMANDS[sub](str(bad), str(tmp_path / "out")))
    err = capsys.readouterr().err
    assert rc == 2 and "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert f"{bad}: its metadata cannot be read" in err and "riskpilot log recover" in err, err


def test_calibrate_refuses_a_log_given_twice(runs: list[Path], capsys) -> None:
    """Given twice (a glob and a name, or ./ and a plain name), a log's runs were counted twice, silently."""
    again = f"{runs[0].parent}/./{runs[0].name}"
    assert main(["calibrate", str(runs[0]), str(runs[1]), again]) == 2
    out, err = capsys.readouterr()
    assert out == "" and len(err.strip().splitlines()) == 1, err
    assert f"{again}: this log is given twice, as '{runs[0]}' (file 1) and as '{again}' (file 3)" in err, err
    assert main(["calibrate", str(runs[0]), str(runs[1])]) == 0     # each once: fine


@pytest.mark.parametrize("sub", ["plot", "export"])
def test_an_output_directory_that_is_a_file_says_so(sub: str, mission: synth.Truth, tmp_path: Path, capsys) -> None:
    """mkdir's EEXIST was the whole reason: 'cannot create the output directory (File exists)'."""
    plain = tmp_path / "plain"
    plain.write_text("a file, not a directory")
    assert main(SUBCOMMANDS[sub](str(mission.path), str(plain))) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"riskpilot: error: {plain}: exists and is not a directory" in err[0], err


def test_a_hard_link_to_the_broken_log_is_not_overwritten(mission: synth.Truth, tmp_path: Path,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    """The same-file check compared resolved paths: a hard link passed it, and --force wrote the recovered log
    over the broken one (0 messages, its data gone)."""
    data = mission.path.read_bytes()
    broken, link = tmp_path / "broken.mcap", tmp_path / "link.mcap"
    broken.write_bytes(data[: len(data) // 2])
    link.hardlink_to(broken)
    assert main(["recover", str(broken), str(link), "--force"]) == 2
    assert "must not overwrite the broken one" in capsys.readouterr().err
    assert broken.read_bytes() == data[: len(data) // 2]


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full")
def test_a_full_disk_is_one_sentence_and_the_broken_log_is_unchanged(mission: synth.Truth, tmp_path: Path,
                                                                     capsys: pytest.CaptureFixture[str]) -> None:
    data = mission.path.read_bytes()
    broken = tmp_path / "broken.mcap"
    broken.write_bytes(data[: len(data) // 2])
    assert main(["recover", str(broken), "/dev/full", "--force"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "cannot write the recovered log (No space left on device)" in err, err
    assert broken.read_bytes() == data[: len(data) // 2]


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full")
def test_a_full_standard_output_is_one_sentence(mission: synth.Truth) -> None:
    import subprocess
    import sys

    with open("/dev/full", "w") as full:
        proc = subprocess.run([sys.executable, "-m", "riskpilot", "log", "summary", str(mission.path)], stdout=full,
                              stderr=subprocess.PIPE, text=True, timeout=120)
    assert proc.returncode == 2 and proc.stderr.strip() == \
        "riskpilot: error: cannot write the output (No space left on device)", proc.stderr
