"""What a ground station is told when a failsafe fires and clears, over real MAVLink/UDP on 127.0.0.1: the loop flies in
the lockstep simulator, its telemetry is sent by the vehicle link to a plain pymavlink (mavutil) ground station (and its
commands decided by the loop, drivers' bridge_to_loop).  The STATUSTEXT names the thruster's fault as
drivers/thruster.dbc's VAL_ table does (it said only 'thruster_fault -> zero_thrust', whatever the fault).  Its severity
is ArduPilot's (autopilot.failsafe.text_severity): CRITICAL for a failsafe that stops the vessel (zero_thrust, as Rover's
"EKF failsafe!"), WARNING for one that holds it (gcs_lost -> hold, as Rover's "GCS Failsafe"), INFO once it cleared
("GCS Failsafe Cleared"); an arming refusal CRITICAL (ArduPilot's "PreArm: ..."), a mode refusal WARNING ("Flight mode
change failed").  All were INFO; nothing said a failsafe had cleared.  A failsafe raised and cleared between two
telemetry messages is said too, both texts in order (autopilot.status_texts; only its clearing was said)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import pytest
from _drv_loop import bridge_to_loop, queued
from _drv_mavutil import MavutilGcs
from _drv_vehicle import udpin_vehicle_and_gcs
from pymavlink.dialects.v20 import common as mavlink2

from autopilot.loop import AutopilotConfig
from autopilot.loop_config import LoopConfig
from autopilot.messages import Severity, StatusText, ThrusterFault, VehicleMode
from hil_sim.lockstep import Mission, run_mission, waves_config

T_FAULT = 6.0
CRITICAL, WARNING, INFO = mavlink2.MAV_SEVERITY_CRITICAL, mavlink2.MAV_SEVERITY_WARNING, mavlink2.MAV_SEVERITY_INFO


def _drains(gcs: MavutilGcs, end_s: float) -> list[tuple[float, Callable[[Mission], Any]]]:
    """Injections reading the ground station's socket every 0.25 s of sim time (lockstep runs faster than real time,
    and a full socket buffer drops what the vehicle sent)."""
    return [(k * 0.25, lambda m: gcs.drain()) for k in range(round(end_s * 4) + 1)]


def _texts(gcs: MavutilGcs) -> list[tuple[str, int]]:
    """Every whole STATUSTEXT received (its chunks joined) with its severity, but the plans'."""
    gcs.drain()
    texts = gcs.status_texts(len(gcs.seen), 0.0, since=0)
    severities = [m.severity for m in gcs.seen if m.get_type() == "STATUSTEXT" and m.chunk_seq == 0]
    assert len(texts) == len(severities)
    return [(t, s) for t, s in zip(texts, severities, strict=True) if not t.startswith("PLAN ")]


@pytest.fixture
def rig(monkeypatch: pytest.MonkeyPatch):
    monkeypatch.setenv("MAVLINK20", "1")
    with udpin_vehicle_and_gcs() as rig:
        yield rig


def test_a_thruster_fault_is_said_critical_naming_the_fault_and_its_clearing_info(rig) -> None:
    vehicle, gcs = rig

    def overtemp(m: Mission) -> None:
        m.sim.set_faults(thruster_failed=True, thruster_fault_code=ThrusterFault.OVERTEMP)

    def repaired(m: Mission) -> None:
        m.sim.set_faults(thruster_failed=False)

    end = T_FAULT + 4.0
    r = run_mission("two-islands", waves_config("none", 3), 3, max_time_s=end, stop_at_goal=False,
                    injections=[(0.0, bridge_to_loop(vehicle)), (T_FAULT, overtemp), (T_FAULT + 2.0, repaired),
                                *_drains(gcs, end)])
    assert "thruster_fault" in r.failsafes
    assert _texts(gcs) == [("thruster_fault OVERTEMP (code 1) -> zero_thrust", CRITICAL),
                           ("failsafe cleared: thruster_fault", INFO)]


