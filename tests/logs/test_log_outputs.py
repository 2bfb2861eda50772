"""`log plot`, `log report`, `log export` and `log calibrate` on the fixture logs."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
import synth
from _logs_helpers import RUNS

from logs_tools.calibrate import calibrate, format_calibration
from logs_tools.cli import main

PNG = b"\x89PNG\r\n\x1a\n"


def test_plot_writes_four_pngs(mission: synth.Truth, tmp_path: Path, capsys) -> None:
    assert main(["plot", str(mission.path), "-o", str(tmp_path / "png")]) == 0
    names = sorted(p.name for p in (tmp_path / "png").iterdir())
    assert names == ["loop_timing.png", "map.png", "thruster.png", "tracking_error.png"]
    for n in names:
        data = (tmp_path / "png" / n).read_bytes()
        assert data.startswith(PNG) and len(data) > 10_000
    assert len(capsys.readouterr().out.splitlines()) == 4


def test_plot_of_a_log_without_cycles_is_one_line_and_leaves_no_directory(tmp_path: Path, capsys) -> None:
    from autopilot.clock import SimClock

    rec = synth._recorder(tmp_path / "empty.mcap", SimClock(0), None)
    rec.start()
    rec.close()
    assert main(["plot", str(tmp_path / "empty.mcap"), "-o", str(tmp_path / "png")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "has no control cycles" in err
    assert not (tmp_path / "png").exists()


def test_report_is_one_self_contained_page(mission: synth.Truth, tmp_path: Path) -> None:
    out = tmp_path / "report.html"
    assert main(["report", str(mission.path), "-o", str(out)]) == 0
    page = out.read_text(encoding="utf-8")
    assert page.count("src='data:image/png;base64,") == 4
    assert "http://" not in page.replace("https://", "") and "<link" not in page and "<script" not in page
    assert mission.codes[0] in page and "cycle counter gaps 1 (5 cycles missing)" in page
    # the link counters in the facts table (the synthetic log's GCS link refused unsigned and badly signed packets)
    assert "<th>links</th><td class='bad'>" in page and "packets rejected" in page
    assert "<th>estimator</th><td class=''>no estimator statistics recorded</td>" in page


def test_report_of_a_lockstep_log_lists_the_estimator_gate(tmp_path: Path) -> None:
    from hil_sim.lockstep import run_mission

    log = tmp_path / "m.mcap"
    run_mission("two-islands", seed=1, max_time_s=6.0, record_path=log)
    out = tmp_path / "report.html"
    assert main(["report", str(log), "-o", str(out)]) == 0
    page = out.read_text(encoding="utf-8")
    assert "0 measurements rejected by the gate (rejected/received: gnss 0/" in page and "yaw_rate 0/" in page
    assert "<th>links</th><td class=''>0 packets rejected" in page


def test_export_csv_flattens_with_units(mission: synth.Truth, tmp_path: Path) -> None:
    topics = ["/riskpilot/cycle", "/riskpilot/plan", "/riskpilot/link/gcs"]
    assert main(["export", str(mission.path), "--topics", *topics, "--format", "csv", "-o", str(tmp_path)]) == 0
    with (tmp_path / "riskpilot_cycle.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 395
    cycles = [int(r["cycle [1]"]) for r in rows]
    assert cycles == [k for k in range(synth.N_CYCLES) if k not in synth.GAP]
    assert rows[0]["predicted_sd.x_m [m]"] == ""                       # NaN (null) -> empty cell
    assert float(rows[100]["predicted_sd.x_m [m]"]) == synth.SD[3]
    assert rows[100]["state.cov_upper [SI^2 over (x m, y m, heading rad, u m/s, v m/s, r rad/s)]"] == "[]"
    with (tmp_path / "riskpilot_plan.csv").open() as f:
        plan = list(csv.DictReader(f))
    assert [p["event"] for p in plan] == ["requested", "result", "adopted", "requested", "result", "dropped"]
    assert json.loads(plan[1]["maneuvers"])[0]["letter"] == mission.codes[0][0]
    with (tmp_path / "riskpilot_link_gcs.csv").open() as f:
        link = list(csv.DictReader(f))
    assert json.loads(link[-1]["rejected [1]"]) == synth.LINK_GCS


def test_calibrate_coverage_quantiles_and_reliability(mission: synth.Truth, runs: list[Path]) -> None:
    r = calibrate([mission.path])
    x = r["axes"]["x_m"]
    assert x["samples"] == 300
    # |z| of the designed pattern within 0.674, 0.994, 1.645, 1.960: 3, 5, 7, 8 of 10
    assert [c["observed"] for c in x["coverage"]] == pytest.approx([0.3, 0.5, 0.7, 0.8])
    assert x["z_mean"] == pytest.approx(0.3)
    median = next(q for q in x["quantiles"] if q["p"] == 0.5)
    assert median["observed_z"] == pytest.approx(0.1, abs=0.005) and median["predicted_z"] == 0.0
    assert sum(x["pit_histogram"]) == 300
    r = calibrate(runs)
    risk = r["risk"]
    assert risk["runs"] == len(RUNS) and risk["observed_collisions"] == 2
    assert risk["expected_collisions"] == pytest.approx(sum(p for p, _ in RUNS))
    bins = {(b["p_hit_lo"], b["p_hit_hi"]): (b["runs"], b["collisions"]) for b in risk["bins"]}
    assert bins == {(0.0, 0.001): (1, 0), (0.001, 0.01): (2, 0), (0.01, 0.05): (2, 1), (0.2, 0.5): (2, 1)}
    assert risk["brier"] == pytest.approx(sum((p - h) ** 2 for p, h in RUNS) / len(RUNS))
    text = format_calibration(r)
    assert "predicted P(hit) vs observed collisions: 7 runs" in text


def test_calibrate_cli_json(runs: list[Path], capsys) -> None:
    assert main(["calibrate", *map(str, runs[:3]), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["files"] == 3 and out["risk"]["observed_collisions"] == 0


def test_progress_only_when_asked(mission: synth.Truth, capsys) -> None:
    assert main(["summary", str(mission.path)]) == 0
    assert capsys.readouterr().err == ""            # stderr is not a terminal here
    assert main(["summary", str(mission.path), "--progress"]) == 0
    err = capsys.readouterr().err
    assert err.startswith("\rsummary: ") and err.endswith("\n") and "Traceback" not in err
