"""The thruster's own feedback in the log (/riskpilot/thruster_status, once per new report) and its fault named in
what the ground station is told (the failsafe reason, the mode change, the telemetry's status text), flown in the
lockstep simulator."""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import replace

import pytest
from _water import open_water
from mcap.reader import make_reader

from autopilot.loop import TOPIC_HEALTH, AutopilotConfig
from autopilot.loop_config import LoopConfig
from autopilot.messages import Severity, StatusText, ThrusterFault
from autopilot.records import TOPIC_CYCLE, TOPIC_FAILSAFE, TOPIC_THRUSTER_STATUS
from autopilot.status_texts import StatusTexts
from hil_sim.lockstep import Mission, run_mission, waves_config
from planner.search import Planner
from planner.trims import TrimLibrary

T_INJECT = 8.0       # s: flying the first plan by then
PERIOD_NS = 50_000_000


@pytest.fixture(scope="module")
def water():
    sc = open_water()
    trims = TrimLibrary(sc.vessel)
    return sc, trims, Planner(trims)


def _read(path: str) -> dict[str, list[dict]]:
    out: dict[str, list[dict]] = {}
    with open(path, "rb") as f:
        for _schema, channel, message in make_reader(f).iter_messages(log_time_order=True):
            out.setdefault(channel.topic, []).append(json.loads(message.data))
    return out


def _fault(code: ThrusterFault) -> Callable[[Mission], None]:
    """An injection: the simulator's thruster reports `code`."""
    def inject(m: Mission) -> None:
        m.sim.set_faults(thruster_failed=True, thruster_fault_code=code)
    return inject


def _keeping(seen: list[Mission]) -> Callable[[Mission], None]:
    """An injection: the ground station keeps its telemetry, and the mission is kept in `seen`."""
    def keep(m: Mission) -> None:
        m.gcs.keep_telemetry = 100_000
        seen.append(m)
    return keep


def test_every_new_status_is_recorded_once_with_its_own_time_and_the_command_before_it(water, tmp_path) -> None:
    """Lockstep reads a new status every cycle; while the thruster link is cut (0.3 s, below thruster_lost_s) the
    link keeps returning its last report, which is not recorded again.  The OVERTEMP the simulator's thruster
    reports afterwards is in the records with its name and code."""
    sc, trims, planner = water

    def cut(m: Mission) -> None:
        m.thruster.link_up = False

    def restore(m: Mission) -> None:
        m.thruster.link_up = True

    r = run_mission(sc, waves_config("none", 3), 3, max_time_s=T_INJECT + 1.0, trims=trims, planner=planner,
                    record_path=tmp_path / "run.mcap",
                    injections=[(5.0, cut), (5.3, restore), (T_INJECT, _fault(ThrusterFault.OVERTEMP))])
    assert r.log_error == "" and len(r.log_files) == 1
    topics = _read(r.log_files[0])
    cycles, status = topics[TOPIC_CYCLE], topics[TOPIC_THRUSTER_STATUS]
    st_times = [s["status_t_ns"] for s in status]
    assert st_times == sorted(set(st_times))                 # each report once
    cut_cycles = [c for c in cycles if 5.0e9 <= c["t_ns"] < 5.3e9]
    assert len(cut_cycles) == 6
    assert not [s for s in status if 5.0e9 <= s["t_ns"] < 5.3e9]        # nothing new while cut (cut before 5.0 s)
    assert len(status) == len(cycles) - len(cut_cycles)      # one report per cycle otherwise
    # lockstep stamps a report when the loop reads it: its own time is the cycle's; the command before it is the
    # last one put on the wire (the previous cycle's, but for the first report after the cut: the last before it)
    on_wire = [(c["t_ns"], c["cmd_azimuth_rad"]) for c in cycles if c["cmd_sent"]]
    assert len(on_wire) == len(cycles) - len(cut_cycles)
    for s in status[1:]:
        assert s["status_t_ns"] == s["t_ns"]
        assert s["cmd_azimuth_rad"] == [a for t, a in on_wire if t < s["t_ns"]][-1]
    assert status[0]["cmd_azimuth_rad"] is None              # no command before the first report (NaN -> null)
    faults = [s for s in status if s["fault"] != "OK"]
    assert faults and {(s["fault"], s["fault_code"]) for s in faults} == {("OVERTEMP", 1)}
    assert faults[0]["t_ns"] - int(T_INJECT * 1e9) <= PERIOD_NS
    ok = [s for s in status if s["fault"] == "OK"]
    assert ok and all(s["fault_code"] == 0 for s in ok)
    assert all(s["temperature_c"] == pytest.approx(20.0, abs=5.0) for s in status)
    # the failsafe record names the fault
    fs = [e for e in topics[TOPIC_FAILSAFE] if "thruster_fault" in e["raised"]]
    assert fs and fs[0]["reasons"].startswith("thruster_fault OVERTEMP (code 1) -> zero_thrust")


