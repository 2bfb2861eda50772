"""Rigs for the driver tests: each port implementation wired to its peer on loopback or in-process."""

from __future__ import annotations

import math
import os
import socket
import subprocess
import sys
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any

import can
from pymavlink.dialects.v20 import common as mavlink2

from autopilot.clock import MonotonicClock
from autopilot.gcs_commands import GcsCommands
from autopilot.messages import GoalCommand, SetModeCommand, ThrusterLimits, VehicleMode
from autopilot.modes import ModeManager
from drivers.can_thruster import CanThrusterDevice, CanThrusterLink
from drivers.fake_thruster import echo_once
from drivers.mavlink_core import FdTransport, MavEndpoint, Signing, UdpTransport, open_serial
from drivers.mavlink_gcs import MavlinkPeer
from drivers.mavlink_nav import GeoOrigin
from drivers.mavlink_thruster import MavlinkThrusterDevice, MavlinkThrusterLink
from drivers.mavlink_vehicle import MavlinkStateSource, MavlinkVehicleLink, VehicleOptions
from riskpilot import rig

LIMITS = ThrusterLimits(max_thrust_n=8.0, azimuth_limit_rad=math.radians(150.0), reverse_thrust=True)
TIMEOUT_NS = 300_000_000
KEY = bytes(range(32))
ORIGIN = GeoOrigin(42.3601, -71.0942, 5.0)
VESSEL_SPEED = 0.5      # m/s: the vehicle links' one ground speed (VehicleOptions.speed_mps)
REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def start_can_remote(port: int, channel: str = "hil") -> subprocess.Popen[bytes]:
    """`python -m can_remote` on 127.0.0.1:port (a virtual bus in its own process); waits until it listens."""
    return rig.start_can_server(port, timeout_s=10.0, channel=channel)


def wait_until(pred: Callable[[], Any], timeout_s: float = 2.0, step_s: float = 0.005) -> Any:
    """Poll `pred` until truthy (returns its value) or the timeout (returns the last value)."""
    end = time.monotonic() + timeout_s
    while True:
        v = pred()
        if v or time.monotonic() > end:
            return v
        time.sleep(step_s)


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


def start_fake_thruster(url: str, mavlink: bool = False) -> subprocess.Popen[str]:
    where = ["--mavlink", url, "--max-thrust-n", str(LIMITS.max_thrust_n)] if mavlink else [
        "--interface", "remote", "--channel", url]
    p = subprocess.Popen([sys.executable, "-m", "drivers.fake_thruster", *where, "--timeout-s", str(TIMEOUT_NS / 1e9)],
                         stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, cwd=REPO)
    assert p.stdout is not None
    line = p.stdout.readline().strip()
    assert line == "ready", f"fake thruster did not start: {line!r}"
    return p


def stop_process(p: subprocess.Popen[str]) -> str:
    if p.poll() is None:
        assert p.stdin is not None
        p.stdin.close()
        try:
            p.wait(5)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
    assert p.stdout is not None
    return p.stdout.read()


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


class LoopStandIn:
    """What the onboard loop does with a GroundStationLink's commands, for driver tests without a loop: a thread
    polls the link every 5 ms, keeps each command in `commands` and answers it with command_result (`refuse(cmd)`:
    why it is refused, or None to carry it out).  Arming and mode requests are acknowledged only then."""

    def __init__(self, link: Any, refuse: Callable[[Any], str | None] | None = None) -> None:
        self.link = link
        self.refuse = refuse or (lambda cmd: None)
        self.commands: list[Any] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="loop-stand-in", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(0.005):
            for cmd in self.link.poll():
                with self._lock:
                    self.commands.append(cmd)
                self.link.command_result(cmd, self.refuse(cmd))

    def take(self) -> list[Any]:
        """The commands seen since the last take."""
        with self._lock:
            out, self.commands = self.commands, []
        return out

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(2.0)


