"""ThrusterLink contract, run against every implementation (CAN virtual, CAN across 2 processes, MAVLink UDP)."""

from __future__ import annotations

import math
import time

import pytest
from _drv_common import LIMITS, TIMEOUT_NS, wait_until
from _drv_thruster import ThrusterRig

from autopilot.messages import ThrusterFault
from autopilot.ports import ThrusterLink
from drivers.errors import LinkClosedError


def _drive_until(rig: ThrusterRig, thrust_n: float, azimuth_rad: float, pred, timeout_s: float = 3.0):
    """Command at ~100 Hz until the status satisfies `pred`; the last status."""
    end = time.monotonic() + timeout_s
    st = None
    while time.monotonic() < end:
        rig.link.command(thrust_n, azimuth_rad, True)
        st = rig.link.status()
        if st is not None and pred(st):
            return st
        time.sleep(0.01)
    return st


def test_implements_the_port(thruster_rig: ThrusterRig) -> None:
    assert isinstance(thruster_rig.link, ThrusterLink)


def test_command_returns_what_was_sent_after_limits(thruster_rig: ThrusterRig) -> None:
    link = thruster_rig.link
    c = link.command(100.0, 0.0, True)
    assert c.thrust_n == pytest.approx(LIMITS.max_thrust_n, abs=1e-3) and c.limited and c.sent and c.enable
    c = link.command(-100.0, 0.0, True)
    assert c.thrust_n == pytest.approx(-LIMITS.max_thrust_n, abs=1e-3) and c.limited
    c = link.command(1.0, math.radians(170.0), True)
    assert c.azimuth_rad == pytest.approx(LIMITS.azimuth_limit_rad, abs=1e-3) and c.limited
    c = link.command(1.0, 2 * math.pi + 0.25, True)  # wrapping is not limiting
    assert c.azimuth_rad == pytest.approx(0.25, abs=1e-3) and not c.limited
    c = link.command(math.nan, 0.0, True)
    assert (c.thrust_n, c.enable, c.limited) == (0.0, False, True)
    c = link.command(3.0, 0.1, False)
    assert c.thrust_n == 0.0 and not c.enable
    c = link.command(1.234, -0.5, True)
    assert c.thrust_n == pytest.approx(1.234, abs=0.01) and c.azimuth_rad == pytest.approx(-0.5, abs=1e-3)
    assert not c.limited


def test_status_follows_commands_and_is_stamped_by_our_clock(thruster_rig: ThrusterRig) -> None:
    t0 = thruster_rig.clock.now_ns()
    st = _drive_until(thruster_rig, 2.5, 0.75,
                      lambda s: abs(s.thrust_n - 2.5) < 0.02 and abs(s.azimuth_rad - 0.75) < 1e-3)
    assert st is not None and abs(st.thrust_n - 2.5) < 0.02, st
    assert st.azimuth_rad == pytest.approx(0.75, abs=1e-3)
    assert st.enabled and st.fault == ThrusterFault.OK and st.rpm > 0
    assert t0 <= st.t_ns <= thruster_rig.clock.now_ns()


def test_stats_count_every_command_and_status(thruster_rig: ThrusterRig) -> None:
    link = thruster_rig.link
    before = link.stats()
    for _ in range(40):
        link.command(1.0, 0.0, True)
        time.sleep(0.002)
    wait_until(lambda: link.stats().rx > before.rx, 2.0)
    after = link.stats()
    assert after.tx - before.tx == 40
    assert after.rx > before.rx
    assert after.rejected_total == 0 and after.bus_errors == 0
    assert after.last_rx_ns is not None and after.last_rx_ns <= after.t_ns


def test_silent_thruster_shows_as_an_ageing_status(thruster_rig: ThrusterRig) -> None:
    assert _drive_until(thruster_rig, 1.0, 0.0, lambda s: s.thrust_n > 0.9) is not None
    thruster_rig.silence()
    time.sleep(0.1)  # let frames in flight land
    last = thruster_rig.link.status()
    assert last is not None
    for _ in range(30):
        c = thruster_rig.link.command(1.0, 0.0, True)  # sending into silence never raises
        time.sleep(0.01)
    assert c.sent
    assert thruster_rig.link.status() == last
    age_ns = thruster_rig.clock.now_ns() - last.t_ns
    assert age_ns > 250_000_000


def test_thruster_stops_by_itself_when_commands_stop(thruster_rig: ThrusterRig) -> None:
    assert _drive_until(thruster_rig, 3.0, 0.2, lambda s: s.thrust_n > 2.9) is not None
    t_stop = thruster_rig.clock.now_ns()
    st = wait_until(lambda: (s := thruster_rig.link.status()) is not None and s.fault == ThrusterFault.CMD_TIMEOUT
                    and s, 3.0)
    assert st, "thruster never reported CMD_TIMEOUT"
    assert st.thrust_n == 0.0 and not st.enabled
    assert st.t_ns - t_stop >= TIMEOUT_NS
    assert st.azimuth_rad == pytest.approx(0.2, abs=1e-3)  # holds the last azimuth


def test_close_is_idempotent_and_use_after_close_is_an_error(thruster_rig: ThrusterRig) -> None:
    thruster_rig.link.close()
    thruster_rig.link.close()
    with pytest.raises(LinkClosedError):
        thruster_rig.link.command(1.0, 0.0, True)
