"""The thruster over MAVLink: SET_ACTUATOR_CONTROL_TARGET out, ACTUATOR_OUTPUT_STATUS in, and the device side.

Wire mapping (group_mlx 0), our convention for a thruster controller that speaks MAVLink:
  controls[0] = thrust_n / max_thrust_n in [-1, 1], controls[1] = azimuth_rad / pi in [-1, 1],
  controls[2] = 1 if enabled else 0, controls[3..7] = 0.  time_usec strictly increases per command.
  ACTUATOR_OUTPUT_STATUS.actuator[0..5] = thrust_n, azimuth_rad, rpm, temperature_c, fault code,
  enabled; `active` = 0x3F.
"""

from __future__ import annotations

import math
import struct
from typing import Any

from autopilot.clock import Clock
from autopilot.messages import LinkStats, ThrusterCommand, ThrusterFault, ThrusterLimits, ThrusterStatus
from drivers.errors import LinkClosedError
from drivers.limits import clamp_setpoint
from drivers.mavlink_core import MavEndpoint
from drivers.stats import LinkCounters
from drivers.watchdog import CommandWatchdog, WatchdogDevice

STATUS_ACTIVE = 0x3F
N_STATUS = 6


def _f32(x: float) -> float:
    """x as the float32 the wire carries."""
    return float(struct.unpack("<f", struct.pack("<f", x))[0])


