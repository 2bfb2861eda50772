"""Logs whose records lack a field, as a log written by another software version would (synth.rewrite of the mission
log, read back from the file): every tool either shows the field as missing (n/a, with a note naming topic and
field) or says in one sentence which field of which topic it needs, exit status 2, never a traceback."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
import synth

from logs_tools.cli import main
from logs_tools.logfile import LogError, LogFile
from logs_tools.summary import Summariser

TOOLS = {
    "summary": lambda f, o: ["summary", f],
    "plot": lambda f, o: ["plot", f, "-o", o],
    "report": lambda f, o: ["report", f, "-o", o + ".html"],
    "calibrate": lambda f, o: ["calibrate", f],
    "replay": lambda f, o: ["replay", f, "--limit", "1"],
}


@pytest.fixture(scope="module")
def edited(mission: synth.Truth, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("edited")

    def no_position(topic: str, rec: dict[str, Any]) -> dict[str, Any]:
        if topic == "/riskpilot/cycle":
            rec["state"]["x_m"] = rec["state"]["y_m"] = None      # (JSON null: NaN in the recorder's encoding)
        return rec

    edits = {"no_code": synth.without("/riskpilot/plan", "code"),
             "no_sd": synth.without("/riskpilot/cycle", "predicted_sd"),
             "no_state": synth.without("/riskpilot/cycle", "state"),
             "no_request_id": synth.without("/riskpilot/plan", "request_id"),
             "no_position": no_position,
             "no_texts_dropped": synth.without("/riskpilot/health", "status_texts_dropped"),
             "no_texts_dropped_nor_misses": synth.without("/riskpilot/health", "status_texts_dropped", "misses"),
             "no_link_counts": lambda t, d: synth.without("/riskpilot/health", "misses")(
                 t, synth.without("/riskpilot/link/thruster", "tx", "bus_errors", "rejected")(t, d))}
    out = {}
    for name, edit in edits.items():
        out[name] = d / f"{name}.mcap"
        synth.rewrite(mission.path, out[name], edit)
    return out


def _run(args: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    rc = main(args)
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    return rc, out, err


def test_a_plan_result_without_its_code_is_n_a_in_every_tool(edited: dict[str, Path], tmp_path: Path,
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    """KeyError: 'code' in summary, report, plot, calibrate and replay."""
    log = str(edited["no_code"])
    for name, args in TOOLS.items():
        rc, out, err = _run(args(log, str(tmp_path / name)), capsys)
        assert rc == 0, (name, err)
    rc, out, _ = _run(["summary", log, "--json"], capsys)
    s = json.loads(out)
    assert s["missing_fields"] == {"/riskpilot/plan": {"code": 2}}
    assert [(r["code"], r["status"], r["outcome"]) for r in s["plans"]["list"]] == \
        [(None, "exact", "adopted"), (None, "exact", "dropped")]
    rc, out, _ = _run(["summary", log], capsys)
    assert "  note: records without fields the tools read (a log of another software version?), shown as n/a: " \
           "/riskpilot/plan 'code' missing in 2 messages (of 6 on the topic)" in out
    assert "  #1   t    1.00 s  new_goal          exact      n/a            P(hit)" in out
    rc, out, _ = _run(["replay", log], capsys)
    assert "2 not replayable" in out and out.count("why: not replayed: the logged result has no 'code'") == 2


def test_a_cycle_without_predicted_sd_has_no_bands_and_says_why(edited: dict[str, Path], tmp_path: Path,
                                                               capsys: pytest.CaptureFixture[str]) -> None:
    """KeyError: 'predicted_sd' in plot and report; the summary's bands were n/a without a word why."""
    log = str(edited["no_sd"])
    rc, out, err = _run(["summary", log, "--json"], capsys)
    s = json.loads(out)
    assert rc == 0 and s["missing_fields"] == {"/riskpilot/cycle": {"predicted_sd": 395}}
    assert all(b["cycles"] == 0 for b in s["bands"].values()) and s["tracking"]["cross_m"]["samples"] == 300
    rc, out, err = _run(["plot", log, "-o", str(tmp_path / "png")], capsys)
    assert rc == 0 and len(out.splitlines()) == 4
    assert err == (f"riskpilot: note: {log}: records without fields the tools read (a log of another software "
                   "version?), shown as n/a: /riskpilot/cycle 'predicted_sd' missing in 395 messages (of 395 on the "
                   "topic)\n")
    rc, out, err = _run(["report", log, "-o", str(tmp_path / "r.html")], capsys)
    assert rc == 0 and "&#x27;predicted_sd&#x27; missing in 395 messages" in (tmp_path / "r.html").read_text()
    rc, out, err = _run(["calibrate", log], capsys)        # nothing to calibrate: one sentence naming the field
    assert rc == 2 and err.count("\n") == 1 and "predicted_sd" in err


