"""azimuth_stuck in the lockstep simulator: normal flight (calm and paper waves, station keeping, commanded azimuth
reversals the slew rate needs a second for) never raises it; an azimuth the simulator holds still without reporting a
fault (Faults.azimuth_stuck, azimuth_stuck_reported = False) raises it within azimuth_stuck_s of the error passing
the tolerance plus one cycle, zeroes the thrust, and clears once the azimuth follows again."""

from __future__ import annotations

import math
from dataclasses import dataclass

import pytest
from _water import open_water

from autopilot.failsafe import FailsafeConfig
from autopilot.loop import AutopilotConfig
from autopilot.messages import ThrusterCommand, ThrusterStatus
from hil_sim.lockstep import Mission, run_mission, waves_config
from planner.geometry import wrap_pi
from planner.search import Planner
from planner.trims import TrimLibrary

T_INJECT = 8.0                  # s: flying the first plan by then
PERIOD_S = 0.05                 # [loop] rate_hz 20
CFG = FailsafeConfig()
TOL = math.radians(CFG.azimuth_stuck_tolerance_deg)


@dataclass
class Row:
    t_s: float
    failsafes: str
    enable: bool
    cmd_az: float
    true_az: float
    error: float                # the detector's |reported - expected| at this cycle
    mode: str


@pytest.fixture(scope="module")
def water():
    sc = open_water()
    trims = TrimLibrary(sc.vessel)
    return sc, trims, Planner(trims)


def _watch(rows: list[Row]):
    def attach(m: Mission) -> None:
        m.autopilot.observers.append(lambda c, tr: rows.append(Row(
            c.t_ns * 1e-9, c.failsafes, c.cmd_enable, c.cmd_azimuth_rad, m.sim.azimuth_rad,
            m.autopilot.azimuth.error_rad, c.mode)))
    return attach


