"""Factories that open the vessel's MAVLink links from the config: GCS link, navigation input, thruster.

Each factory sets MAVLINK20=1 (through open_endpoint) before the first connection, loads the
signing key when one is configured, and starts the endpoint's receive thread.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from autopilot.clock import Clock
from autopilot.messages import ThrusterLimits
from drivers.config import MavlinkConfig
from drivers.mavlink_core import MavEndpoint, open_endpoint
from drivers.mavlink_gcs import MavlinkPeer
from drivers.mavlink_nav import GeoOrigin
from drivers.mavlink_thruster import MavlinkThrusterDevice, MavlinkThrusterLink
from drivers.mavlink_vehicle import MavlinkStateSource, MavlinkVehicleLink, VehicleOptions

__all__ = [
    "MavlinkPeer",
    "MavlinkStateSource",
    "MavlinkThrusterDevice",
    "MavlinkThrusterLink",
    "MavlinkVehicleLink",
    "open_gcs_link",
    "open_gcs_peer",
    "open_mavlink_thruster",
    "open_mavlink_thruster_device",
    "open_state_source",
    "origin_of",
]


def origin_of(cfg: MavlinkConfig) -> GeoOrigin:
    return GeoOrigin(cfg.origin_lat_deg, cfg.origin_lon_deg, cfg.origin_alt_m)


def _endpoint(
    cfg: MavlinkConfig, url: str, clock: Clock, name: str, component_id: int | None = None, start: bool = True
) -> MavEndpoint:
    return open_endpoint(
        url,
        clock,
        cfg.system_id,
        component_id or cfg.component_id,
        name=name,
        signing_key_file=cfg.signing_key_file,
        signing_link_id=cfg.signing_link_id,
        start=start,
    )


def open_gcs_link(
    cfg: MavlinkConfig, clock: Clock, params: Mapping[str, float] | None = None
) -> MavlinkVehicleLink:
    """The GroundStationLink on mavlink.gcs_url (heartbeats start at once).  `params` are answered read-only; WP_SPEED
    among them is also the vessel's ground speed a DO_REPOSITION may ask for (VehicleOptions.speed_mps)."""
    ep = _endpoint(cfg, cfg.gcs_url, clock, "gcs", start=False)
    params = dict(params or {})
    opts = VehicleOptions(
        origin=origin_of(cfg), heartbeat_period_ns=int(1e9 / cfg.heartbeat_hz), params=params,
        speed_mps=float(params.get("WP_SPEED", math.nan)),
    )
    link = MavlinkVehicleLink(ep, clock, opts, own_endpoint=True)
    ep.start()
    return link


def open_state_source(
    cfg: MavlinkConfig, clock: Clock, gcs_link: MavlinkVehicleLink | None = None
) -> MavlinkStateSource:
    """ODOMETRY input: on mavlink.nav_url if set, else on the GCS link's endpoint (pass it)."""
    if cfg.nav_url:
        ep = _endpoint(cfg, cfg.nav_url, clock, "nav", start=False)
        src = MavlinkStateSource(ep, clock, origin_of(cfg), own_endpoint=True)
        ep.start()
        return src
    if gcs_link is None:
        raise ValueError("mavlink.nav_url is empty: pass the GCS link to share its endpoint")
    return MavlinkStateSource(gcs_link.ep, clock, origin_of(cfg), own_endpoint=False)


def open_mavlink_thruster(cfg: MavlinkConfig, clock: Clock, limits: ThrusterLimits) -> MavlinkThrusterLink:
    ep = _endpoint(cfg, cfg.thruster_url, clock, "thruster", start=False)
    link = MavlinkThrusterLink(ep, clock, limits, cfg.thruster_system_id, cfg.thruster_component_id)
    ep.start()
    return link


def open_mavlink_thruster_device(
    url: str,
    clock: Clock,
    max_thrust_n: float,
    command_timeout_ns: int,
    system_id: int = 1,
    component_id: int = 25,
    signing_key_file: str = "",
) -> MavlinkThrusterDevice:
    """The thruster controller's side (simulator): listens on `url` (usually udpin:127.0.0.1:PORT)."""
    ep = open_endpoint(
        url,
        clock,
        system_id,
        component_id,
        name="thruster-device",
        signing_key_file=signing_key_file,
        start=False,
    )
    dev = MavlinkThrusterDevice(ep, clock, max_thrust_n, command_timeout_ns)
    ep.start()
    return dev


def open_gcs_peer(
    url: str,
    clock: Clock,
    system_id: int = 255,
    component_id: int = 190,
    signing_key_file: str = "",
    target_system: int = 1,
    target_component: int = 1,
) -> MavlinkPeer:
    """A scripted ground station / navigation computer on `url` (usually udpin:127.0.0.1:PORT)."""
    ep = open_endpoint(
        url, clock, system_id, component_id, name="gcs-peer", signing_key_file=signing_key_file, start=False
    )
    peer = MavlinkPeer(ep, clock, target_system, target_component)
    ep.start()
    return peer