class ModeDecisions:
    """A LoopStandIn `refuse` that keeps the mode the way the loop would for guided go-tos: mode requests are carried
    out, and a guided-only goal is refused outside GUIDED (in the loop: autopilot.gcs_commands.GcsCommands)."""

    def __init__(self, mode: VehicleMode = VehicleMode.HOLD) -> None:
        self.mode = mode

    def __call__(self, cmd: Any) -> str | None:
        if isinstance(cmd, SetModeCommand):
            self.mode = cmd.mode
        elif isinstance(cmd, GoalCommand) and cmd.guided_only and self.mode is not VehicleMode.GUIDED:
            return f"{cmd.request} refused: needs GUIDED mode"
        return None


class _GoalKeeper:
    """The loop's ReplanManager as far as GcsCommands uses it: the goal it was given (nothing is planned)."""

    def __init__(self) -> None:
        self.goal_set = False
        self.world = SimpleNamespace(goal=SimpleNamespace(x_m=0.0, y_m=0.0, radius_m=1.0))

    def set_goal(self, x_m: float, y_m: float, radius_m: float | None = None) -> None:
        r = self.world.goal.radius_m if radius_m is None else radius_m
        self.world = SimpleNamespace(goal=SimpleNamespace(x_m=x_m, y_m=y_m, radius_m=r))
        self.goal_set = True

    def retry(self) -> None:
        pass


class LoopDecisions:
    """A LoopStandIn `refuse` that decides as the onboard loop does: the loop's own GcsCommands and ModeManager
    (autopilot.gcs_commands, autopilot.modes), over a stand-in planner and executor that only keep the goal.  The
    vessel's estimate is fresh, its position `position` (default the origin; None: unknown) and its heading
    `heading_rad` (default north)."""

    def __init__(self) -> None:
        self.position: tuple[float, float] | None = (0.0, 0.0)
        self.heading_rad = 0.0
        self.modes = ModeManager()
        self.manager = _GoalKeeper()
        executor = SimpleNamespace(hold=lambda pose=None: None, hold_here=lambda: None)
        self.commands = GcsCommands(self.modes, self.manager, executor, lambda topic, record: None,  # type: ignore[arg-type]
                                    item_radius_m=1.0)

    def __call__(self, cmd: Any) -> str | None:
        return self.commands.command(cmd, time.monotonic_ns(), {"state_fresh": True}, self.position, self.heading_rad)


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

    def decide(self, refuse: Callable[[Any], str | None] | None = None) -> LoopStandIn:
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


