"""The health the loop's telemetry carries (Telemetry.failsafes, failsafe_action, prearm_ok, bounds), flown in the
lockstep simulator: each telemetry message has the failsafes of the loop's decision when it was sent, so a ground
station that connects after the failsafe's status text was said still learns of it (drivers/mavlink_health.py)."""

from __future__ import annotations

import pytest
from _water import open_water

from autopilot.failsafe import FailsafeDecision
from autopilot.messages import Telemetry, ThrusterFault
from hil_sim.lockstep import Mission, run_mission, waves_config
from planner.search import Planner
from planner.trims import TrimLibrary

T_FAULT, T_REPAIR, T_END = 6.0, 7.5, 10.0


@pytest.fixture(scope="module")
def water():
    sc = open_water()
    trims = TrimLibrary(sc.vessel)
    return sc, trims, Planner(trims)


def test_telemetry_failsafes_follow_the_decision_through_a_thruster_fault_and_its_clearing(water) -> None:
    sc, trims, planner = water
    sent: list[tuple[Telemetry, FailsafeDecision | None]] = []

    def tap(m: Mission) -> None:
        send, ap = m.gcs.send_telemetry, m.autopilot

        def both(tel: Telemetry) -> None:
            sent.append((tel, ap.decision))
            send(tel)

        m.gcs.send_telemetry = both  # type: ignore[method-assign]

    def overtemp(m: Mission) -> None:
        m.sim.set_faults(thruster_failed=True, thruster_fault_code=ThrusterFault.OVERTEMP)

    def repaired(m: Mission) -> None:
        m.sim.set_faults(thruster_failed=False)

    r = run_mission(sc, waves_config("none", 3), 3, max_time_s=T_END, stop_at_goal=False, trims=trims,
                    planner=planner, injections=[(0.0, tap), (T_FAULT, overtemp), (T_REPAIR, repaired)])
    assert "thruster_fault" in r.failsafes
    assert len(sent) > 20
    for tel, d in sent:
        assert d is not None
        assert tel.failsafes == tuple(sorted(d.active))
        assert tel.failsafe_action == d.action.value
        assert tel.bounds                                   # the open-water box
    faulted = [tel for tel, _ in sent if "thruster_fault" in tel.failsafes]
    assert faulted and all(tel.failsafe_action == "zero_thrust" and tel.prearm_ok is False for tel in faulted)
    assert faulted[0].armed                                 # zero_thrust: stopped, still armed
    assert faulted[0].t_ns - T_FAULT * 1e9 <= 1.0e9
    before = [tel for tel, _ in sent if tel.t_ns < T_FAULT * 1e9 and tel.armed]
    assert before and all(tel.failsafes == () and tel.failsafe_action == "none" for tel in before)
    after = [tel for tel, _ in sent if tel.t_ns > faulted[-1].t_ns]
    assert after and after[-1].failsafes == () and after[-1].prearm_ok is True


def test_logging_health_follows_a_real_recorder_through_drops_and_a_full_disk(tmp_path) -> None:
    """LoggingHealth (Telemetry.logging_ok): None without a recorder; True while the log is written; False for
    LOGGING_BAD_S after messages were refused (here: before it started), then True again; False for good once a full disk
    failed the log."""
    from pathlib import Path

    from autopilot.clock import SimClock
    from autopilot.loop_records import LOGGING_BAD_S, LoggingHealth
    from autopilot.recorder import Recorder, RecorderState
    from autopilot.records import ModeChange

    assert LoggingHealth(None).ok(0) is None and LoggingHealth(object()).ok(0) is None
    clock = SimClock()
    rec = Recorder(tmp_path / "q.mcap", clock)        # not started yet: it refuses every message
    rec.register("/m", ModeChange)
    lh = LoggingHealth(rec)
    assert lh.ok(0) is True
    results = [rec.write("/m", ModeChange(i, "HOLD", "AUTO", "test")) for i in range(4)]
    assert results == [False] * 4 and rec.health().dropped == 4
    bad = round(LOGGING_BAD_S * 1e9)
    assert lh.ok(1) is False and lh.ok(bad) is False and lh.ok(bad + 1) is True
    rec.close()
    if not Path("/dev/full").exists():
        pytest.skip("/dev/full is not available")
    full = Recorder(tmp_path / "f.mcap", clock, chunk_size=2048, inline=True,
                    opener=lambda p: open("/dev/full", "wb"))  # noqa: SIM115 - a real full device
    full.register("/m", ModeChange)
    full.start()
    lh = LoggingHealth(full)
    assert lh.ok(0) is True
    for _ in range(400):
        clock.advance_ns(20_000_000)
        full.write("/m", ModeChange(clock.now_ns(), "HOLD", "AUTO", "x" * 40))
    assert full.health().state is RecorderState.FAILED
    assert lh.ok(1) is False and lh.ok(100 * bad) is False
    full.close()


@pytest.mark.parametrize("record", [False, True])
def test_telemetry_says_whether_the_loop_logs(water, tmp_path, record: bool) -> None:
    sc, trims, planner = water
    sent: list[Telemetry] = []

    def tap(m: Mission) -> None:
        send = m.gcs.send_telemetry

        def keep(tel: Telemetry) -> None:
            sent.append(tel)
            send(tel)

        m.gcs.send_telemetry = keep  # type: ignore[method-assign]

    run_mission(sc, waves_config("none", 3), 3, max_time_s=3.0, stop_at_goal=False, trims=trims, planner=planner,
                record_path=tmp_path / "run.mcap" if record else None, injections=[(0.0, tap)])
    assert len(sent) >= 5 and {tel.logging_ok for tel in sent} == ({True} if record else {None})
