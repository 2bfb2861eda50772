"""open_ports: the links a config names, opened all or nothing."""

from __future__ import annotations

import socket
import threading

import pytest
from _drv_common import LIMITS, free_tcp_port, free_udp_port, wait_until
from _drv_loop import LoopStandIn

from autopilot.clock import MonotonicClock
from autopilot.ports import GroundStationLink, StateSource, ThrusterLink
from drivers.can_thruster import CanThrusterLink
from drivers.config import drivers_config_from_dict
from drivers.errors import BusOpenError, BusUnreachableError
from drivers.factory import open_ports


def test_open_ports_opens_what_the_config_names_and_closes_it() -> None:
    gcs_port = free_udp_port()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as gcs:
        gcs.bind(("127.0.0.1", gcs_port))
        gcs.settimeout(3.0)
        cfg = drivers_config_from_dict({"can": {"interface": "virtual", "channel": "factory"},
                                        "mavlink": {"gcs_url": f"udpout:127.0.0.1:{gcs_port}"}}, "t.toml")
        ports = open_ports(cfg, LIMITS, MonotonicClock())
        try:
            assert isinstance(ports.thruster, ThrusterLink)
            assert isinstance(ports.gcs, GroundStationLink) and isinstance(ports.state, StateSource)
            data = gcs.recv(300)  # the first heartbeat
            assert data[0] == 0xFD and data[7] == 0  # MAVLink 2, message id 0
            assert ports.thruster.command(1.0, 0.0, True).sent
        finally:
            ports.close()
            ports.close()
        assert wait_until(lambda: ports.gcs.ep.closed)


def test_a_failing_link_closes_the_ones_already_open() -> None:
    nav_port = free_udp_port()
    # python-can's Vector interface is Windows-only: a config that cannot work here (socketcan can9 would only be
    # "not reachable yet" on a machine with SocketCAN, which is no failure)
    cfg = drivers_config_from_dict({"can": {"interface": "vector", "channel": "can9"},
                                    "mavlink": {"nav_url": f"udpin:127.0.0.1:{nav_port}"},
                                    "drivers": {"gcs": "none"}}, "t.toml")
    with pytest.raises(BusOpenError, match="can9") as e:
        open_ports(cfg, LIMITS, MonotonicClock())
    assert not isinstance(e.value, BusUnreachableError)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", nav_port))  # the nav link's socket was released


def test_a_can_bus_not_reachable_yet_is_opened_down_not_failed() -> None:
    can_port = free_tcp_port()
    cfg = drivers_config_from_dict({"can": {"interface": "remote", "channel": f"ws://127.0.0.1:{can_port}/"},
                                    "drivers": {"gcs": "none", "state_source": "none"}}, "t.toml")
    ports = open_ports(cfg, LIMITS, MonotonicClock())
    try:
        thr = ports.thruster
        assert isinstance(thr, CanThrusterLink) and not thr.bus_up
        assert thr.down_reason is not None and f"ws://127.0.0.1:{can_port}/" in thr.down_reason
        assert not thr.command(1.0, 0.0, True).sent and thr.status() is None
    finally:
        ports.close()
    assert not [t for t in threading.enumerate() if t.name.startswith("can-rx:")]


def test_signed_gcs_link_and_nav_link_from_the_config(tmp_path) -> None:
    from _drv_common import KEY
    from pymavlink.dialects.v20 import common as mavlink2

    from drivers.mavlink_link import open_gcs_link, open_gcs_peer, open_state_source

    key = tmp_path / "mavlink.key"
    key.write_text(KEY.hex())
    key.chmod(0o600)
    clock = MonotonicClock()
    gcs_port, nav_port = free_udp_port(), free_udp_port()
    peer = open_gcs_peer(f"udpin:127.0.0.1:{gcs_port}", clock, signing_key_file=str(key))
    cfg = drivers_config_from_dict({"mavlink": {"gcs_url": f"udpout:127.0.0.1:{gcs_port}",
                                                "nav_url": f"udpin:127.0.0.1:{nav_port}",
                                                "signing_key_file": str(key), "heartbeat_hz": 5.0}}, "t.toml")
    gcs = open_gcs_link(cfg.mavlink, clock, {"X": 1.0})
    nav = open_state_source(cfg.mavlink, clock)
    nav_peer = open_gcs_peer(f"udpout:127.0.0.1:{nav_port}", clock, system_id=1, component_id=197,
                             signing_key_file=str(key))
    try:
        assert gcs.ep.signed and nav.ep.signed and nav.ep is not gcs.ep
        assert peer.wait_vehicle() is not None
        loop = LoopStandIn(gcs)
        try:
            assert peer.arm(True) == mavlink2.MAV_RESULT_ACCEPTED
        finally:
            loop.stop()
        nav_peer.send_odometry(1.0, 2.0, 0.3)
        assert wait_until(nav.latest) is not None
        assert gcs.stats().rejected_total == 0 and nav.stats().rejected_total == 0
    finally:
        for link in (nav_peer.ep, nav, gcs, peer.ep):
            link.close()


def test_the_gcs_link_takes_the_vessels_ground_speed_from_its_wp_speed_param() -> None:
    """The service gives open_gcs_link WP_SPEED (the trims' speed): shown to the ground station, and the only ground
    speed a DO_REPOSITION may ask for (param1)."""
    from pymavlink.dialects.v20 import common as mavlink2

    from drivers.mavlink_link import open_gcs_link, open_gcs_peer

    clock = MonotonicClock()
    port = free_udp_port()
    peer = open_gcs_peer(f"udpin:127.0.0.1:{port}", clock)
    cfg = drivers_config_from_dict({"mavlink": {"gcs_url": f"udpout:127.0.0.1:{port}", "origin_lat_deg": 42.0,
                                                "origin_lon_deg": -71.0}}, "t.toml")
    gcs = open_gcs_link(cfg.mavlink, clock, {"WP_SPEED": 0.7})
    loop = LoopStandIn(gcs)
    try:
        assert peer.wait_vehicle() is not None
        assert peer.params() == {"WP_SPEED": pytest.approx(0.7)}
        go = mavlink2.MAV_CMD_DO_REPOSITION
        change = mavlink2.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
        assert peer.command_long(go, [1.4, change, 0, 0, 42.0001, -71.0, 0]) == mavlink2.MAV_RESULT_DENIED
        assert peer.command_long(go, [0.7, change, 0, 0, 42.0001, -71.0, 0]) == mavlink2.MAV_RESULT_ACCEPTED
    finally:
        loop.stop()
        gcs.close()
        peer.ep.close()