class Reversing:
    """A ThrusterLink in front of the simulator's that commands the azimuth to +a and -a in turn every `half_s`
    (a 2a reversal each time, which the slew rate needs 2a / rate for), thrust as the loop asks."""

    def __init__(self, inner, clock, a_rad: float, half_s: float, t0_s: float) -> None:
        self.inner, self.clock, self.a, self.half_s, self.t0_s = inner, clock, a_rad, half_s, t0_s

    def command(self, thrust_n: float, azimuth_rad: float, enable: bool) -> ThrusterCommand:
        k = int((self.clock.now_ns() * 1e-9 - self.t0_s) // self.half_s)
        return self.inner.command(thrust_n, self.a if k % 2 == 0 else -self.a, enable)

    def status(self) -> ThrusterStatus | None:
        return self.inner.status()

    def stats(self):
        return self.inner.stats()

    def close(self) -> None:
        self.inner.close()


def _fly(water, injections, max_time_s, sim_cfg=None, config=None, stop_at_goal=True):
    sc, trims, planner = water
    rows: list[Row] = []
    r = run_mission(sc, sim_cfg or waves_config("none", 3), 3, max_time_s=max_time_s, trims=trims, planner=planner,
                    config=config, injections=[(0.0, _watch(rows)), *injections], stop_at_goal=stop_at_goal)
    return r, rows


def _first(rows: list[Row], after_s: float, pred) -> float:
    for row in rows:
        if row.t_s >= after_s - 1e-9 and pred(row):
            return row.t_s
    return math.inf


@pytest.mark.parametrize("waves", ["none", "paper"])
def test_a_mission_and_station_keeping_never_raise_it(water, waves) -> None:
    """To the goal and then held there (HOLD keeps station, pointing the thruster wherever the waves push): the
    reported azimuth stays far inside the tolerance of the slew-limited command it follows."""
    r, rows = _fly(water, [], max_time_s=60.0, sim_cfg=waves_config(waves, 3), stop_at_goal=False)
    assert r.reached_goal
    held = [row for row in rows if row.mode == "HOLD" and row.t_s > 20.0]
    assert len(held) * PERIOD_S > 10.0                  # more than 10 s of station keeping at the goal
    assert "azimuth_stuck" not in r.failsafes and not any("azimuth_stuck" in row.failsafes for row in rows)
    turned = max(row.cmd_az for row in rows) - min(row.cmd_az for row in rows)
    assert turned > math.radians(20.0)                  # the azimuth did move
    assert max(row.error for row in rows) < TOL / 3


def test_fast_reversals_within_the_slew_rate_never_raise_it(water) -> None:
    """+-90 deg every 0.5 s: each 180 deg reversal needs 1 s at the built-in's 180 deg/s, so the reported azimuth is
    more than the tolerance from the command for most of 6 s (a comparison with the command alone would raise after
    1 s), yet it is where a thruster slewing at the limit would be."""
    sc = water[0]
    rate = math.radians(sc.vessel.thruster.azimuth_rate_deg_s)
    assert rate == pytest.approx(math.pi)

    def reverse(m: Mission) -> None:
        m.autopilot.thruster = Reversing(m.thruster, m.clock, math.pi / 2, 0.5, T_INJECT)

    r, rows = _fly(water, [(T_INJECT, reverse)], max_time_s=T_INJECT + 6.0)
    during = [row for row in rows if row.t_s >= T_INJECT]
    off = [row for row in during if abs(wrap_pi(row.true_az - row.cmd_az)) > TOL]
    assert len(off) * PERIOD_S > 4.0                    # off the command by more than the tolerance most of the time
    assert max(abs(wrap_pi(row.true_az - row.cmd_az)) for row in during) > math.radians(150.0)
    assert "azimuth_stuck" not in r.failsafes
    assert max(row.error for row in during) < TOL / 3


def test_an_azimuth_slipped_and_stuck_raises_it_after_the_time_limit_within_one_cycle(water) -> None:
    """The thruster slips 60 deg and sticks there, reporting no fault: the error is past the tolerance from the first
    report, so azimuth_stuck is raised azimuth_stuck_s later, to the cycle; thrust is zeroed (the action is
    zero_thrust, as thruster_fault's) and the vessel holds; freed, the azimuth follows and the cause clears."""

    def slip(m: Mission) -> None:
        m.sim.azimuth_rad = wrap_pi(m.sim.azimuth_rad + math.radians(60.0))
        m.sim.set_faults(azimuth_stuck=True, azimuth_stuck_reported=False)

    def free(m: Mission) -> None:
        m.sim.set_faults(azimuth_stuck=False)

    r, rows = _fly(water, [(T_INJECT, slip), (T_INJECT + 3.0, free)], max_time_s=T_INJECT + 6.0)
    before = [row for row in rows if row.t_s < T_INJECT]
    assert before and not any(row.failsafes for row in before) and before[-1].mode == "AUTO"
    t_off = _first(rows, T_INJECT, lambda row: row.error > TOL)
    assert t_off == pytest.approx(T_INJECT)
    t_raised = _first(rows, T_INJECT, lambda row: "azimuth_stuck" in row.failsafes)
    assert CFG.azimuth_stuck_s <= t_raised - t_off <= CFG.azimuth_stuck_s + PERIOD_S + 1e-9
    assert "thruster_fault" not in r.failsafes           # the simulator reported nothing
    at = next(row for row in rows if row.t_s == t_raised)
    assert not at.enable and at.mode == "HOLD"
    assert any("failsafe: azimuth_stuck -> zero_thrust" in s for s in r.modes), r.modes
    held = [row for row in rows if t_raised <= row.t_s < T_INJECT + 3.0]
    assert held and all(not row.enable and "azimuth_stuck" in row.failsafes for row in held)
    # freed, it slews back (the command moved on before the thrust was zeroed: the gap is more than the slip) at
    # 180 deg/s; once within the tolerance the clear debounce runs
    gap = next(row.error for row in rows if row.t_s >= T_INJECT + 3.0 - 1e-9)
    assert gap > math.radians(60.0)
    t_clear = _first(rows, T_INJECT + 3.0, lambda row: "azimuth_stuck" not in row.failsafes)
    back = (gap - TOL) / math.pi
    assert T_INJECT + 3.0 + back + CFG.clear_s <= t_clear <= T_INJECT + 3.0 + back + CFG.clear_s + 2 * PERIOD_S + 1e-9
    assert rows[-1].enable and "azimuth_stuck" not in rows[-1].failsafes    # station keeping again


def test_an_azimuth_stuck_in_place_raises_it_once_the_command_moves_away(water) -> None:
    """Stuck where it is when the command starts a reversal: the error passes the tolerance once a thruster slewing
    at the limit would be 15 deg away (15/180 s, the next report), and the cause is raised azimuth_stuck_s after
    that report; an azimuth_stuck_s of 0.5 s (config) halves it."""
    cfg = AutopilotConfig(failsafe=FailsafeConfig(azimuth_stuck_s=0.5))

    def stick_and_reverse(m: Mission) -> None:
        m.sim.set_faults(azimuth_stuck=True, azimuth_stuck_reported=False)
        m.autopilot.thruster = Reversing(m.thruster, m.clock, math.pi / 2, 10.0, T_INJECT)

    r, rows = _fly(water, [(T_INJECT, stick_and_reverse)], max_time_s=T_INJECT + 2.0, config=cfg)
    t_off = _first(rows, T_INJECT, lambda row: row.error > TOL)
    assert T_INJECT + TOL / math.pi <= t_off <= T_INJECT + TOL / math.pi + PERIOD_S + 1e-9
    t_raised = _first(rows, T_INJECT, lambda row: "azimuth_stuck" in row.failsafes)
    assert 0.5 <= t_raised - t_off <= 0.5 + PERIOD_S + 1e-9
    assert "azimuth_stuck" in r.failsafes
