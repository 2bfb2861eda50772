"""StateSource over MAVLink: ODOMETRY (fused state), GPS_INPUT and ATTITUDE (raw sensors), on any endpoint."""

from __future__ import annotations

import collections
from typing import Any

from autopilot.clock import Clock
from autopilot.messages import LinkStats, NavState, SensorReading
from drivers.mavlink_core import MavEndpoint
from drivers.mavlink_nav import GeoOrigin, NavReject, attitude_to_sensors, gps_input_to_fix, odometry_to_nav
from drivers.stats import LinkCounters


class MavlinkStateSource:
    """StateSource from ODOMETRY (fused state), GPS_INPUT and ATTITUDE (raw sensors) on an endpoint."""

    def __init__(
        self,
        ep: MavEndpoint,
        clock: Clock,
        origin: GeoOrigin,
        own_endpoint: bool = False,
        max_sensors: int = 1000,
    ) -> None:
        self.ep = ep
        self.clock = clock
        self.origin = origin
        self._own = own_endpoint
        self.counters = LinkCounters()
        self._latest: NavState | None = None
        self._sensors: collections.deque[SensorReading] = collections.deque(maxlen=max_sensors)
        ep.add_handler(self._on_message)

    def latest(self) -> NavState | None:
        return self._latest

    def sensors(self) -> list[SensorReading]:
        out = []
        while self._sensors:
            out.append(self._sensors.popleft())
        return out

    def _on_message(self, m: Any, t_ns: int) -> None:
        kind = m.get_type()
        try:
            if kind == "ODOMETRY":
                self._latest = odometry_to_nav(m, t_ns)
            elif kind == "GPS_INPUT":
                self._sensors.append(gps_input_to_fix(m, self.origin, t_ns))
            elif kind == "ATTITUDE":
                self._sensors.extend(attitude_to_sensors(m, t_ns))
            else:
                return
        except NavReject as exc:
            self.counters.reject(exc.reason)
            return
        self.counters.on_rx(t_ns)

    def stats(self) -> LinkStats:
        st = self.counters.snapshot(self.clock.now_ns())
        link = self.ep.stats()
        return LinkStats(
            t_ns=st.t_ns,
            tx=0,
            rx=st.rx,
            rejected=st.rejected,
            bus_errors=link.bus_errors,
            last_rx_ns=st.last_rx_ns,
        )

    def close(self) -> None:
        if self._own:
            self.ep.close()