class MavutilGcs:
    """A plain pymavlink (mavutil) ground station, as operators script one, sending to a udpin vehicle on `port` as
    system `system_id`.  Needs MAVLINK20=1 in the environment (monkeypatch.setenv).  A udpin vehicle replies to
    every ground station it heard, so `wait` keeps to the messages addressed to this one."""

    def __init__(self, port: int, system_id: int, component_id: int = 190, timeout_s: float = 3.0) -> None:
        from pymavlink import mavutil

        self.system_id, self.component_id = system_id, component_id
        self.conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=system_id,
                                               source_component=component_id, dialect="common")
        self.mav = self.conn.mav
        self.seen: list[Any] = []          # every message read, addressed to us or not
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:     # our heartbeat makes the vehicle reply to us
            self.mav.heartbeat_send(mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, mavlink2.MAV_STATE_ACTIVE)
            if self.wait("HEARTBEAT", 0.2, mine=False) is not None:
                return
        self.conn.close()
        raise AssertionError(f"system {system_id}: no vehicle heartbeat")

    def _mine(self, m: Any) -> bool:
        ts, tc = getattr(m, "target_system", None), getattr(m, "target_component", None)
        return ts == self.system_id and tc in (0, self.component_id)

    def wait(self, kind: str, timeout_s: float = 2.0, pred: Callable[[Any], bool] | None = None,
             mine: bool = True) -> Any | None:
        """The next `kind` message (addressed to us unless `mine` is False) matching `pred`, or None."""
        end = time.monotonic() + timeout_s
        while (left := end - time.monotonic()) > 0:
            m = self.conn.recv_match(blocking=True, timeout=min(left, 0.1))
            if m is None:
                continue
            self.seen.append(m)
            if m.get_type() == kind and (not mine or self._mine(m)) and (pred is None or pred(m)):
                return m
        return None

    def drain(self) -> int:
        """Read every message already waiting (into `seen`) without blocking; how many.  A lockstep run sends faster
        than real time: a test reads as it goes, or the socket's buffer drops what the vehicle sent."""
        n = 0
        while (m := self.conn.recv_match(blocking=False)) is not None:
            self.seen.append(m)
            n += 1
        return n

    def received(self, kind: str) -> list[Any]:
        """The `kind` messages read so far that were addressed to us."""
        return [m for m in self.seen if m.get_type() == kind and self._mine(m)]

    def status_text(self, timeout_s: float = 2.0, pred: Callable[[str], bool] | None = None,
                    since: int | None = None) -> str | None:
        """The next whole STATUSTEXT text matching `pred` (status_texts), or None."""
        got = self.status_texts(1, timeout_s, pred, since)
        return got[0] if got else None

    def status_texts(self, n: int, timeout_s: float = 2.0, pred: Callable[[str], bool] | None = None,
                     since: int | None = None) -> list[str]:
        """The next `n` whole STATUSTEXT texts matching `pred` (fewer at the timeout), from seen[since:] on (default:
        what arrives from now), each text's MAVLink 2 chunks joined as the spec says: by sender and id, in chunk_seq
        order, the first field holding a NUL the last; id 0 is a text of its own.  Decoded as UTF-8 from the fields'
        bytes (pymavlink's .text is ASCII-decoded)."""
        idx = len(self.seen) if since is None else since
        parts: dict[tuple[int, int, int], dict[int, bytes]] = {}
        out: list[str] = []
        end = time.monotonic() + timeout_s
        while len(out) < n:
            while idx < len(self.seen) and len(out) < n:
                m = self.seen[idx]
                idx += 1
                if m.get_type() != "STATUSTEXT":
                    continue
                raw = bytes(m._text_raw).ljust(50, b"\0")
                if m.id == 0:
                    whole = raw
                else:
                    key = (m.get_srcSystem(), m.get_srcComponent(), m.id)
                    got = parts.setdefault(key, {})
                    got[m.chunk_seq] = raw
                    last = min((k for k, v in got.items() if b"\0" in v), default=None)
                    if last is None or any(k not in got for k in range(last)):
                        continue
                    whole = b"".join(got[k] for k in range(last + 1))
                    del parts[key]
                text = whole.split(b"\0", 1)[0].decode("utf-8", errors="replace")
                if pred is None or pred(text):
                    out.append(text)
            left = end - time.monotonic()
            if len(out) >= n or left <= 0:
                break
            self.wait("STATUSTEXT", min(left, 0.1), mine=False)       # (appends to seen)
        return out

    def close(self) -> None:
        self.conn.close()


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


def bridge_to_loop(vehicle: MavlinkVehicleLink) -> Callable[[Any], None]:
    """A lockstep injection (hil_sim.lockstep.run_mission's `injections`, at 0.0) that puts `vehicle` beside the
    mission's scripted ground station: the loop also polls the vehicle link's commands and answers them through it
    (command_result), and its telemetry also goes out on the wire.  The loop decides in sim time; a test that sends
    a request waits, in its injection, until the link has queued it (`queued`), so the next cycle takes it."""

    def bridge(m: Any) -> None:
        gcs = m.gcs
        poll, result, send = gcs.poll, gcs.command_result, gcs.send_telemetry

        def both_poll() -> list[Any]:
            return [*poll(), *vehicle.poll()]

        def both_result(cmd: Any, refused: str | None) -> None:
            result(cmd, refused)
            vehicle.command_result(cmd, refused)

        def both_send(tel: Any) -> None:
            send(tel)
            vehicle.send_telemetry(tel)

        gcs.poll, gcs.command_result, gcs.send_telemetry = both_poll, both_result, both_send

    return bridge


def queued(vehicle: MavlinkVehicleLink, timeout_s: float = 10.0) -> bool:
    """Wait (wall time) until the vehicle link has a command queued for the loop."""
    return bool(wait_until(lambda: len(vehicle._commands) > 0, timeout_s))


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
