"""Opening the links a config names ([drivers] section) as the autopilot's ports, all or nothing."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from autopilot.clock import Clock
from autopilot.messages import ThrusterLimits
from autopilot.ports import GroundStationLink, StateSource, ThrusterLink
from drivers.can_thruster import CanThrusterLink
from drivers.config import DriversConfig
from drivers.mavlink_link import open_gcs_link, open_mavlink_thruster, open_state_source


@dataclass
class Ports:
    """The opened links; None where the config says 'none' (or 'sim': the composition root supplies it)."""

    thruster: ThrusterLink | None = None
    gcs: GroundStationLink | None = None
    state: StateSource | None = None
    _opened: list[Any] = field(default_factory=list, repr=False)

    def close(self) -> None:
        """Close every link, newest first (idempotent)."""
        while self._opened:
            self._opened.pop().close()


def open_ports(cfg: DriversConfig, limits: ThrusterLimits, clock: Clock,
               params: Mapping[str, float] | None = None) -> Ports:
    """Open the thruster, GCS and navigation links named in `cfg`; on any failure close what was opened
    and re-raise (a DriverError: BusOpenError, LinkOpenError, SigningKeyError)."""
    ports = Ports()
    try:
        if cfg.drivers.gcs == "mavlink":
            gcs = open_gcs_link(cfg.mavlink, clock, params)
            ports.gcs = gcs
            ports._opened.append(gcs)
        else:
            gcs = None
        if cfg.drivers.state_source == "mavlink":
            if gcs is None and not cfg.mavlink.nav_url:
                from drivers.errors import DriverError

                raise DriverError("drivers.state_source = 'mavlink' needs drivers.gcs = 'mavlink' or mavlink.nav_url")
            src = open_state_source(cfg.mavlink, clock, gcs)
            ports.state = src
            ports._opened.append(src)
        if cfg.drivers.thruster == "can":
            thr: Any = CanThrusterLink.open(cfg.can, clock, limits)
        elif cfg.drivers.thruster == "mavlink":
            thr = open_mavlink_thruster(cfg.mavlink, clock, limits)
        else:
            thr = None
        if thr is not None:
            ports.thruster = thr
            ports._opened.append(thr)
    except BaseException:
        ports.close()
        raise
    return ports
