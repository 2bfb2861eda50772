"""The vessel's health as a ground station that connects late reads it, over real MAVLink/UDP on 127.0.0.1 with a plain
pymavlink (mavutil) ground station: SYS_STATUS's sensor bits from the loop's active failsafes (drivers/mavlink_health.py;
all were 0) and HEARTBEAT CRITICAL while armed in a failsafe that stops or holds (it was ACTIVE).  A failsafe's
STATUSTEXT is said once, when it is raised: a ground station that was not connected then learns of it only here."""

from __future__ import annotations

import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from _drv_loop import bridge_to_loop
from _drv_mavutil import MavutilGcs
from _drv_vehicle import udpin_vehicle
from pymavlink.dialects.v20 import common as mavlink2

from autopilot.messages import Severity, StatusText, Telemetry, ThrusterFault
from drivers.mavlink_vehicle import MavlinkVehicleLink
from hil_sim.lockstep import Mission, run_mission, waves_config

GPS, AHRS = mavlink2.MAV_SYS_STATUS_SENSOR_GPS, mavlink2.MAV_SYS_STATUS_AHRS
MOTORS, FENCE = mavlink2.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS, mavlink2.MAV_SYS_STATUS_GEOFENCE
PREARM, LOGGING = mavlink2.MAV_SYS_STATUS_PREARM_CHECK, mavlink2.MAV_SYS_STATUS_LOGGING
CRITICAL, ACTIVE, STANDBY = mavlink2.MAV_STATE_CRITICAL, mavlink2.MAV_STATE_ACTIVE, mavlink2.MAV_STATE_STANDBY


@pytest.fixture
def vehicle(monkeypatch: pytest.MonkeyPatch) -> Iterator[tuple[MavlinkVehicleLink, int]]:
    monkeypatch.setenv("MAVLINK20", "1")
    veh, port = udpin_vehicle()
    try:
        yield veh, port
    finally:
        veh.close()


def _late_gcs(port: int, system_id: int = 255) -> tuple[Any, Any, list[str]]:
    """A ground station that connects now: the first SYS_STATUS and HEARTBEAT it reads, and the STATUSTEXTs."""
    gcs = MavutilGcs(port, system_id)
    try:
        ss = gcs.wait("SYS_STATUS", 2.0, mine=False)
        hb = gcs.wait("HEARTBEAT", 2.0, mine=False)
        texts = [m.text for m in gcs.seen if m.get_type() == "STATUSTEXT"]
    finally:
        gcs.close()
    assert ss is not None and hb is not None
    return ss, hb, texts


def _tel(veh: MavlinkVehicleLink, **kw: Any) -> Telemetry:
    return Telemetry(veh.clock.now_ns(), 0.0, 0.0, 0.0, **kw)


def test_a_ground_station_connecting_during_a_thruster_fault_reads_motor_outputs_unhealthy_and_critical(
        vehicle) -> None:
    veh, port = vehicle
    said = StatusText("thruster_fault OVERTEMP (code 1) -> zero_thrust", Severity.CRITICAL)
    veh.send_telemetry(_tel(veh, armed=True, status_texts=(said,), failsafes=("thruster_fault",),
                            failsafe_action="zero_thrust", prearm_ok=False, bounds=True))
    ss, hb, texts = _late_gcs(port)
    assert not [t for t in texts if "thruster_fault" in t]          # said before it connected: not heard
    present = GPS | AHRS | MOTORS | FENCE | PREARM
    assert ss.onboard_control_sensors_present == present
    assert ss.onboard_control_sensors_enabled == present
    assert ss.onboard_control_sensors_health == present & ~MOTORS  # (PREARM healthy: armed, as ArduPilot)
    assert hb.system_status == CRITICAL
    assert hb.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED


@pytest.mark.parametrize(("cause", "action", "bit"), [
    ("position_lost", "zero_thrust", GPS),
    ("stale_state", "zero_thrust", AHRS),
    ("thruster_lost", "disarm", MOTORS),
    ("azimuth_stuck", "zero_thrust", MOTORS),
    ("out_of_bounds", "hold", FENCE),
])
def test_each_sensor_failsafe_clears_its_own_health_bit_and_the_heartbeat_is_critical(vehicle, cause: str,
                                                                                      action: str, bit: int) -> None:
    veh, port = vehicle
    veh.send_telemetry(_tel(veh, armed=True, failsafes=(cause,), failsafe_action=action, prearm_ok=False))
    ss, hb, _ = _late_gcs(port)
    assert ss.onboard_control_sensors_present & bit              # GEOFENCE too: out_of_bounds says there are bounds
    assert ss.onboard_control_sensors_health == ss.onboard_control_sensors_present & ~bit
    assert hb.system_status == CRITICAL