@pytest.mark.parametrize("tool", ["summary", "plot", "report", "calibrate"])
def test_a_cycle_without_state_is_one_sentence_naming_topic_and_field(tool: str, edited: dict[str, Path],
                                                                      tmp_path: Path,
                                                                      capsys: pytest.CaptureFixture[str]) -> None:
    """The summary said '0 m travelled' (msgspec's defaults stood in for the position), plot gave KeyError: 'state'."""
    log = edited["no_state"]
    rc, out, err = _run(TOOLS[tool](str(log), str(tmp_path / "o")), capsys)
    assert rc == 2 and out == "" and err.count("\n") == 1, err
    assert err == (f"riskpilot: error: {log}: a message on /riskpilot/cycle (log time 1000000000 ns) has no field "
                   "'state', which the log tools need; the log was written by another software version or is "
                   "damaged\n")
    assert not (tmp_path / "o").exists() and not (tmp_path / "o.html").exists()


@pytest.mark.parametrize("tool", ["summary", "plot", "replay"])
def test_a_plan_event_without_request_id_is_one_sentence(tool: str, edited: dict[str, Path], tmp_path: Path,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, err = _run(TOOLS[tool](str(edited["no_request_id"]), str(tmp_path / "o")), capsys)
    assert rc == 2 and err.count("\n") == 1, err
    assert "a message on /riskpilot/plan" in err and "has no field 'request_id', which the log tools need" in err


def test_cycles_without_any_position_give_no_distance_and_no_collision_verdict(
        edited: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    """Every position null: '0 m travelled', the goal 'NOT reached' and '0 collisions', all junk."""
    rc, out, _ = _run(["summary", str(edited["no_position"]), "--json"], capsys)
    s = json.loads(out)
    m, sf = s["mission"], s["safety"]
    assert m["positions"] == 0 and m["distance_m"] is None
    assert m["goal_reached"] is True and m["goal_reached_mode_change"]     # only the mode change says so
    assert sf["world_known"] and not sf["clearance_computed"] and "records a position" in sf["note"]
    rc, out, _ = _run(["summary", str(edited["no_position"])], capsys)
    assert "distance travelled n/a m" in out and "no cycle on /riskpilot/cycle records a position" in out
    rc, out, _ = _run(["calibrate", str(edited["no_position"]), "--json"], capsys)
    assert rc == 0 and json.loads(out)["runs"][0]["collided"] is None


def test_the_dict_reader_without_msgspec_reads_the_same_fields(edited: dict[str, Path]) -> None:
    """Without msgspec the summary reads cycles as dicts (Summariser.cycle): the same needed and missing fields."""
    from logs_tools.typed import RecordFields

    with LogFile(edited["no_sd"]) as log:
        s = Summariser(fields=RecordFields(log.path))
        for _topic, _t, d in log.messages(["/riskpilot/cycle"]):
            s.cycle(d)
    r = s.result()
    assert r["missing_fields"] == {"/riskpilot/cycle": {"predicted_sd": 395}} and r["mission"]["cycles"] == 395
    assert r["bands"]["x_m"]["cycles"] == 0 and r["tracking"]["cross_m"]["samples"] == 300
    with LogFile(edited["no_state"]) as log:
        s = Summariser(fields=RecordFields(log.path))
        with pytest.raises(LogError, match=r"a message on /riskpilot/cycle has no field 'state', which the log tools"):
            for _topic, _t, d in log.messages(["/riskpilot/cycle"]):
                s.cycle(d)


def test_link_and_health_records_without_counts_show_n_a_and_are_counted(edited: dict[str, Path],
                                                                        capsys: pytest.CaptureFixture[str]) -> None:
    """A LinkStats without tx, bus_errors and rejected, a LoopHealth without misses: the summary showed 0 (a
    link that sent nothing, no bus error) and said nothing; now n/a, left out of the totals, and named in the note."""
    log = str(edited["no_link_counts"])
    rc, out, _ = _run(["summary", log, "--json"], capsys)
    assert rc == 0
    s = json.loads(out)
    n_thr = s["missing_fields"]["/riskpilot/link/thruster"]
    assert set(n_thr) == {"tx", "bus_errors", "rejected"} and len(set(n_thr.values())) == 1 and n_thr["tx"] > 0
    assert s["missing_fields"]["/riskpilot/health"] == {"misses": 1}
    thr, gcs = s["links"]["topics"]["/riskpilot/link/thruster"], s["links"]["topics"]["/riskpilot/link/gcs"]
    assert thr["tx"] is None and thr["bus_errors"] is None and thr["rejected"] == {} and thr["rx"] > 0
    assert s["links"]["bus_errors"] == gcs["bus_errors"] and s["links"]["rejected_total"] == gcs["rejected_total"]
    assert s["loop"]["scheduler"] == {"cycles": 400, "misses": None, "overruns": 2, "skipped": 0,
                                      "status_texts_dropped": 0}
    rc, out, _ = _run(["summary", log], capsys)
    assert f"  /riskpilot/link/thruster: rx {thr['rx']}, tx n/a, none rejected, bus errors n/a" in out
    assert "  scheduler: n/a misses, 2 overruns, 0 skipped" in out
    assert "/riskpilot/health 'misses' missing in 1 messages (of 1 on the topic)" in out


def test_health_without_status_texts_dropped_is_n_a_in_place_not_in_the_note(edited: dict[str, Path],
                                                                             capsys: pytest.CaptureFixture[str]) -> None:
    """A LoopHealth from before the loop counted dropped failsafe texts (every log before that version): the count
    is n/a (null), never 0, and the line says why; it is not named in the note, which every such log would
    otherwise carry, so the note still appears only for a real gap ('misses' here) and names only that."""
    rc, out, _ = _run(["summary", str(edited["no_texts_dropped"]), "--json"], capsys)
    s = json.loads(out)
    assert rc == 0 and s["loop"]["scheduler"] == {"cycles": 400, "misses": 1, "overruns": 2, "skipped": 0,
                                                  "status_texts_dropped": None}
    assert s["missing_fields"] == {} and s["missing_note"] is None
    rc, out, _ = _run(["summary", str(edited["no_texts_dropped"])], capsys)
    assert "  scheduler: 1 misses, 2 overruns, 0 skipped; failsafe texts dropped n/a (not counted by the " \
           "software that wrote this log)\n" in out
    assert "note:" not in out and "not said" not in out and "0 failsafe texts" not in out
    rc, out, _ = _run(["summary", str(edited["no_texts_dropped_nor_misses"]), "--json"], capsys)
    s = json.loads(out)
    assert s["loop"]["scheduler"]["misses"] is None and s["loop"]["scheduler"]["status_texts_dropped"] is None
    assert s["missing_fields"] == {"/riskpilot/health": {"misses": 1}}
    assert s["missing_note"].endswith("/riskpilot/health 'misses' missing in 1 messages (of 1 on the topic)")
