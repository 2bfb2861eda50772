"""Fault injection in VesselSim, one test per fault: thruster fault, stuck azimuth, sensor dropout,
state message loss, latency, and the thermal cutout; plus the HIL's fault windows."""

from __future__ import annotations

import math
from typing import Any

import pytest

from autopilot.config import load_vessel
from autopilot.messages import ThrusterFault
from hil_sim.hil_config import FaultSchedule, Window
from hil_sim.sensors import GnssFix, GyroReading, HeadingReading
from hil_sim.sim_config import parse_sim
from hil_sim.vessel_io import Faults, NavOutput, ThermalParams
from hil_sim.vessel_sim import VesselSim
from planner.errors import ConfigError

VESSEL = load_vessel(None)
CYCLE_NS = 10_000_000   # poll every 10 ms


def make(**kw: Any) -> VesselSim:
    return VesselSim(VESSEL, parse_sim({"seed": 5}, "t"), process_noise=False, **kw)


def collect(sim: VesselSim, seconds: float, cycle_ns: int = CYCLE_NS) -> list[tuple[int, Any]]:
    """(delivery time, output) for every output over `seconds`, polled every cycle."""
    out = []
    start = sim.t_ns
    for k in range(int(seconds * 1e9 / cycle_ns) + 1):
        t = start + k * cycle_ns
        out += [(t, item) for item in sim.poll_outputs(t)]
    return out


def test_thruster_fault_removes_thrust_and_reports_its_code() -> None:
    sim = make()
    sim.command(6.0, 0.0, True, 0)
    sim.advance_to(5_000_000_000)
    u_before = sim.u
    assert sim.thruster_status().fault == ThrusterFault.OK and sim.thrust_n == pytest.approx(6.0)
    sim.set_faults(thruster_failed=True, thruster_fault_code=ThrusterFault.UNDERVOLTAGE)
    sim.advance_to(6_000_000_000)
    st = sim.thruster_status()
    assert st.fault == ThrusterFault.UNDERVOLTAGE and abs(st.thrust_n) < 1e-3 and abs(st.rpm) < 20.0
    sim.advance_to(15_000_000_000)
    assert sim.u < 0.5 * u_before     # coasting down without thrust
    sim.set_faults(thruster_failed=False)
    sim.advance_to(16_000_000_000)
    assert sim.thruster_status().fault == ThrusterFault.OK and sim.thrust_n == pytest.approx(6.0, rel=1e-3)


def test_stuck_azimuth_holds_its_angle_and_is_reported_unless_silent() -> None:
    sim = make()
    sim.command(4.0, 0.5, True, 0)
    sim.advance_to(1_000_000_000)
    assert sim.azimuth_rad == pytest.approx(0.5)
    sim.set_faults(azimuth_stuck=True)
    sim.command(4.0, -1.0, True, sim.t_ns)
    sim.advance_to(3_000_000_000)
    assert sim.azimuth_rad == pytest.approx(0.5) and sim.thruster_status().fault == ThrusterFault.AZIMUTH_FAULT
    assert sim.r < 0.0   # the stuck +0.5 rad pushes the stern to starboard: it keeps turning to port
    sim.set_faults(azimuth_stuck_reported=False)
    assert sim.thruster_status().fault == ThrusterFault.OK
    sim.set_faults(azimuth_stuck=False)
    sim.advance_to(5_000_000_000)
    assert sim.azimuth_rad == pytest.approx(-1.0)


def test_sensor_dropout_silences_only_the_named_outputs_and_leaves_the_others_bit_identical() -> None:
    ref = collect(make(), 3.0)
    sim = make()
    sim.set_faults(sensor_dropout={"gnss", "odometry"})
    got = collect(sim, 3.0)
    assert not any(isinstance(o, GnssFix | NavOutput) for _, o in got)
    keep = [(t, o) for t, o in ref if not isinstance(o, GnssFix | NavOutput)]
    assert got == keep and any(isinstance(o, HeadingReading) for _, o in got)
    assert sim.silenced == len(ref) - len(keep)
    sim.set_faults(sensor_dropout=frozenset())
    assert any(isinstance(o, GnssFix) for _, o in collect(sim, 1.0))


