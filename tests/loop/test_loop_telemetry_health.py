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