def test_a_failsafe_raised_and_cleared_between_two_telemetry_messages_is_said_and_its_clearing_after_it(rig) -> None:
    """Telemetry every 4 s (at 0, 4, 8 s): the thruster fault at 5 s is raised 0.2 s later, repaired at 5.5 s and
    cleared 1 s after that, all before the telemetry at 8 s, which carries both transitions; the ground station gets
    the fault, then its clearing."""
    vehicle, gcs = rig
    seen: list[Mission] = []

    def keep(m: Mission) -> None:
        m.gcs.keep_telemetry = 1000
        seen.append(m)

    def overtemp(m: Mission) -> None:
        m.sim.set_faults(thruster_failed=True, thruster_fault_code=ThrusterFault.OVERTEMP)

    def repaired(m: Mission) -> None:
        m.sim.set_faults(thruster_failed=False)

    end = 9.0
    config = AutopilotConfig(loop=dataclasses.replace(LoopConfig(), telemetry_hz=0.25))
    r = run_mission("two-islands", waves_config("none", 3), 3, max_time_s=end, stop_at_goal=False, config=config,
                    injections=[(0.0, bridge_to_loop(vehicle)), (0.0, keep), (5.0, overtemp), (5.5, repaired),
                                *_drains(gcs, end)])
    assert "thruster_fault" in r.failsafes
    said = [(t.t_ns, t.status_texts) for t in seen[0].gcs.telemetry if t.status_texts]
    assert len(said) == 1 and said[0][0] >= 8_000_000_000, said      # one telemetry message carried both
    assert said[0][1] == (StatusText("thruster_fault OVERTEMP (code 1) -> zero_thrust", Severity.CRITICAL),
                          StatusText("failsafe cleared: thruster_fault", Severity.INFO))
    assert _texts(gcs) == [("thruster_fault OVERTEMP (code 1) -> zero_thrust", CRITICAL),
                           ("failsafe cleared: thruster_fault", INFO)]


def test_gcs_lost_is_said_warning_its_clearing_info_and_an_arming_refusal_critical(rig) -> None:
    """The scripted ground station's heartbeat stops at T_LOSE (gcs_lost after 5 s: HOLD) and comes back at T_BACK
    (cleared 1 s later).  In between the pymavlink ground station disarms, then asks to arm (refused: the failsafe is
    active) and for AUTO (refused: disarmed), each answered FAILED by the loop."""
    vehicle, gcs = rig
    t_lose, t_back, end = 8.0, 16.0, 18.0

    def lose(m: Mission) -> None:
        m.gcs.lost_from_s = t_lose

    def back(m: Mission) -> None:
        m.gcs.lost_from_s = math.inf

    def command(cmd: int, p1: float, p2: float = 0.0) -> Callable[[Mission], None]:
        def send(m: Mission) -> None:
            gcs.mav.command_long_send(1, 1, cmd, 0, p1, p2, 0, 0, 0, 0, 0)
            assert queued(vehicle)
        return send

    arm, mode = mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, mavlink2.MAV_CMD_DO_SET_MODE
    r = run_mission("two-islands", waves_config("none", 3), 3, max_time_s=end, stop_at_goal=False,
                    injections=[(0.0, bridge_to_loop(vehicle)), (t_lose, lose), (t_back, back),
                                (14.0, command(arm, 0.0)), (14.5, command(arm, 1.0)),
                                (15.0, command(mode, mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, VehicleMode.AUTO)),
                                *_drains(gcs, end)])
    assert "AUTO->HOLD: failsafe: gcs_lost -> hold" in r.modes
    assert _texts(gcs) == [("gcs_lost -> hold", WARNING),
                           ("ARM refused: pre-arm checks failed: no_failsafe (gcs_lost)", CRITICAL),
                           ("AUTO refused: AUTO needs the vessel armed", WARNING),
                           ("failsafe cleared: gcs_lost", INFO)]
    acks = [(a.command, a.result) for a in gcs.received("COMMAND_ACK")]
    assert acks == [(arm, mavlink2.MAV_RESULT_ACCEPTED), (arm, mavlink2.MAV_RESULT_FAILED),
                    (mode, mavlink2.MAV_RESULT_FAILED)]


def test_a_failsafe_while_disarmed_is_said_warning_not_critical(rig) -> None:
    """Disarmed, nothing under way is stopped: the same thruster fault is a WARNING (ArduPilot keeps its EKF
    failsafe quiet when disarmed; a failsafe present at start-up was announced CRITICAL)."""
    vehicle, gcs = rig

    def disarm(m: Mission) -> None:
        gcs.mav.command_long_send(1, 1, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0.0, 0, 0, 0, 0, 0, 0)
        assert queued(vehicle)

    def overtemp(m: Mission) -> None:
        m.sim.set_faults(thruster_failed=True, thruster_fault_code=ThrusterFault.OVERTEMP)

    end = T_FAULT + 2.0
    r = run_mission("two-islands", waves_config("none", 3), 3, max_time_s=end, stop_at_goal=False,
                    injections=[(0.0, bridge_to_loop(vehicle)), (T_FAULT - 1.0, disarm), (T_FAULT, overtemp),
                                *_drains(gcs, end)])
    assert "thruster_fault" in r.failsafes
    assert _texts(gcs) == [("thruster_fault OVERTEMP (code 1) -> zero_thrust", WARNING)]
