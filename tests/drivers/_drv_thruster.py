"""Thruster port rigs for the contract tests: each ThrusterPort implementation (CAN on a virtual or remote bus,
MAVLink over UDP, signed or not) wired to its device side, in this process or a child one (the fake thrusters
in child processes are reused across tests until silenced; `stop_children` at the end of the session)."""

from __future__ import annotations

import subprocess
import threading
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import can
from _drv_common import KEY, LIMITS, TIMEOUT_NS, free_udp_port
from _drv_proc import start_fake_thruster, stop_process

from autopilot.clock import MonotonicClock
from drivers.can_thruster import CanThrusterDevice, CanThrusterLink
from drivers.fake_thruster import echo_once
from drivers.mavlink_core import MavEndpoint, Signing, UdpTransport
from drivers.mavlink_thruster import MavlinkThrusterDevice, MavlinkThrusterLink


class EchoThread:
    """An ideal in-process thruster: reports its setpoint as status every 10 ms until stopped."""

    def __init__(self, dev: Any) -> None:
        self.dev = dev
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="test-echo-thruster", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(0.01):
            echo_once(self.dev)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(1.0)


@dataclass
class ThrusterRig:
    link: Any
    clock: MonotonicClock
    silence: Callable[[], None]
    teardown: list[Callable[[], None]] = field(default_factory=list)

    def close(self) -> None:
        for fn in reversed(self.teardown):
            fn()


def can_virtual_rig() -> ThrusterRig:
    clock = MonotonicClock()
    ch = f"t-{uuid.uuid4().hex[:8]}"
    link = CanThrusterLink(can.Bus(interface="virtual", channel=ch), clock, LIMITS)
    dev = CanThrusterDevice(can.Bus(interface="virtual", channel=ch), clock, TIMEOUT_NS)
    echo = EchoThread(dev)
    return ThrusterRig(link, clock, echo.stop, [dev.close, echo.stop, link.close])


_CHILDREN: dict[str, subprocess.Popen[str]] = {}  # fake thrusters reused across tests until silenced


def _child(key: str, url: str, mavlink: bool) -> subprocess.Popen[str]:
    p = _CHILDREN.get(key)
    if p is None or p.poll() is not None:
        p = _CHILDREN[key] = start_fake_thruster(url, mavlink)
    return p


def stop_children() -> None:
    while _CHILDREN:
        stop_process(_CHILDREN.popitem()[1])


def can_remote_rig(url: str) -> ThrusterRig:
    """The link in this process, the fake thruster in a child process, the bus in the can_remote server."""
    clock = MonotonicClock()
    child = _child("can:" + url, url, mavlink=False)
    link = CanThrusterLink(can.Bus(interface="remote", channel=url), clock, LIMITS)
    return ThrusterRig(link, clock, lambda: stop_process(child), [link.close])


_MAV_CHILD_PORT: list[int] = []


def mavlink_2proc_rig() -> ThrusterRig:
    clock = MonotonicClock()
    p = _CHILDREN.get("mavlink")
    if p is None or p.poll() is not None or not _MAV_CHILD_PORT:
        _MAV_CHILD_PORT[:] = [free_udp_port()]
    port = _MAV_CHILD_PORT[0]
    child = _child("mavlink", f"udpin:127.0.0.1:{port}", mavlink=True)
    link_ep = MavEndpoint(UdpTransport("udpout", "127.0.0.1", port), clock, 1, 1, "ap")
    link = MavlinkThrusterLink(link_ep, clock, LIMITS, 1, 25)
    link_ep.start()
    return ThrusterRig(link, clock, lambda: stop_process(child), [link.close])


def mavlink_thruster_rig(signed: bool) -> ThrusterRig:
    clock = MonotonicClock()
    sig = Signing(KEY) if signed else None
    dev_ep = MavEndpoint(UdpTransport("udpin", "127.0.0.1", 0), clock, 1, 25, "dev", signing=sig)
    dev = MavlinkThrusterDevice(dev_ep, clock, LIMITS.max_thrust_n, TIMEOUT_NS)
    link_ep = MavEndpoint(UdpTransport("udpout", "127.0.0.1", dev_ep.transport.local_port), clock, 1, 1, "ap",
                          signing=sig)
    link = MavlinkThrusterLink(link_ep, clock, LIMITS, 1, 25)
    dev_ep.start()
    link_ep.start()
    echo = EchoThread(dev)
    return ThrusterRig(link, clock, echo.stop, [dev.close, echo.stop, link.close])
