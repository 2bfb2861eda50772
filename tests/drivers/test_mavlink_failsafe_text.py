"""What a ground station is told when the thruster_fault failsafe fires, over real MAVLink/UDP on 127.0.0.1: the loop
flies in the lockstep simulator, its telemetry is sent by the vehicle link to a plain pymavlink (mavutil) ground
station, and the STATUSTEXT names the thruster's fault as drivers/thruster.dbc's VAL_ table does (it said only
'thruster_fault -> zero_thrust', whatever the fault)."""

from __future__ import annotations

import pytest
from _drv_helpers import MavutilGcs, udpin_vehicle

from autopilot.messages import Telemetry, ThrusterFault
from hil_sim.lockstep import Mission, run_mission, waves_config

T_FAULT = 6.0


def test_the_statustext_of_a_thruster_fault_names_the_fault_and_its_code(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MAVLINK20", "1")
    vehicle, port = udpin_vehicle()
    try:
        gcs = MavutilGcs(port, 255)
        try:
            def bridge(m: Mission) -> None:          # the loop's telemetry also goes out on the wire
                send = m.gcs.send_telemetry

                def both(tel: Telemetry) -> None:
                    send(tel)
                    vehicle.send_telemetry(tel)

                m.gcs.send_telemetry = both  # type: ignore[method-assign]

            def overtemp(m: Mission) -> None:
                m.sim.set_faults(thruster_failed=True, thruster_fault_code=ThrusterFault.OVERTEMP)

            r = run_mission("two-islands", waves_config("none", 3), 3, max_time_s=T_FAULT + 1.0,
                            injections=[(0.0, bridge), (T_FAULT, overtemp)])
            assert "thruster_fault" in r.failsafes
            text = gcs.wait("STATUSTEXT", 3.0, mine=False, pred=lambda m: "thruster_fault" in m.text)
            assert text is not None
            assert text.text == "thruster_fault OVERTEMP (code 1) -> zero_thrust"
        finally:
            gcs.close()
    finally:
        vehicle.close()