def test_state_message_loss_drops_the_configured_fraction_and_only_that() -> None:
    ref = collect(make(), 20.0)
    sim = make()
    sim.set_faults(state_loss_pct=30.0)
    got = collect(sim, 20.0)
    n = len(ref)
    frac = 1.0 - len(got) / n
    assert abs(frac - 0.3) < 4.0 * math.sqrt(0.3 * 0.7 / n), (frac, n)   # binomial, 4 sigma
    assert sim.lost == n - len(got)
    ref_set = set(ref)
    assert all(x in ref_set for x in got)   # survivors are unchanged (the loss has its own stream)
    sim.set_faults(state_loss_pct=100.0)
    assert collect(sim, 1.0) == []


def test_latency_delays_every_navigation_message_by_exactly_that() -> None:
    ref = collect(make(), 5.0, cycle_ns=5_000_000)
    sim = make()
    sim.set_faults(latency_ms=120.0)
    got = collect(sim, 5.5, cycle_ns=5_000_000)
    shifted = [(t - 120_000_000, o) for t, o in got]
    assert shifted[:len(ref) - 30] == ref[:len(ref) - 30]
    odo = [(t, o) for t, o in got if isinstance(o, NavOutput)]
    assert all(t - o.t_ns == 120_000_000 for t, o in odo)
    gyro = [(t, o) for t, o in got if isinstance(o, GyroReading)]
    assert all(t - o.t_ns == 120_000_000 for t, o in gyro)   # gyro latency 0 in the default [sim.gyro]


def test_overtemperature_cuts_the_thrust_until_the_motor_cools() -> None:
    sim = make(thermal=ThermalParams(ambient_c=20.0, rise_full_c=100.0, time_constant_s=5.0, overtemp_c=60.0,
                                     hysteresis_c=10.0))
    sim.command(8.0, 0.0, True, 0)
    sim.advance_to(1_000_000_000)
    assert sim.thruster_status().fault == ThrusterFault.OK and sim.temperature_c > 20.0
    t_cut = None
    for k in range(1, 4001):
        sim.advance_to(1_000_000_000 + k * 10_000_000)
        if sim.thruster_status().fault == ThrusterFault.OVERTEMP:
            t_cut = sim.t_ns
            break
    assert t_cut is not None
    # 20 + 100 (1 - e^-t/5) = 60 at t = 5 ln(100/60) = 2.55 s (thrust at full after the 0.1 s lag)
    assert t_cut * 1e-9 == pytest.approx(2.55, abs=0.15)
    sim.advance_to(t_cut + 1_000_000_000)
    assert abs(sim.thrust_n) < 1e-3 and sim.thruster_status().fault == ThrusterFault.OVERTEMP
    sim.advance_to(t_cut + 30_000_000_000)   # cooled below 50 C: thrust again
    assert sim.thrust_n > 1.0 and sim.thruster_status().fault in (ThrusterFault.OK, ThrusterFault.OVERTEMP)


@pytest.mark.parametrize("kw", [{"sensor_dropout": {"sonar"}}, {"state_loss_pct": 101.0}, {"latency_ms": -1.0},
                                {"thruster_fault_code": ThrusterFault.OK}])
def test_bad_faults_are_config_errors(kw: dict[str, Any]) -> None:
    with pytest.raises(ConfigError):
        Faults(**kw)


def test_hil_fault_windows_are_half_open_and_whole_run_faults_always_apply() -> None:
    s = FaultSchedule(Window(2.0, 4.0), ThrusterFault.STALL, Window(1.0, 1.0), True, Window(3.0, 1e9),
                      frozenset({"gnss"}), 10.0, 50.0)
    assert not s.at(1.999).thruster_failed and s.at(2.0).thruster_failed and not s.at(4.0).thruster_failed
    assert not s.at(1.0).azimuth_stuck      # empty window: never
    assert s.at(2.9).sensor_dropout == frozenset() and s.at(3.0).sensor_dropout == {"gnss"}
    assert s.at(0.0).state_loss_pct == 10.0 and s.at(0.0).latency_ms == 50.0
    assert s.at(2.5).thruster_fault_code == ThrusterFault.STALL


def test_names_moved_to_vessel_io_stay_importable_from_vessel_sim() -> None:
    import hil_sim.vessel_io as io
    import hil_sim.vessel_sim as vs

    for name in ("OUTPUT_NAMES", "Faults", "ThermalParams", "OdometryParams", "NavOutput", "Output"):
        assert name in vs.__all__ and getattr(vs, name) is getattr(io, name)
