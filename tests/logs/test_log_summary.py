"""`log summary` on the fixture mission: every number is known from how the fixture was built (synth.py)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import synth
from _logs_helpers import run_cli

from logs_tools.logfile import LogFile
from logs_tools.stats import LogHistogram
from logs_tools.summary import Summariser, summarise
from logs_tools.summary_text import format_summary


@pytest.fixture(scope="module")
def summary(mission: synth.Truth) -> dict:
    with LogFile(mission.path) as log:
        return summarise(log)


def _box_clearance(x: float, y: float) -> float:
    """Independent check: distance from a point to the axis-aligned island, minus the footprint."""
    (x0, y0), (x1, y1) = synth.ISLAND.min(axis=0), synth.ISLAND.max(axis=0)
    dx, dy = max(x0 - x, 0.0, x - x1), max(y0 - y, 0.0, y - y1)
    return math.hypot(dx, dy) - 0.15


def test_mission_distance_goal_and_clearance(summary: dict, mission: synth.Truth) -> None:
    m = summary["mission"]
    assert m["cycles"] == synth.N_CYCLES - len(synth.GAP) == 395
    assert m["duration_s"] == pytest.approx((synth.N_CYCLES - 1) * 0.05)
    pos = np.array(mission.positions)
    assert m["distance_m"] == pytest.approx(float(np.hypot(*np.diff(pos, axis=0).T).sum()), abs=1e-4)
    assert m["goal_reached"] is True and m["goal_reached_mode_change"] is True
    assert m["goal"]["final_distance_m"] < 0.3
    sf = summary["safety"]
    assert sf["world_known"] and sf["collisions"] == 0 and sf["collision_cycles"] == 0
    assert sf["min_clearance_m"] == pytest.approx(min(_box_clearance(x, y) for x, y in mission.positions), abs=1e-4)


def test_band_shares_are_the_designed_ones(summary: dict) -> None:
    for axis in ("u_mps", "v_mps", "r_radps", "x_m", "y_m"):
        b = summary["bands"][axis]
        assert (b["cycles"], b["within_1sigma"], b["within_2sigma"]) == (300, 0.5, 0.8), axis
    b = summary["bands"]["psi_rad"]
    assert (b["cycles"], b["within_1sigma"], b["within_2sigma"]) == (300, 0.8, 1.0)


def test_tracking_error_statistics(summary: dict) -> None:
    z = np.repeat(np.array(synth.Z), 30)
    for name, ax in (("along_m", 3), ("cross_m", 4), ("heading_rad", 5)):
        e = np.abs(synth.MEAN[ax] + synth.SD[ax] * synth.Z_SCALE[ax] * z)
        t = summary["tracking"][name]
        assert t["samples"] == 300
        assert t["rms"] == pytest.approx(math.sqrt(float(np.mean(e * e))), rel=1e-5)
        assert t["p95"] == pytest.approx(float(np.sort(e)[math.ceil(0.95 * 300) - 1]), rel=1e-3)
        assert t["max"] == pytest.approx(float(e.max()), rel=1e-6)


def test_loop_health(summary: dict) -> None:
    lp = summary["loop"]
    assert lp["nominal_rate_hz"] == 20.0
    assert lp["achieved_rate_hz"] == pytest.approx(394 / 19.95, rel=1e-4)
    assert lp["jitter_p50_ms"] == pytest.approx(1.0, rel=1e-3)
    assert lp["jitter_p99_ms"] == pytest.approx(20.0, rel=1e-3)       # rank 392 of 395: one of the four 20 ms
    assert lp["jitter_max_ms"] == pytest.approx(30.0)
    assert (lp["overruns"], lp["budget_ms"]) == (2, 25.0)
    assert (lp["counter_gaps"], lp["missing_cycles"], lp["time_gaps"]) == (1, 5, 1)
    assert lp["gaps"] == [{"after_cycle": 359, "next_cycle": 365, "missing": 5, "t_s": 18.25}]
    assert lp["scheduler"] == {"cycles": 400, "misses": 1, "overruns": 2, "skipped": 0, "status_texts_dropped": 0}
    text = format_summary(summary)
    assert "  scheduler: 1 misses, 2 overruns, 0 skipped; 0 failsafe texts dropped\n" in text
    assert "not said" not in text


def test_failsafe_texts_dropped_are_the_last_count_and_stand_out(tmp_path, capsys) -> None:
    """LoopHealth.status_texts_dropped (failsafe status texts dropped before a telemetry message carried them) is
    a running count: the last record's 5, not the sum 7; the text says it on a line of its own."""
    from logs_tools.cli import main

    path = tmp_path / "dropped.mcap"
    synth.write_run(path, 0.001, False, texts_dropped=(0, 2, 5))
    assert main(["summary", str(path), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["loop"]["scheduler"] == {"cycles": 40, "misses": 0, "overruns": 0, "skipped": 0,
                                      "status_texts_dropped": 5}
    assert s["missing_fields"] == {} and s["missing_note"] is None
    assert main(["summary", str(path)]) == 0
    out = capsys.readouterr().out
    assert "  scheduler: 0 misses, 0 overruns, 0 skipped; 5 failsafe texts dropped\n" \
           "  5 failsafe texts not said (the ground station missed them; see /riskpilot/failsafe)\n" in out
    synth.write_run(path, 0.001, False, texts_dropped=(1,))
    assert main(["summary", str(path)]) == 0
    assert "  1 failsafe text not said (the ground station missed it; see /riskpilot/failsafe)\n" in \
        capsys.readouterr().out


def test_mode_failsafe_and_plan_timeline(summary: dict, mission: synth.Truth) -> None:
    ch = summary["modes"]["changes"]
    assert [(c["t_s"], c["old"], c["new"]) for c in ch] == [(0.5, "HOLD", "HOLD"), (1.0, "HOLD", "AUTO"),
                                                           (17.0, "AUTO", "HOLD")]
    assert summary["modes"]["cycles_by_mode"] == {"HOLD": 75, "AUTO": 320}
    fs = summary["failsafes"]["events"]
    assert [(f["t_s"], f["raised"], f["cleared"], f["action"]) for f in fs] == [
        (10.0, ["gcs_lost"], [], "slow"), (11.0, [], ["gcs_lost"], "none")]
    pl = summary["plans"]
    assert (pl["requests"], pl["replans"], pl["adopted"], pl["dropped"], pl["refused"]) == (2, 1, 1, 1, 0)
    first, second = pl["list"]
    assert (first["code"], first["outcome"], first["reason"], first["t_adopted_s"]) == (mission.codes[0], "adopted",
                                                                                       "new_goal", 2.0)
    assert first["p_hit"] == pytest.approx(mission.p_hits[0], rel=1e-6, abs=1e-12)
    assert (second["reason"], second["outcome"]) == ("periodic", "dropped")


def test_links_thruster_recorder(summary: dict) -> None:
    lk = summary["links"]
    assert (lk["rejected_total"], lk["security_rejects"], lk["bus_errors"]) == (7, 4, 4)
    assert lk["topics"]["/riskpilot/link/gcs"]["rejected"] == synth.LINK_GCS
    assert summary["thruster"]["max_abs_thrust_n"] == 2.0
    assert summary["recorder"]["dropped_full_count"] == 0


def test_thruster_status_reports_their_hottest_and_each_fault_with_its_times(summary: dict) -> None:
    """/riskpilot/thruster_status: 200 reports (every other cycle of 400), temperature 20 + 0.1 k up to k = 398,
    OVERTEMP on cycles 280-299, so one episode from t 14.0 s to the first clean report at t 15.0 s."""
    th = summary["thruster"]
    assert th["status_reports"] == synth.N_CYCLES // synth.STATUS_EVERY == 200
    assert th["max_temperature_c"] == pytest.approx(20.0 + 0.1 * 398)
    assert th["max_abs_rpm"] == pytest.approx(100.0 * 398)
    assert th["faults_total"] == 1
    assert th["faults"] == [{"t_s": 14.0, "end_t_s": 15.0, "fault": "OVERTEMP", "code": 1}]
    text = format_summary(summary)
    assert "  status: 200 reports, max temperature 59.8 degC, max |rpm| 39800, 1 fault episodes" in text
    assert "t   14.00 s  fault OVERTEMP (code 1) until t 15.00 s" in text


def test_log_without_world_or_links_says_so(tmp_path) -> None:
    path = tmp_path / "bare.mcap"
    synth.write_run(path, 0.01, False, world=False)
    with LogFile(path) as log:
        s = summarise(log)
    assert s["safety"]["world_known"] is False and "no world" in s["safety"]["note"]
    assert s["mission"]["goal_reached"] is None
    assert s["links"] == {"topics": {}, "note": "no link statistics recorded"}
    assert s["estimator"] == {"sensors": {}, "note": "no estimator statistics recorded"}
    assert "estimator: no estimator statistics recorded" in format_summary(s)
    assert s["thruster"]["status_reports"] == 0 and s["thruster"]["faults"] == []
    assert "  status: none recorded on /riskpilot/thruster_status" in format_summary(s)


def test_cli_json_and_text(mission: synth.Truth) -> None:
    proc = run_cli("log", "summary", str(mission.path), "--json", module="riskpilot")
    assert proc.returncode == 0, proc.stderr
    s = json.loads(proc.stdout)
    assert s["bands"]["x_m"]["within_1sigma"] == 0.5 and s["loop"]["missing_cycles"] == 5
    proc = run_cli("summary", str(mission.path))
    assert proc.returncode == 0 and proc.stderr == ""
    assert "cycle counter gaps 1 (5 cycles missing)" in proc.stdout
    assert "x_m      1 sd   50.0 %   2 sd   80.0 %" in proc.stdout


def test_memory_stays_flat_with_many_gaps() -> None:
    s = Summariser(max_events=50)
    nan6 = dict.fromkeys(("u_mps", "v_mps", "r_radps", "x_m", "y_m", "psi_rad"))
    for k in range(20000):
        s.cycle({"t_ns": k * 2 * 10**7, "cycle": 2 * k, "mode": "AUTO", "state": {"x_m": k * 0.01, "y_m": 0.0},
                 "maneuver_index": 0, "plan_id": 1, "cmd_thrust_n": 1.0, "cmd_limited": False, "cmd_sent": True,
                 "cmd_enable": True, "error": nan6, "predicted_mean": nan6, "predicted_sd": nan6})
    r = s.result()
    assert r["loop"]["counter_gaps"] == 19999 and len(r["loop"]["gaps"]) == 50
    assert r["mission"]["distance_m"] == pytest.approx(199.99)


def test_log_histogram_percentiles_within_resolution() -> None:
    rng = np.random.default_rng(3)
    v = rng.lognormal(-3.0, 1.5, 50000)
    h = LogHistogram()
    for part in np.array_split(v, 7):
        h.add(part)
    for q in (1, 50, 95, 99, 99.9):
        exact = float(np.sort(v)[math.ceil(q / 100 * len(v)) - 1])
        assert h.percentile(q) == pytest.approx(exact, rel=1e-3)
    assert h.max == v.max() and h.rms == pytest.approx(math.sqrt(float(np.mean(v * v))))


def test_refused_requests_are_listed_under_the_modes() -> None:
    """/riskpilot/mode_refusal (autopilot.records.ModeRefusalRecord): what the ground station asked and was refused."""
    from logs_tools.summary_text import _modes_and_failsafes

    s = Summariser(max_events=1)
    s.start_at(0)
    for k, (req, why) in enumerate((("AUTO", "AUTO needs the vessel armed"), ("ARM", "pre-arm checks failed: x"))):
        s.refusal({"t_ns": (k + 1) * 10**9, "requested": req, "refused_because": why, "reason": "ground station",
                   "mode": "HOLD", "armed": False, "source": "gcs"})
    m = s.result()["modes"]
    assert m["refusals_total"] == 2 and m["refusals"] == [
        {"t_s": 1.0, "requested": "AUTO", "because": "AUTO needs the vessel armed", "mode": "HOLD", "source": "gcs"}]
    text = "\n".join(_modes_and_failsafes(s.result(), 5))
    assert "refused requests: 2" in text and "AUTO refused in HOLD: AUTO needs the vessel armed" in text
