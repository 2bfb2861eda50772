"""The vessel config's [drivers], [mavlink] and [can] sections: schema, defaults and validation."""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any
from urllib.parse import urlsplit

from planner.errors import ConfigError
from planner.schema import Field, parse_table

CAN_INTERFACES = ("socketcan", "virtual", "remote", "serial", "slcan", "pcan", "kvaser", "vector", "gs_usb")

DRIVERS_FIELDS = (
    Field(
        "thruster",
        "-",
        "which link drives the thruster",
        kind=str,
        choices=("can", "mavlink", "none"),
        default="can",
    ),
    Field("gcs", "-", "ground-station link", kind=str, choices=("mavlink", "none"), default="mavlink"),
    Field(
        "state_source",
        "-",
        "navigation input: ODOMETRY over MAVLink, or the simulator's state",
        kind=str,
        choices=("mavlink", "sim", "none"),
        default="mavlink",
    ),
)
MAVLINK_FIELDS = (
    Field(
        "gcs_url",
        "-",
        "GCS transport: udpout:HOST:PORT, udpin:HOST:PORT or serial:DEVICE:BAUD",
        kind=str,
        default="udpout:127.0.0.1:14550",
    ),
    Field(
        "nav_url",
        "-",
        "separate transport for ODOMETRY from a navigation computer ('': the GCS link)",
        kind=str,
        default="",
    ),
    Field("system_id", "-", "our MAVLink system id", kind=int, lo=1, hi=255, default=1),
    Field("component_id", "-", "our MAVLink component id (1: autopilot)", kind=int, lo=1, hi=255, default=1),
    Field("heartbeat_hz", "Hz", "rate of HEARTBEAT and SYS_STATUS", lo=0.2, hi=10.0, default=1.0),
    Field(
        "signing_key_file",
        "-",
        "file with the 32-byte signing key (raw or 64 hex digits); '': unsigned",
        kind=str,
        default="",
    ),
    Field("signing_link_id", "-", "link id in our signatures", kind=int, lo=0, hi=255, default=0),
    Field(
        "origin_lat_deg",
        "deg",
        "latitude of the local frame's origin (GLOBAL_POSITION_INT, missions)",
        lo=-90.0,
        hi=90.0,
        default=0.0,
    ),
    Field("origin_lon_deg", "deg", "longitude of the local frame's origin", lo=-180.0, hi=180.0, default=0.0),
    Field(
        "origin_alt_m",
        "m",
        "altitude (AMSL) of the local frame's origin",
        lo=-1000.0,
        hi=10000.0,
        default=0.0,
    ),
    Field(
        "thruster_url",
        "-",
        "transport to a MAVLink thruster controller (drivers.thruster = 'mavlink')",
        kind=str,
        default="udpout:127.0.0.1:14560",
    ),
    Field(
        "thruster_system_id",
        "-",
        "system id of the MAVLink thruster controller",
        kind=int,
        lo=1,
        hi=255,
        default=1,
    ),
    Field(
        "thruster_component_id",
        "-",
        "component id of the MAVLink thruster controller",
        kind=int,
        lo=1,
        hi=255,
        default=25,
    ),
)
CAN_FIELDS = (
    Field("interface", "-", "python-can interface", kind=str, choices=CAN_INTERFACES, default="socketcan"),
    Field(
        "channel",
        "-",
        "python-can channel: 'can0', a virtual name, or ws://127.0.0.1:PORT/ for 'remote'",
        kind=str,
        default="can0",
    ),
    Field(
        "bitrate",
        "bit/s",
        "bus bit rate (0: leave the adapter's setting)",
        kind=int,
        lo=0,
        hi=8_000_000,
        default=500_000,
    ),
    Field(
        "command_timeout_s",
        "s",
        "the thruster drops to zero thrust when commands stop this long",
        lo=0.02,
        hi=10.0,
        default=0.3,
    ),
)