class MavlinkThrusterLink:
    """ThrusterLink to a MAVLink thruster controller at (target_system, target_component)."""

    def __init__(
        self,
        ep: MavEndpoint,
        clock: Clock,
        limits: ThrusterLimits,
        target_system: int,
        target_component: int,
        own_endpoint: bool = True,
    ) -> None:
        self.ep = ep
        self.clock = clock
        self.limits = limits
        self.target = (target_system, target_component)
        self._own = own_endpoint
        self.counters = LinkCounters()
        self._status: ThrusterStatus | None = None
        self._last_us = 0
        self.closed = False
        ep.add_handler(self._on_message)

    def command(self, thrust_n: float, azimuth_rad: float, enable: bool) -> ThrusterCommand:
        if self.closed:
            raise LinkClosedError("MAVLink thruster link used after close()")
        t, a, en, limited = clamp_setpoint(self.limits, thrust_n, azimuth_rad, enable)
        ct, ca = _f32(t / self.limits.max_thrust_n), _f32(a / math.pi)
        t_ns = self.clock.now_ns()
        self._last_us = max(t_ns // 1000, self._last_us + 1)
        msg = self.ep.mav.set_actuator_control_target_encode(
            self._last_us, 0, self.target[0], self.target[1], [ct, ca, 1.0 if en else 0.0, 0, 0, 0, 0, 0]
        )
        sent = self.ep.send(msg)
        if sent:
            self.counters.on_tx()
        else:
            self.counters.on_bus_error()
        return ThrusterCommand(
            t_ns=t_ns,
            thrust_n=ct * self.limits.max_thrust_n,
            azimuth_rad=ca * math.pi,
            enable=en,
            limited=limited,
            sent=sent,
        )

    def status(self) -> ThrusterStatus | None:
        return self._status

    def _on_message(self, m: Any, t_ns: int) -> None:
        if m.get_type() != "ACTUATOR_OUTPUT_STATUS":
            return
        if (m.get_srcSystem(), m.get_srcComponent()) != self.target:
            self.counters.reject("foreign")
            return
        st = status_from_msg(m, t_ns)
        if isinstance(st, str):
            self.counters.reject(st)
            return
        self._status = st
        self.counters.on_rx(t_ns)

    def stats(self) -> LinkStats:
        st = self.counters.snapshot(self.clock.now_ns())
        link = self.ep.stats()
        rejected = dict(st.rejected)
        for k, v in link.rejected.items():  # transport-level rejects (signing, CRC, ...) count here too
            rejected[k] = rejected.get(k, 0) + v
        return LinkStats(
            t_ns=st.t_ns,
            tx=st.tx,
            rx=st.rx,
            rejected=rejected,
            bus_errors=st.bus_errors + link.bus_errors,
            last_rx_ns=st.last_rx_ns,
        )

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        if self._own:
            self.ep.close()


def status_from_msg(m: Any, t_ns: int) -> ThrusterStatus | str:
    """ThrusterStatus from ACTUATOR_OUTPUT_STATUS, or the reason it is refused."""
    if m.active & STATUS_ACTIVE != STATUS_ACTIVE:
        return "inactive"
    v = list(m.actuator[:N_STATUS])
    if not all(math.isfinite(x) for x in v):
        return "non_finite"
    code = int(v[4])
    if code != v[4] or code not in ThrusterFault._value2member_map_:
        return "fault_code"
    return ThrusterStatus(
        t_ns=t_ns,
        thrust_n=v[0],
        rpm=v[2],
        azimuth_rad=v[1],
        temperature_c=v[3],
        fault=ThrusterFault(code),
        enabled=v[5] >= 0.5,
    )


class MavlinkThrusterDevice(WatchdogDevice):
    """The thruster controller's side (for the simulator): obeys SET_ACTUATOR_CONTROL_TARGET, reports status.

    Commands must be addressed to this endpoint (or broadcast), group 0, finite, within [-1, 1],
    with a time_usec newer than the last one ("stale" otherwise); zero thrust after the timeout.
    """

    def __init__(
        self,
        ep: MavEndpoint,
        clock: Clock,
        max_thrust_n: float,
        command_timeout_ns: int,
        own_endpoint: bool = True,
    ) -> None:
        self.ep = ep
        self.clock = clock
        self.max_thrust_n = max_thrust_n
        self.watchdog = CommandWatchdog(command_timeout_ns)
        self.counters = LinkCounters()
        self._own = own_endpoint
        self._last_us: dict[tuple[int, int], int] = {}
        ep.add_handler(self._on_message)

    @property
    def timeouts(self) -> int:
        return self.watchdog.timeouts

    def _on_message(self, m: Any, t_ns: int) -> None:
        if m.get_type() != "SET_ACTUATOR_CONTROL_TARGET":
            return
        if m.target_system not in (0, self.ep.system_id) or m.target_component not in (
            0,
            self.ep.component_id,
        ):
            self.counters.reject("not_for_us")
            return
        if m.group_mlx != 0:
            self.counters.reject("group")
            return
        c = list(m.controls[:3])
        if not all(math.isfinite(x) and -1.0 <= x <= 1.0 for x in c):
            self.counters.reject("range")
            return
        src = (m.get_srcSystem(), m.get_srcComponent())
        if m.time_usec <= self._last_us.get(src, -1):
            self.counters.reject("stale")
            return
        self._last_us[src] = m.time_usec
        enable = c[2] >= 0.5
        self.watchdog.accept(
            ThrusterCommand(
                t_ns=t_ns,
                thrust_n=c[0] * self.max_thrust_n if enable else 0.0,
                azimuth_rad=c[1] * math.pi,
                enable=enable,
            )
        )
        self.counters.on_rx(t_ns)

    def send_status(
        self,
        thrust_n: float,
        rpm: float,
        azimuth_rad: float,
        temperature_c: float,
        fault: ThrusterFault | None = None,
        enabled: bool | None = None,
    ) -> bool:
        now = self.clock.now_ns()
        fault, enabled = self.watchdog.status_defaults(now, fault, enabled)
        values = [thrust_n, azimuth_rad, rpm, temperature_c, float(int(fault)), 1.0 if enabled else 0.0]
        msg = self.ep.mav.actuator_output_status_encode(now // 1000, STATUS_ACTIVE, values + [0.0] * 26)
        ok = self.ep.send(msg)
        if ok:
            self.counters.on_tx()
        return ok

    def stats(self) -> LinkStats:
        st = self.counters.snapshot(self.clock.now_ns())
        return LinkStats(
            t_ns=st.t_ns,
            tx=st.tx,
            rx=st.rx,
            rejected=st.rejected,
            bus_errors=self.ep.stats().bus_errors,
            last_rx_ns=st.last_rx_ns,
        )

    def close(self) -> None:
        if self._own:
            self.ep.close()