def test_all_clear_every_present_bit_is_healthy_and_without_bounds_there_is_no_geofence(vehicle) -> None:
    veh, port = vehicle
    veh.send_telemetry(_tel(veh, prearm_ok=True))
    ss, hb, _ = _late_gcs(port)
    assert ss.onboard_control_sensors_present == GPS | AHRS | MOTORS | PREARM
    assert ss.onboard_control_sensors_enabled == ss.onboard_control_sensors_present
    assert ss.onboard_control_sensors_health == ss.onboard_control_sensors_present
    assert hb.system_status == STANDBY
    veh.send_telemetry(_tel(veh, armed=True, prearm_ok=True, bounds=True))
    ss, hb, _ = _late_gcs(port, 254)
    assert ss.onboard_control_sensors_health == ss.onboard_control_sensors_present == GPS | AHRS | MOTORS | FENCE | PREARM
    assert hb.system_status == ACTIVE


def test_disarmed_with_a_failsafe_active_is_standby_with_the_bit_unhealthy_and_prearm_failing(vehicle) -> None:
    """As its status text (WARNING at most while disarmed): nothing under way is stopped."""
    veh, port = vehicle
    veh.send_telemetry(_tel(veh, failsafes=("position_lost",), failsafe_action="zero_thrust", prearm_ok=False))
    ss, hb, _ = _late_gcs(port)
    assert ss.onboard_control_sensors_present == GPS | AHRS | MOTORS | PREARM
    assert ss.onboard_control_sensors_health == AHRS | MOTORS
    assert hb.system_status == STANDBY


def test_a_failsafe_that_neither_stops_nor_holds_leaves_the_heartbeat_active(vehicle) -> None:
    """planner_timeout -> slow and risk_over_budget -> refuse_plan fly on: ACTIVE; no sensor bit is theirs."""
    veh, port = vehicle
    veh.send_telemetry(_tel(veh, armed=True, failsafes=("planner_timeout", "risk_over_budget"),
                            failsafe_action="slow", prearm_ok=False))
    ss, hb, _ = _late_gcs(port)
    assert ss.onboard_control_sensors_health == GPS | AHRS | MOTORS | PREARM
    assert hb.system_status == ACTIVE


def test_before_the_loop_reports_nothing_is_claimed_and_older_telemetry_has_no_prearm_bit(vehicle) -> None:
    veh, port = vehicle
    ss, hb, _ = _late_gcs(port)
    assert (ss.onboard_control_sensors_present, ss.onboard_control_sensors_health) == (0, 0)
    assert hb.system_status == STANDBY
    veh.send_telemetry(_tel(veh, armed=True))                    # built without the health fields
    ss, hb, _ = _late_gcs(port, 254)
    assert ss.onboard_control_sensors_present == ss.onboard_control_sensors_health == GPS | AHRS | MOTORS
    assert hb.system_status == ACTIVE


def test_the_loop_in_lockstep_a_late_ground_station_reads_the_fault_then_all_clear(vehicle) -> None:
    """The loop flies two-islands in the lockstep simulator, its telemetry sent on the wire (bridge_to_loop); an OVERTEMP
    at 6 s (zero_thrust), repaired at 8.5 s (cleared 1 s later).  A ground station connecting at 8 s reads
    MOTOR_OUTPUTS unhealthy and CRITICAL; another connecting at 11 s all healthy and ACTIVE (armed, in HOLD)."""
    veh, port = vehicle
    got: dict[float, tuple[Any, Any, list[str]]] = {}

    def connect(t_s: float, system_id: int) -> Any:
        def late(m: Mission) -> None:      # (the loop waits meanwhile: the link's last telemetry stays its latest)
            got[t_s] = _late_gcs(port, system_id)
        return late

    def overtemp(m: Mission) -> None:
        m.sim.set_faults(thruster_failed=True, thruster_fault_code=ThrusterFault.OVERTEMP)

    def repaired(m: Mission) -> None:
        m.sim.set_faults(thruster_failed=False)

    r = run_mission("two-islands", waves_config("none", 3), 3, max_time_s=11.5, stop_at_goal=False,
                    injections=[(0.0, bridge_to_loop(veh)), (6.0, overtemp), (8.0, connect(8.0, 250)),
                                (8.5, repaired), (11.0, connect(11.0, 251))])
    assert "thruster_fault" in r.failsafes
    ss, hb, texts = got[8.0]
    assert not [t for t in texts if "thruster_fault" in t]
    assert ss.onboard_control_sensors_present & MOTORS and not ss.onboard_control_sensors_health & MOTORS
    assert ss.onboard_control_sensors_health == ss.onboard_control_sensors_present & ~MOTORS
    assert hb.system_status == CRITICAL and hb.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
    ss, hb, _ = got[11.0]
    assert ss.onboard_control_sensors_present & (GPS | AHRS | MOTORS | PREARM) == GPS | AHRS | MOTORS | PREARM
    assert ss.onboard_control_sensors_health == ss.onboard_control_sensors_present
    assert hb.system_status == ACTIVE


