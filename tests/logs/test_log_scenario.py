"""`--scenario` on the log tools is for logs that record no world: the world a log records wins (it was replaced by
the scenario's, against the help text), and the output says when the scenario given was not used."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import synth

from logs_tools.cli import main
from logs_tools.logfile import LogFile
from logs_tools.plots import load_series

OTHER = "two-islands"       # a built-in scenario: goal (4.5, 0) r 0.2 m, two islands; the logs' world: goal (2.5, 0)


def _summary(capsys: pytest.CaptureFixture[str], *args: str) -> dict:
    assert main(["summary", *args, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_the_recorded_world_wins_over_scenario(mission: synth.Truth, tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    plain = _summary(capsys, str(mission.path))
    s = _summary(capsys, str(mission.path), "--scenario", OTHER)
    assert s["world_source"] == "metadata riskpilot.world"
    assert s["world_note"] == f"--scenario {OTHER} not used: the log records its world (metadata riskpilot.world)"
    assert s["mission"]["goal"] == plain["mission"]["goal"] and s["mission"]["goal"]["x_m"] == 2.5
    assert s["safety"] == plain["safety"]                     # clearance against the log's island, not two-islands'
    assert main(["summary", str(mission.path), "--scenario", OTHER]) == 0
    text = capsys.readouterr().out
    assert f"  note: --scenario {OTHER} not used: the log records its world (metadata riskpilot.world)" in text
    assert plain["world_note"] is None
    # plot: the map is drawn in the log's world, and stderr says the scenario was not used
    with LogFile(mission.path) as log:
        from autopilot.scenario import load_scenario

        assert load_series(log, world=load_scenario(OTHER).world).world.goal.x_m == 2.5
    assert main(["plot", str(mission.path), "-o", str(tmp_path / "png"), "--scenario", OTHER]) == 0
    out, err = capsys.readouterr()
    assert len(out.splitlines()) == 4 and err == (f"riskpilot: note: {mission.path}: --scenario {OTHER} not used: "
                                                  "the log records its world (metadata riskpilot.world)\n")
    # report: the page names where the world came from and carries the note
    assert main(["report", str(mission.path), "-o", str(tmp_path / "r.html"), "--scenario", OTHER]) == 0
    page = (tmp_path / "r.html").read_text(encoding="utf-8")
    assert "world from\nmetadata riskpilot.world" in page and f"--scenario {OTHER} not used" in page


def test_scenario_is_used_for_a_log_without_a_world(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bare, own = tmp_path / "bare.mcap", tmp_path / "own.mcap"
    synth.write_run(bare, 0.01, False, world=False)
    synth.write_run(own, 0.02, False)
    s = _summary(capsys, str(bare), "--scenario", OTHER)
    assert s["world_source"] == f"--scenario {OTHER}" and s["world_note"] is None
    assert s["mission"]["goal"]["x_m"] == 4.5 and s["safety"]["clearance_computed"]
    assert main(["calibrate", str(bare), str(own), "--scenario", OTHER, "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert [run["world_source"] for run in r["runs"]] == [f"--scenario {OTHER}", "metadata riskpilot.world"]
    assert r["world_note"] == f"--scenario {OTHER} used for 1 of 2 logs (the others record their world, which is used)"
