"""MAVLink vehicle-side rigs: a vehicle link (GroundStationLink) and state source wired to a scripted ground
station and nav peer (UDP, signed UDP, a serial pty, a separate nav link), or listening on udpin for plain
pymavlink ground stations."""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

from _drv_common import KEY, ORIGIN, VESSEL_SPEED
from _drv_loop import LoopStandIn
from _drv_mavutil import MavutilGcs

from autopilot.clock import MonotonicClock
from autopilot.messages import Refusal
from drivers.mavlink_core import FdTransport, MavEndpoint, Signing, UdpTransport, open_serial
from drivers.mavlink_gcs import MavlinkPeer
from drivers.mavlink_vehicle import MavlinkStateSource, MavlinkVehicleLink, VehicleOptions


@dataclass
class VehicleRig:
    """A vehicle link (GroundStationLink) + state source on one side, a scripted GCS/nav peer on the other."""

    vehicle: MavlinkVehicleLink
    source: MavlinkStateSource
    peer: MavlinkPeer
    nav_peer: MavlinkPeer
    clock: MonotonicClock
    teardown: list[Callable[[], None]] = field(default_factory=list)
    loop: LoopStandIn | None = None

    def decide(self, refuse: Callable[[Any], Refusal | None] | None = None) -> LoopStandIn:
        """Answer the vehicle's commands as the loop would (LoopStandIn), until close."""
        self.loop = LoopStandIn(self.vehicle, refuse)
        self.teardown.append(self.loop.stop)      # (close runs it first)
        return self.loop

    def close(self) -> None:
        for fn in reversed(self.teardown):
            fn()


def _vehicle(ep: MavEndpoint, clock: MonotonicClock) -> MavlinkVehicleLink:
    opts = VehicleOptions(origin=ORIGIN, heartbeat_period_ns=100_000_000,
                          params={"MAX_THRUST_N": 8.0, "CRUISE_SPD": 0.15, "SYSID_THISMAV": 1.0}, speed_mps=VESSEL_SPEED)
    return MavlinkVehicleLink(ep, clock, opts)


def udpin_vehicle() -> tuple[MavlinkVehicleLink, int]:
    """A vehicle link listening on udpin:127.0.0.1 (so several ground stations can talk to it, each replied to), and
    its port.  Close the link when done."""
    clock = MonotonicClock()
    ep = MavEndpoint(UdpTransport("udpin", "127.0.0.1", 0), clock, 1, 1, "veh")
    vehicle = _vehicle(ep, clock)
    ep.start()
    return vehicle, ep.transport.local_port


def vehicle_rig(kind: str) -> VehicleRig:
    """kind: 'udp', 'udp-signed', 'serial' (pty), 'udp-navlink' (ODOMETRY on its own udpin link)."""
    clock = MonotonicClock()
    sig = Signing(KEY) if kind == "udp-signed" else None
    teardown: list[Callable[[], None]] = []
    if kind == "serial":
        master, slave = os.openpty()
        veh_tr: Any = open_serial(os.ttyname(slave), 115200)
        os.close(slave)
        peer_tr: Any = FdTransport(master)
    else:
        peer_tr = UdpTransport("udpin", "127.0.0.1", 0)
        veh_tr = UdpTransport("udpout", "127.0.0.1", peer_tr.local_port)
    peer_ep = MavEndpoint(peer_tr, clock, 255, 190, "gcs", signing=sig)
    veh_ep = MavEndpoint(veh_tr, clock, 1, 1, "veh", signing=sig)
    vehicle = _vehicle(veh_ep, clock)
    peer = MavlinkPeer(peer_ep, clock)
    teardown += [peer_ep.close, vehicle.close]
    if kind == "udp-navlink":
        nav_ep = MavEndpoint(UdpTransport("udpin", "127.0.0.1", 0), clock, 1, 1, "nav")
        nav_peer_ep = MavEndpoint(UdpTransport("udpout", "127.0.0.1", nav_ep.transport.local_port), clock, 1, 197,
                                  "navpeer")
        source = MavlinkStateSource(nav_ep, clock, ORIGIN, own_endpoint=True)
        nav_peer = MavlinkPeer(nav_peer_ep, clock)
        nav_ep.start()
        nav_peer_ep.start()
        teardown += [nav_peer_ep.close, source.close]
    else:
        source = MavlinkStateSource(veh_ep, clock, ORIGIN)
        nav_peer = peer
    veh_ep.start()
    peer_ep.start()
    assert peer.wait_vehicle(3.0) is not None, "no vehicle heartbeat"
    return VehicleRig(vehicle, source, peer, nav_peer, clock, teardown)


@contextmanager
def udpin_vehicle_and_gcs() -> Iterator[tuple[MavlinkVehicleLink, MavutilGcs]]:
    """A udpin vehicle link and a pymavlink ground station (system 255) talking to it; both closed afterwards.
    Needs MAVLINK20=1 in the environment (monkeypatch.setenv)."""
    vehicle, port = udpin_vehicle()
    try:
        gcs = MavutilGcs(port, 255)
        try:
            yield vehicle, gcs
        finally:
            gcs.close()
    finally:
        vehicle.close()