def test_the_thruster_fault_is_named_in_the_mode_change_and_the_status_text(water) -> None:
    sc, trims, planner = water
    seen: list[Mission] = []
    r = run_mission(sc, waves_config("none", 3), 3, max_time_s=T_INJECT + 1.0, trims=trims, planner=planner,
                    injections=[(0.0, _keeping(seen)), (T_INJECT, _fault(ThrusterFault.STALL))])
    assert "thruster_fault" in r.failsafes
    said = "thruster_fault STALL (code 3) -> zero_thrust"
    assert any(s.startswith("AUTO->HOLD") and "failsafe: " + said in s for s in r.modes), r.modes
    texts = [st.text for t in seen[0].gcs.telemetry for st in t.status_texts]
    assert texts and texts[0] == said


def test_status_texts_telemetry_could_not_carry_are_counted_in_the_telemetry_and_the_recorded_health(water,
                                                                                                       tmp_path) -> None:
    """With room for one transition per telemetry message (16 onboard), a fault raised and cleared between two
    messages leaves its clearing in the telemetry and one dropped text counted there and in /riskpilot/health."""
    sc, trims, planner = water
    seen = []

    def keep(m: Mission) -> None:
        m.gcs.keep_telemetry = 100_000
        m.autopilot.status_texts = StatusTexts(capacity=1)
        seen.append(m)

    def repaired(m: Mission) -> None:
        m.sim.set_faults(thruster_failed=False)

    r = run_mission(sc, waves_config("none", 3), 3, max_time_s=T_INJECT + 3.0, trims=trims, planner=planner,
                    record_path=tmp_path / "run.mcap", config=AutopilotConfig(loop=replace(LoopConfig(), telemetry_hz=0.2)),
                    injections=[(0.0, keep), (T_INJECT - 2.5, _fault(ThrusterFault.STALL)), (T_INJECT - 2.0, repaired)])
    said = [(t.status_texts, t.status_texts_dropped) for t in seen[0].gcs.telemetry if t.status_texts]
    assert said == [((StatusText("failsafe cleared: thruster_fault", Severity.INFO),), 1)]
    health = _read(r.log_files[0])[TOPIC_HEALTH]
    assert health[0]["status_texts_dropped"] == 0 and health[-1]["status_texts_dropped"] == 1


def test_a_new_fault_code_of_an_active_fault_is_recorded_and_said(water, tmp_path) -> None:
    """OVERTEMP, then STALL while thruster_fault stays active: the failsafe log has an event for each reason (the
    second raises and clears nothing), and the ground station is told both, in that order."""
    sc, trims, planner = water
    seen: list[Mission] = []
    r = run_mission(sc, waves_config("none", 3), 3, max_time_s=T_INJECT + 2.0, trims=trims, planner=planner,
                    record_path=tmp_path / "run.mcap",
                    injections=[(0.0, _keeping(seen)), (T_INJECT, _fault(ThrusterFault.OVERTEMP)),
                                (T_INJECT + 1.0, _fault(ThrusterFault.STALL))])
    events = [e for e in _read(r.log_files[0])[TOPIC_FAILSAFE] if "thruster_fault" in e["active"]]
    reasons = [e["reasons"].split(";")[0] for e in events]
    assert reasons[:2] == ["thruster_fault OVERTEMP (code 1) -> zero_thrust", "thruster_fault STALL (code 3) -> zero_thrust"]
    assert events[0]["raised"] == ["thruster_fault"] and events[1]["raised"] == [] and events[1]["cleared"] == []
    assert events[1]["t_ns"] - int((T_INJECT + 1.0) * 1e9) <= 2 * PERIOD_NS
    texts = [st.text for t in seen[0].gcs.telemetry for st in t.status_texts if "thruster_fault" in st.text]
    assert texts[:2] == reasons[:2]


def test_describe_names_every_code_of_the_dbc_table() -> None:
    assert ThrusterFault.OVERTEMP.describe() == "OVERTEMP (code 1)"
    assert [f.describe() for f in ThrusterFault][-1] == "UNDERVOLTAGE (code 7)"