SECTIONS: dict[str, tuple[Field, ...]] = {
    "drivers": DRIVERS_FIELDS,
    "mavlink": MAVLINK_FIELDS,
    "can": CAN_FIELDS,
}

_URL = re.compile(r"^(udpin|udpout):([^:]+):(\d{1,5})$|^serial:(/[^:]+):(\d+)$")


@dataclass(frozen=True)
class DriversSelection:
    thruster: str
    gcs: str
    state_source: str


@dataclass(frozen=True)
class MavlinkConfig:
    gcs_url: str
    nav_url: str
    system_id: int
    component_id: int
    heartbeat_hz: float
    signing_key_file: str
    signing_link_id: int
    origin_lat_deg: float
    origin_lon_deg: float
    origin_alt_m: float
    thruster_url: str
    thruster_system_id: int
    thruster_component_id: int


@dataclass(frozen=True)
class CanConfig:
    interface: str
    channel: str
    bitrate: int
    command_timeout_s: float

    @property
    def command_timeout_ns(self) -> int:
        return int(round(self.command_timeout_s * 1e9))


@dataclass(frozen=True)
class DriversConfig:
    drivers: DriversSelection
    mavlink: MavlinkConfig
    can: CanConfig


def check_url(url: str, where: str) -> None:
    """Raise ConfigError unless `url` is udpin:HOST:PORT, udpout:HOST:PORT or serial:/DEVICE:BAUD."""
    m = _URL.match(url)
    if not m:
        raise ConfigError(
            f"{where} = {url!r} is not udpin:HOST:PORT, udpout:HOST:PORT or serial:/DEVICE:BAUD"
        )
    port = m.group(3)
    if port is not None and not (1 <= int(port) <= 65535):
        raise ConfigError(f"{where} = {url!r}: port must be 1..65535")


_IFNAME = re.compile(r"^[A-Za-z0-9_.-]{1,15}$")  # a Linux network interface name (IFNAMSIZ - 1 bytes)


def check_can_channel(can: CanConfig, where: str) -> None:
    """Raise ConfigError for a channel that cannot name a bus of that interface: for 'remote' a ws://HOST:PORT/
    URL (port 1..65535), for 'socketcan' an interface name (at most 15 letters, digits, '_', '.', '-')."""
    ch = can.channel
    if can.interface == "remote":
        try:
            u = urlsplit(ch)
            port = u.port
        except ValueError:
            u, port = None, None
        if u is None or u.scheme not in ("ws", "wss") or not u.hostname or port is None or not 1 <= port <= 65535:
            raise ConfigError(f"{where} = {ch!r} is not ws://HOST:PORT/ (port 1..65535), "
                              "which can.interface = 'remote' needs")
    elif can.interface == "socketcan" and not _IFNAME.match(ch):
        raise ConfigError(f"{where} = {ch!r} is not a network interface name (at most 15 letters, digits, "
                          "'_', '.', '-', e.g. 'can0'), which can.interface = 'socketcan' needs")


def drivers_config_from_dict(data: Mapping[str, Any], source: str) -> DriversConfig:
    """Validate the driver sections of a parsed vessel config (each may be omitted: defaults)."""
    parts = {name: parse_table(data.get(name, {}), spec, source, name) for name, spec in SECTIONS.items()}
    mav = MavlinkConfig(**parts["mavlink"])
    can = CanConfig(**parts["can"])
    check_url(mav.gcs_url, f"{source}: 'mavlink.gcs_url'")
    check_url(mav.thruster_url, f"{source}: 'mavlink.thruster_url'")
    if mav.nav_url:
        check_url(mav.nav_url, f"{source}: 'mavlink.nav_url'")
    check_can_channel(can, f"{source}: 'can.channel'")
    if not math.isfinite(mav.heartbeat_hz):
        raise ConfigError(f"{source}: 'mavlink.heartbeat_hz' must be finite")
    return DriversConfig(DriversSelection(**parts["drivers"]), mav, can)


def default_drivers_config() -> DriversConfig:
    return drivers_config_from_dict({}, "<defaults>")
