"""A dead CAN bus is reopened: the python-can-remote server killed and restarted, a virtual bus shut under the link.

The link and the device each reopen their own bus on their receive thread (`can-rx:link`, `can-rx:device`), with a
bounded back-off, and count the tries; while the bus is down `command()` returns sent=False and never raises, and no
status arrives, so the status ages (what the loop's thruster_lost failsafe times out on).
"""

from __future__ import annotations

import signal
import threading
import time
import uuid

import can
import pytest
from _drv_common import LIMITS, TIMEOUT_NS, free_tcp_port, wait_until
from _drv_proc import start_can_remote
from _drv_thruster import EchoThread

from autopilot.clock import MonotonicClock
from drivers import can_bus
from drivers.can_bus import bus_is_dead, bus_unreachable, open_bus
from drivers.can_thruster import CanThrusterDevice, CanThrusterLink
from drivers.config import CanConfig
from drivers.errors import BusOpenError, BusUnreachableError


def _rx_threads() -> list[str]:
    return [t.name for t in threading.enumerate() if t.name.startswith("can-rx:")]


def _drive(link: CanThrusterLink, thrust_n: float, pred, timeout_s: float) -> bool:
    """Command at ~100 Hz until pred() (True) or the timeout (False); command() must never raise."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        link.command(thrust_n, 0.1, True)
        if pred():
            return True
        time.sleep(0.01)
    return False


class Opener:
    """A reopen callable for a virtual channel that fails its first `fail` calls (an adapter still unplugged)."""

    def __init__(self, channel: str, fail: int = 0) -> None:
        self.channel, self.fail, self.calls = channel, fail, 0
        self.times: list[float] = []

    def __call__(self) -> can.BusABC:
        self.calls += 1
        self.times.append(time.monotonic())
        if self.calls <= self.fail:
            raise BusOpenError(f"cannot open CAN bus interface='virtual' channel={self.channel!r}: unplugged")
        return can.Bus(interface="virtual", channel=self.channel)


def test_the_errors_that_mean_a_dead_bus() -> None:
    from can_remote.websocket import WebsocketClosed

    assert bus_is_dead(WebsocketClosed(1006, "Socket closed unexpectedly"))
    assert bus_is_dead(BrokenPipeError(32, "Broken pipe")) and bus_is_dead(ConnectionResetError(104, "reset"))
    assert bus_is_dead(can.CanOperationError("Failed to receive: No such device", 19))  # socketcan, adapter gone
    assert bus_is_dead(can.CanOperationError("Failed to transmit: Network is down", 100))
    assert bus_is_dead(can.CanOperationError("Cannot operate on a closed bus"))
    assert not bus_is_dead(can.CanOperationError("adapter hiccup"))
    assert not bus_is_dead(can.CanOperationError("Failed to transmit: No buffer space available", 105))
    assert not bus_is_dead(RuntimeError("bug"))


def test_a_virtual_bus_shut_under_the_link_is_reopened_with_a_bounded_back_off() -> None:
    ch = f"r-{uuid.uuid4().hex[:8]}"
    clock = MonotonicClock()
    opener = Opener(ch, fail=3)
    link = CanThrusterLink(can.Bus(interface="virtual", channel=ch), clock, LIMITS, reopen=opener)
    dev = CanThrusterDevice(can.Bus(interface="virtual", channel=ch), clock, TIMEOUT_NS)
    echo = EchoThread(dev)
    try:
        assert _drive(link, 2.0, lambda: (s := link.status()) is not None and s.thrust_n == pytest.approx(2.0), 2.0)
        assert link.bus_up
        old = link.bus
        assert old is not None
        old.shutdown()  # the adapter goes away under the link
        t_dead = time.monotonic()
        assert wait_until(lambda: not link.bus_up, 1.0)
        c = link.command(3.0, 0.1, True)  # down: no exception, nothing sent
        assert not c.sent and c.thrust_n == pytest.approx(3.0)
        last = link.status()
        assert _drive(link, 3.0, lambda: link.counters.reconnects == 1, 5.0)
        assert link.bus is not old and link.bus_up
        assert link.down_since_ns is None
        # 3 failed tries then one that opened, 0.1 s, then 0.2, 0.4, 0.8 s apart (doubling, at most 1 s)
        assert (link.counters.reconnect_attempts, link.counters.reconnects, opener.calls) == (4, 1, 4)
        gaps = [b - a for a, b in zip([t_dead, *opener.times], opener.times, strict=False)]
        assert all(g <= can_bus.REOPEN_MAX_S + 0.3 for g in gaps), gaps
        assert gaps[-1] >= 0.7, gaps
        # commands reach the device again, and its status comes back (fresh, newer than before the outage)
        assert _drive(link, 3.0, lambda: dev.setpoint().thrust_n == pytest.approx(3.0)
                      and (s := link.status()) is not None and s.thrust_n == pytest.approx(3.0), 2.0)
        st = link.status()
        assert st is not None and last is not None and st.t_ns > last.t_ns
        assert link.command(3.0, 0.1, True).sent
    finally:
        echo.stop()
        dev.close()
        link.close()
    assert _rx_threads() == []


def test_after_a_reopen_the_status_counter_is_forgotten() -> None:
    """The thruster's counter moved on while the bus was down: the first status after the reopen is taken whatever
    its counter (here the very one seen last before the outage), the next repeat is stale again."""
    from autopilot.messages import ThrusterFault
    from drivers.can_thruster import ThrusterCodec

    ch = f"r-{uuid.uuid4().hex[:8]}"
    codec = ThrusterCodec()
    link = CanThrusterLink(can.Bus(interface="virtual", channel=ch), MonotonicClock(), LIMITS, reopen=Opener(ch))
    raw = can.Bus(interface="virtual", channel=ch)

    def status(thrust_n: float, counter: int) -> can.Message:
        return can.Message(arbitration_id=0x101, is_extended_id=False,
                           data=codec.encode_status(thrust_n, 0.0, 0.0, 20.0, ThrusterFault.OK, True, counter))

    try:
        raw.send(status(1.0, 7))
        raw.send(status(2.0, 7))
        assert wait_until(lambda: link.stats().rejected.get("counter_stale") == 1)
        assert link.stats().rx == 1 and link.status().thrust_n == 1.0
        old = link.bus
        assert old is not None
        old.shutdown()
        assert wait_until(lambda: link.counters.reconnects == 1 and link.bus_up, 5.0)
        raw.send(status(3.0, 7))
        assert wait_until(lambda: link.stats().rx == 2)
        assert link.status().thrust_n == 3.0
        raw.send(status(4.0, 7))
        assert wait_until(lambda: link.stats().rejected.get("counter_stale") == 2)
        assert link.stats().rx == 2 and link.status().thrust_n == 3.0
    finally:
        raw.shutdown()
        link.close()
    assert _rx_threads() == []


def test_close_during_the_reopen_back_off_returns_at_once_and_leaves_no_thread() -> None:
    ch = f"r-{uuid.uuid4().hex[:8]}"
    opener = Opener(ch, fail=10**6)  # never comes back
    before = set(threading.enumerate())
    link = CanThrusterLink(can.Bus(interface="virtual", channel=ch), MonotonicClock(), LIMITS, reopen=opener)
    try:
        assert "can-rx:link" in _rx_threads()
        assert link.bus is not None
        link.bus.shutdown()
        assert wait_until(lambda: opener.calls >= 3, 3.0)  # in the back-off between tries now
        assert not link.command(1.0, 0.0, True).sent
    finally:
        t0 = time.monotonic()
        link.close()
        took = time.monotonic() - t0
    assert took < 0.3, took
    assert _rx_threads() == [] and set(threading.enumerate()) <= before
    n = opener.calls
    time.sleep(1.2)
    assert opener.calls == n  # nothing tries to reopen after close()
    assert link.counters.reconnects == 0 and link.counters.reconnect_attempts == n


def test_a_bus_given_without_reopen_stays_down_and_counts_as_before() -> None:
    ch = f"r-{uuid.uuid4().hex[:8]}"
    link = CanThrusterLink(can.Bus(interface="virtual", channel=ch), MonotonicClock(), LIMITS)
    try:
        assert link.bus is not None
        link.bus.shutdown()
        assert wait_until(lambda: link.stats().bus_errors >= 3, 2.0)
        assert not link.bus_up and not link.command(1.0, 0.0, True).sent
        assert link.counters.reconnect_attempts == 0
    finally:
        link.close()
    assert _rx_threads() == []


def test_remote_server_killed_and_restarted_on_the_same_port() -> None:
    """SIGKILL the python-can-remote server, start it again on the same port: link and device come back by
    themselves (both opened from a config, as the service and the HIL open them)."""
    port = free_tcp_port()
    cfg = CanConfig("remote", f"ws://127.0.0.1:{port}/", 0, TIMEOUT_NS / 1e9)
    server = start_can_remote(port, "hil")
    clock = MonotonicClock()
    link = dev = echo = None
    try:
        link = CanThrusterLink.open(cfg, clock, LIMITS)
        dev = CanThrusterDevice.open(cfg, clock)
        echo = EchoThread(dev)
        assert _drive(link, 2.0, lambda: (s := link.status()) is not None and s.thrust_n == pytest.approx(2.0), 3.0)
        server.send_signal(signal.SIGKILL)
        server.wait()
        assert _drive(link, 2.0, lambda: not link.bus_up and not dev.bus_up, 2.0)
        last = link.status()
        assert last is not None
        time.sleep(0.5)  # the loop goes on commanding into a dead link; the status only ages
        assert not link.command(2.0, 0.1, True).sent and link.status() == last
        assert clock.now_ns() - last.t_ns > 400_000_000
        t_restart = clock.now_ns()
        server = start_can_remote(port, "hil")
        # back within a few seconds (the back-off is at most 1 s): commands reach the device, status comes back
        assert _drive(link, 3.0, lambda: link.counters.reconnects == 1 and dev.counters.reconnects == 1, 4.0), (
            link.counters.reconnect_attempts, dev.counters.reconnect_attempts)
        assert _drive(link, 3.0, lambda: dev.setpoint().thrust_n == pytest.approx(3.0)
                      and (s := link.status()) is not None and s.t_ns > t_restart
                      and s.thrust_n == pytest.approx(3.0), 3.0)
        assert link.command(3.0, 0.1, True).sent
        assert link.counters.reconnect_attempts >= 1 and dev.counters.reconnect_attempts >= 1
    finally:
        if echo is not None:
            echo.stop()
        for ep in (dev, link):
            if ep is not None:
                ep.close()
        if server.poll() is None:
            server.kill()
        server.wait()
    assert _rx_threads() == []


# ---- a bus that cannot be reached at start (the python-can-remote server not up yet) ----------------------------


def test_the_errors_that_mean_a_bus_cannot_be_reached_now() -> None:
    import errno
    import socket

    import serial

    assert bus_unreachable(ConnectionRefusedError(errno.ECONNREFUSED, "Connection refused"))
    assert bus_unreachable(socket.gaierror(-2, "Name or service not known"))  # DNS not up yet
    assert bus_unreachable(TimeoutError("timed out"))
    assert bus_unreachable(OSError(errno.ENODEV, "No such device"))  # socketcan: adapter not plugged in (yet)
    wrapped = can.CanInitializationError("could not open port /dev/ttyACM0")  # slcan wraps pyserial's error
    wrapped.__cause__ = serial.SerialException(errno.ENOENT, "could not open port /dev/ttyACM0")
    assert bus_unreachable(wrapped)
    assert not bus_unreachable(OSError(errno.EAFNOSUPPORT, "Address family not supported by protocol"))  # no SocketCAN
    assert not bus_unreachable(OSError("pcanbasic library not found."))
    assert not bus_unreachable(can.CanInterfaceNotImplementedError('Unknown interface type "bogus"'))
    assert not bus_unreachable(ImportError("No module named 'usb'"))
    assert not bus_unreachable(ValueError("bad channel"))


@pytest.mark.parametrize("cfg, unreachable", [
    (CanConfig("remote", "ws://127.0.0.1:1/", 0, 0.3), True),       # nothing listens (real connect)
    (CanConfig("slcan", "/dev/ttyRISKPILOT-NONE", 0, 0.3), True),  # adapter not plugged in (real pyserial open)
    (CanConfig("bogus", "x", 0, 0.3), False),                      # unknown interface name
    (CanConfig("vector", "0", 0, 0.3), False),                     # python-can: Vector is Windows-only
])
def test_open_bus_tells_cannot_reach_from_cannot_work(cfg: CanConfig, unreachable: bool) -> None:
    with pytest.raises(BusOpenError) as e:
        open_bus(cfg)
    msg = str(e.value)
    assert isinstance(e.value, BusUnreachableError) is unreachable, msg
    assert msg.startswith("cannot reach CAN bus" if unreachable else "cannot open CAN bus"), msg
    assert f"interface={cfg.interface!r} channel={cfg.channel!r}" in msg and "\n" not in msg


def test_a_config_that_cannot_work_fails_open_at_once_and_leaves_no_thread() -> None:
    for cfg in (CanConfig("bogus", "x", 0, 0.3), CanConfig("vector", "0", 0, 0.3)):
        with pytest.raises(BusOpenError) as e:
            CanThrusterLink.open(cfg, MonotonicClock(), LIMITS)
        assert not isinstance(e.value, BusUnreachableError)
        with pytest.raises(BusOpenError):
            CanThrusterDevice.open(cfg, MonotonicClock())
    assert _rx_threads() == []


def test_opened_before_the_server_starts_down_and_comes_up_when_it_starts() -> None:
    """At boot the python-can-remote server is not up yet: link and device open anyway, down; the link's commands are
    sent=False, no status arrives; both keep trying with the bounded back-off and come up once a real server is
    started on the port, without anything else being done."""
    port = free_tcp_port()
    cfg = CanConfig("remote", f"ws://127.0.0.1:{port}/", 0, TIMEOUT_NS / 1e9)
    clock = MonotonicClock()
    link = CanThrusterLink.open(cfg, clock, LIMITS)
    dev = CanThrusterDevice.open(cfg, clock)
    notices: list[str] = []
    link.notice = notices.append
    server = echo = None
    try:
        assert not link.bus_up and not dev.bus_up and link.bus is None
        why = link.down_reason
        assert why is not None and why.startswith(f"cannot reach CAN bus interface='remote' channel='ws://127.0.0.1:{port}/'")
        assert "ConnectionRefusedError" in why and "\n" not in why
        assert "can-rx:link" in _rx_threads() and "can-rx:device" in _rx_threads()
        c = link.command(2.0, 0.1, True)
        assert not c.sent and c.thrust_n == pytest.approx(2.0)
        assert wait_until(lambda: link.counters.reconnect_attempts >= 3, 5.0)  # 0.1, 0.2, 0.4 s
        assert link.counters.reconnects == 0 and link.status() is None and link.down_reason is not None
        assert dev.send_status(0.0, 0.0, 0.0, 20.0) is False
        s = link.stats()
        assert (s.tx, s.rx, s.last_rx_ns) == (0, 0, None) and s.bus_errors >= 1
        echo = EchoThread(dev)
        server = start_can_remote(port, "boot")
        assert _drive(link, 2.0, lambda: link.bus_up and dev.bus_up, 6.0), (
            link.counters.reconnect_attempts, dev.counters.reconnect_attempts)
        assert _drive(link, 2.0, lambda: (st := link.status()) is not None and st.thrust_n == pytest.approx(2.0), 4.0)
        assert dev.setpoint().thrust_n == pytest.approx(2.0)
        assert (link.counters.reconnects, dev.counters.reconnects) == (1, 1)
        assert link.down_reason is None and link.down_since_ns is None and link.command(2.0, 0.1, True).sent
        assert len(notices) == 1 and notices[0].startswith("CAN bus up after "), notices
    finally:
        if echo is not None:
            echo.stop()
        dev.close()
        link.close()
        if server is not None:
            server.kill()
            server.wait()
    assert _rx_threads() == []


def test_close_while_down_from_the_start_returns_at_once() -> None:
    port = free_tcp_port()
    link = CanThrusterLink.open(CanConfig("remote", f"ws://127.0.0.1:{port}/", 0, 0.3), MonotonicClock(), LIMITS)
    assert wait_until(lambda: link.counters.reconnect_attempts >= 2, 3.0)
    t0 = time.monotonic()
    link.close()
    assert time.monotonic() - t0 < can_bus.CLOSE_JOIN_S  # the join did not time out: the thread has ended
    assert _rx_threads() == [] and link.closed


def test_the_fake_thruster_says_ready_only_once_its_bus_is_up() -> None:
    """Started before the python-can-remote server, drivers.fake_thruster printed "ready" with its bus down (the
    device now starts down and keeps trying); now it says on stderr that it waits, and "ready" when the bus is up."""
    import subprocess
    import sys
    import threading

    port = free_tcp_port()
    p = subprocess.Popen([sys.executable, "-m", "drivers.fake_thruster", "--interface", "remote", "--channel",
                          f"ws://127.0.0.1:{port}/"], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    assert p.stdout is not None and p.stderr is not None and p.stdin is not None
    lines: list[str] = []
    errs: list[str] = []
    readers = [threading.Thread(target=out.extend, args=(f,), daemon=True)
               for out, f in ((lines, p.stdout), (errs, p.stderr))]
    for r in readers:
        r.start()
    server = None
    try:
        (waiting,) = wait_until(lambda: errs, 10.0)
        assert waiting.startswith("waiting for the bus: cannot reach CAN bus interface='remote'"), waiting
        assert not wait_until(lambda: lines, 1.0)          # no "ready" while nothing listens
        server = start_can_remote(port, "late")
        assert wait_until(lambda: lines, 20.0) == ["ready\n"]
    finally:
        p.stdin.close()
        p.wait(10)
        if server is not None:
            server.terminate()
            server.wait(10)
    for r in readers:
        r.join(5)
    assert p.returncode == 0 and lines[-1].startswith("rx=")