def test_the_logging_bit_is_present_with_a_recorder_and_unhealthy_while_the_log_is_not_written(vehicle) -> None:
    veh, port = vehicle
    seen = []
    for system_id, logging_ok in ((250, None), (251, True), (252, False)):
        veh.send_telemetry(_tel(veh, armed=True, prearm_ok=True, logging_ok=logging_ok))
        ss, hb, _ = _late_gcs(port, system_id)
        seen.append((bool(ss.onboard_control_sensors_present & LOGGING), bool(ss.onboard_control_sensors_health & LOGGING),
                     ss.onboard_control_sensors_health & ~LOGGING, hb.system_status))
    others = GPS | AHRS | MOTORS | PREARM            # the other bits stay healthy, and a log failure is no failsafe
    assert seen == [(False, False, others, ACTIVE), (True, True, others, ACTIVE), (True, False, others, ACTIVE)]


def test_while_the_loop_has_stopped_reporting_no_bit_is_healthy_and_it_recovers_with_its_next_report(vehicle) -> None:
    """The loop reports every 50 ms, stops for longer than stall_ns (0.3 s), then reports again: a ground station
    connecting meanwhile reads the bits present but none healthy, and CRITICAL; one connecting after, all healthy."""
    import dataclasses
    import threading
    import time

    veh, port = vehicle
    veh.options = dataclasses.replace(veh.options, stall_ns=300_000_000)
    reporting = threading.Event()
    done = threading.Event()

    def loop() -> None:                                 # the loop's telemetry task, while `reporting`
        while not done.wait(0.05):
            if reporting.is_set():
                veh.send_telemetry(_tel(veh, armed=True, prearm_ok=True))

    th = threading.Thread(target=loop, name="telemetry")
    reporting.set()
    veh.send_telemetry(_tel(veh, armed=True, prearm_ok=True))     # (reported before the first ground station)
    th.start()
    try:
        seen = []
        for system_id in (250, 251, 252):
            if system_id == 251:
                reporting.clear()
                time.sleep(0.5)                         # no report for longer than stall_ns
            elif system_id == 252:
                reporting.set()
                time.sleep(0.2)
            ss, hb, _ = _late_gcs(port, system_id)
            seen.append((ss.onboard_control_sensors_present, ss.onboard_control_sensors_health, hb.system_status))
    finally:
        done.set()
        th.join()
    every = GPS | AHRS | MOTORS | PREARM
    assert seen == [(every, every, ACTIVE), (every, 0, CRITICAL), (every, every, ACTIVE)]


def test_the_documented_mapping_is_the_one_sent() -> None:
    """docs/drivers.md's table names, for each bit, exactly the causes drivers.mavlink_health makes it unhealthy on."""
    from drivers.mavlink_health import UNHEALTHY_WHEN

    text = (Path(__file__).resolve().parents[2] / "docs" / "drivers.md").read_text(encoding="utf-8")
    rows = {m.group(1): m.group(2) for m in re.finditer(r"^\| `(MAV_SYS_STATUS_\w+)` \([0-9a-fx]+\) \|[^|]*\|([^|]*)\|",
                                                           text, re.M)}
    assert set(rows) == {"MAV_SYS_STATUS_SENSOR_GPS", "MAV_SYS_STATUS_AHRS", "MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS",
                         "MAV_SYS_STATUS_GEOFENCE", "MAV_SYS_STATUS_PREARM_CHECK", "MAV_SYS_STATUS_LOGGING"}
    for name, bit in ((n, getattr(mavlink2, n)) for n in rows):
        assert f"({hex(bit)})" in text
        if bit in UNHEALTHY_WHEN:
            assert set(re.findall(r"`(\w+)`", rows[name])) == UNHEALTHY_WHEN[bit], name
