"""The simulator commands' option values: a value that makes no sense is a usage error (exit 2, one sentence
naming the option), before anything runs."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest

from riskpilot.cli import main

HIL_CONFIG = Path(__file__).resolve().parents[2] / "deploy" / "hil.toml"


@pytest.mark.parametrize(("args", "fragment"), [
    (["sim", "lockstep", "two-islands", "--max-time", "-1"], "--max-time: must be a finite duration > 0 s"),
    (["sim", "lockstep", "two-islands", "--max-time", "nan"], "--max-time: must be a finite duration > 0 s"),
    (["sim", "lockstep", "two-islands", "--max-time", "soon"], "--max-time: expected a duration in s"),
    (["montecarlo", "two-islands", "--runs", "0", "--seed", "1"], "--runs: must be at least 1, got 0"),
    (["montecarlo", "two-islands", "--runs", "5", "--seed", "-1"], "--seed: must be at least 0, got -1"),
    (["calibrate", "--runs", "x"], "--runs: expected a whole number, got 'x'"),
    (["demo", "--realtime", "--timeout", "-5"], "--timeout: must be a finite duration > 0 s"),
    (["demo", "--seed", "-1"], "--seed: must be at least 0, got -1"),
    (["plan", "two-islands", "--deadline", "0"], "--deadline: must be a finite duration > 0 s, got 0"),
    (["plan", "two-islands", "--deadline", "nan"], "--deadline: must be a finite duration > 0 s, got nan"),
    (["sim", "lockstep", "two-islands", "--seed", "-1"], "--seed: must be at least 0, got -1"),
    (["sim", "hil", "--config", str(HIL_CONFIG), "--duration", "nan"], "--duration: must be a finite duration >= 0 s"),
    (["sim", "hil", "--config", str(HIL_CONFIG), "--seed", "-3"], "--seed: must be at least 0, got -3"),
    (["sim", "hil", "--config", str(HIL_CONFIG), "--seed", "4294967296"], "--seed: must be at most 4294967295"),
    # finite, but too long for the nanosecond deadlines (an OverflowError traceback before)
    (["plan", "two-islands", "--deadline", "1e308"], "--deadline: must be at most 1e+09 s, got 1e308"),
    (["sim", "lockstep", "two-islands", "--max-time", "1e308"], "--max-time: must be at most 1e+09 s, got 1e308"),
    (["sim", "hil", "--config", str(HIL_CONFIG), "--duration", "1e308"], "--duration: must be at most 1e+09 s"),
    (["run", "--config", str(HIL_CONFIG), "--duration", "1e308"], "--duration: must be at most 1e+09 s"),
    # an empty path was taken as not given (run: [logging] dir) or as the working directory (calibrate, demo)
    (["run", "--config", str(HIL_CONFIG), "--log-dir", ""], "--log-dir: must not be empty"),
    (["calibrate", "--out", " "], "--out: must not be empty"),
    (["demo", "--out", ""], "--out: must not be empty"),
    # an empty --log wrote the mission into the working directory, an empty --scenario fell back to [mission]
    (["sim", "lockstep", "two-islands", "--log", ""], "--log: must not be empty"),
    (["run", "--config", ""], "--config: must not be empty"),
    (["run", "--config", str(HIL_CONFIG), "--scenario", ""], "--scenario: must not be empty"),
    (["sim", "hil", "--config", " "], "--config: must not be empty"),
    (["sim", "hil", "--config", str(HIL_CONFIG), "--truth-log", ""], "--truth-log: must not be empty"),
    (["sim", "waves", "--kind", "regular", "--freq-hz", "1", "-o", ""], "-o/--output: must not be empty"),
])
def test_a_meaningless_option_value_is_a_usage_error(args: list[str], fragment: str, capsys) -> None:
    with pytest.raises(SystemExit) as info:
        main(args)
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert fragment in err and "Traceback" not in err


def test_a_short_lockstep_run_with_a_valid_max_time_stops_there(capsys) -> None:
    assert main(["sim", "lockstep", "two-islands", "--max-time", "3", "--json"]) == 1   # not at the goal yet
    assert '"cycles": 60' in capsys.readouterr().out


def test_lockstep_log_records_the_mission_and_the_same_seed_gives_the_same_file(tmp_path: Path, capsys) -> None:
    digests = []
    for _ in range(2):
        assert main(["sim", "lockstep", "two-islands", "--max-time", "4", "--seed", "5", "--log",
                     str(tmp_path / "run.mcap")]) == 1                       # 4 s: not at the goal yet
        digests.append(hashlib.sha256((tmp_path / "run.mcap").read_bytes()).hexdigest())
    assert f"log: {tmp_path / 'run.mcap'}" in capsys.readouterr().out
    assert digests[0] == digests[1]
    assert main(["log", "summary", str(tmp_path / "run.mcap")]) == 0
    summary = capsys.readouterr().out
    assert "80 cycles" in summary
    # the log records its world (metadata riskpilot.world): goal and clearance without --scenario
    assert "goal (4.5, 0) r 0.2 m: NOT reached" in summary and "minimum hull clearance" in summary
    assert "overruns 0 (budget 25 ms)" in summary          # and its [loop] table: the 20 Hz loop's budget
    # a directory gets a new numbered file each run
    assert main(["sim", "lockstep", "two-islands", "--max-time", "1", "--log", str(tmp_path / "logs")]) == 1
    assert main(["sim", "lockstep", "two-islands", "--max-time", "1", "--log", str(tmp_path / "logs")]) == 1
    assert sorted(p.name for p in (tmp_path / "logs").iterdir()) == ["riskpilot_0000.mcap", "riskpilot_0001.mcap"]


def test_a_lockstep_log_path_that_cannot_be_written_is_one_sentence(tmp_path: Path, capsys) -> None:
    (tmp_path / "plain").write_text("x")
    (tmp_path / "dir.mcap").mkdir()
    for target, fragment in ((tmp_path / "plain" / "run.mcap", "is not a directory"),
                             (tmp_path / "dir.mcap", "is a directory"),
                             # a plain file not named .mcap was taken for a directory: after the whole mission,
                             # two lines ("recorder: logging stopped: EEXIST ..." and the error)
                             (tmp_path / "plain", "is a file but not an .mcap file")):
        assert main(["sim", "lockstep", "two-islands", "--max-time", "1", "--log", str(target)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and f"--log {target}" in err[0] and fragment in err[0], err


def test_a_waves_file_shorter_than_the_mission_is_said_to_repeat(tmp_path: Path, capsys) -> None:
    """A 10-s file under a 36-s mission was replayed from its start again without a word."""
    short = tmp_path / "short.npz"
    assert main(["sim", "waves", "--kind", "regular", "--freq-hz", "2.4", "--duration", "10", "-o", str(short)]) == 0
    capsys.readouterr()
    assert main(["sim", "lockstep", "two-islands", "--waves", str(short)]) == 0
    line = [t for t in capsys.readouterr().out.splitlines() if t.startswith("waves:")]
    assert len(line) == 1 and f"{short} covers 10.0 s, replayed from its start again" in line[0], line
    # 5 s flown: not repeated (exit 1: the goal was not reached in the time)
    assert main(["sim", "lockstep", "two-islands", "--waves", str(short), "--max-time", "5", "--json"]) == 1
    out = json.loads(capsys.readouterr().out)
    assert out["waves_file_s"] == 10.0 and out["waves_repeated"] is False
    assert main(["sim", "lockstep", "two-islands", "--max-time", "1", "--json"]) == 1
    assert "waves_file_s" not in json.loads(capsys.readouterr().out)      # 'paper': generated, not replayed


@pytest.mark.parametrize("name,body", [
    ("series.npy", None),                               # a plain numpy array: a TypeError traceback before
    ("photo.png", b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR"),  # numpy's advice to load it as an unsafe pickle before
])
def test_a_waves_file_that_is_not_an_npz_is_one_sentence(tmp_path: Path, name: str, body: bytes | None,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    import numpy as np

    path = tmp_path / name
    if body is None:
        np.save(path, np.zeros(3))
    else:
        path.write_bytes(body)
    assert main(["sim", "lockstep", "two-islands", "--max-time", "1", "--waves", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{path}: not a disturbance file (not an .npz archive)" in err[0], err


def test_calibrate_refuses_an_out_that_is_a_file_before_flying(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                               monkeypatch: pytest.MonkeyPatch) -> None:
    """--out was created only after every Monte Carlo case had run (minutes at the default --runs 2000), so a
    file in its place threw the calibration away, with the message 'cannot write the calibration files (File
    exists)'."""
    import hil_sim.calibrate

    def no_flying(*args: object, **kwargs: object) -> None:
        raise AssertionError("ran the Monte Carlo cases before checking --out")

    monkeypatch.setattr(hil_sim.calibrate, "run_case", no_flying)
    (tmp_path / "report").write_text("x")
    for out, fragment in ((tmp_path / "report", "exists and is not a directory"),
                          (tmp_path / "report" / "sub", "cannot create the directory")):
        assert main(["calibrate", "--runs", "1", "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and f"--out {out}: {fragment}" in err[0], err


@pytest.mark.parametrize(("where", "status", "option"), [
    (["--start", "1.9,0.3,0"], "invalid_start", "--start"),   # on the north island: 'COLLIDED at t = 0.1 s' before
    (["--goal", "100,100"], "invalid_goal", "--goal"),         # outside the bounds: 30 s held, 'did not reach the goal'
])
def test_lockstep_names_a_start_or_goal_the_planner_refuses(where: list[str], status: str, option: str,
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sim", "lockstep", "two-islands", *where]) == 2
    out, err = capsys.readouterr()
    assert out == "" and len(err.strip().splitlines()) == 1, err
    assert f"riskpilot: error: the planner would find no plan ({status}: " in err and f"move it with {option}" in err


def test_lockstep_json_is_valid_json_when_no_cycle_was_flown_on_a_plan(capsys) -> None:
    """Stopped before the first plan is adopted, the band shares are of no cycles: null, not NaN (not JSON)."""
    import json

    def no_constants(name: str) -> None:
        raise AssertionError(f"{name} is not JSON")

    assert main(["sim", "lockstep", "two-islands", "--max-time", "1", "--json"]) == 1
    out = json.loads(capsys.readouterr().out, parse_constant=no_constants)
    assert out["band_samples"] == 0 and out["within_1sigma_cross"] is None and out["reached_goal"] is False


def test_demo_timeout_without_realtime_is_refused(tmp_path: Path, capsys) -> None:
    """(it was ignored silently: the lockstep demo has no wall-clock timeout)"""
    assert main(["demo", "--timeout", "5", "--out", str(tmp_path / "d")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--timeout is for --realtime only" in err
    assert not (tmp_path / "d").exists()
