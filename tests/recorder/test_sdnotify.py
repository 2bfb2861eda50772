"""sd_notify through a real AF_UNIX datagram socket (path and abstract), watchdog period, non-blocking sends."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import uuid
from pathlib import Path

import pytest

from autopilot import sdnotify
from autopilot.clock import MonotonicClock
from autopilot.sdnotify import Notifier, watchdog_usec_from_env


def _listener(address: str) -> socket.socket:
    s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    s.bind("\0" + address[1:] if address.startswith("@") else address)
    s.settimeout(5.0)
    return s


def _recv(s: socket.socket) -> str:
    return s.recv(4096).decode()


@pytest.fixture
def path_socket(tmp_path: Path):
    addr = str(tmp_path / "notify.sock")
    s = _listener(addr)
    yield addr, s
    s.close()


def test_ready_watchdog_stopping_arrive_on_a_path_socket(path_socket, monkeypatch):
    addr, s = path_socket
    monkeypatch.setenv("NOTIFY_SOCKET", addr)
    n = Notifier.from_env()
    assert n.enabled
    assert n.ready("drivers up")
    assert _recv(s) == "READY=1\nSTATUS=drivers up"
    assert n.watchdog() and n.watchdog()
    assert _recv(s) == "WATCHDOG=1" and _recv(s) == "WATCHDOG=1"
    assert n.status("holding\nposition")
    assert _recv(s) == "STATUS=holding position"
    assert n.stopping()
    assert _recv(s) == "STOPPING=1"
    assert n.sent == 5 and n.failed == 0
    n.close()


def test_module_functions_read_notify_socket_from_the_environment(path_socket, monkeypatch):
    addr, s = path_socket
    monkeypatch.setenv("NOTIFY_SOCKET", addr)
    assert sdnotify.ready("up") and sdnotify.watchdog() and sdnotify.stopping()
    assert [_recv(s) for _ in range(3)] == ["READY=1\nSTATUS=up", "WATCHDOG=1", "STOPPING=1"]


def test_abstract_namespace_socket():
    addr = f"@riskpilot-test-{uuid.uuid4().hex}"
    s = _listener(addr)
    try:
        n = Notifier.from_env({"NOTIFY_SOCKET": addr})
        assert n.ready() and n.watchdog() and n.stopping()
        assert [_recv(s) for _ in range(3)] == ["READY=1", "WATCHDOG=1", "STOPPING=1"]
    finally:
        s.close()


def test_a_child_process_notifies_through_the_inherited_environment(path_socket):
    addr, s = path_socket
    code = "from autopilot import sdnotify; sdnotify.ready('child'); sdnotify.watchdog(); sdnotify.stopping()"
    env = {**os.environ, "NOTIFY_SOCKET": addr}
    subprocess.run([sys.executable, "-c", code], env=env, check=True, timeout=60)
    assert [_recv(s) for _ in range(3)] == ["READY=1\nSTATUS=child", "WATCHDOG=1", "STOPPING=1"]


def test_without_notify_socket_every_call_is_a_no_op(monkeypatch):
    monkeypatch.delenv("NOTIFY_SOCKET", raising=False)
    n = Notifier.from_env()
    assert not n.enabled
    assert n.ready() is False and n.watchdog() is False and n.stopping() is False
    assert sdnotify.watchdog() is False


def test_a_full_socket_queue_drops_instead_of_blocking(path_socket):
    addr, _s = path_socket  # nobody reads: the kernel queue (max_dgram_qlen) fills up
    n = Notifier(addr)
    mono = MonotonicClock()
    worst = 0
    for _ in range(200):
        t0 = mono.now_ns()
        n.watchdog()
        worst = max(worst, mono.now_ns() - t0)
    assert n.failed > 0 and n.sent + n.failed == 200
    assert "BlockingIOError" in n.last_error or "Resource temporarily unavailable" in n.last_error
    assert worst < 50_000_000  # a blocking sendto would hang for ever here


def test_a_vanished_socket_is_counted_not_raised(tmp_path):
    n = Notifier(str(tmp_path / "gone.sock"))
    assert n.ready() is False and n.failed == 1


@pytest.mark.parametrize(
    "env, expected",
    [
        ({}, None),
        ({"WATCHDOG_USEC": "2000000"}, 1_000_000_000),
        ({"WATCHDOG_USEC": "2000000", "WATCHDOG_PID": "4242"}, 1_000_000_000),
        ({"WATCHDOG_USEC": "2000000", "WATCHDOG_PID": "1"}, None),  # armed for another process
        ({"WATCHDOG_USEC": "0"}, None),
        ({"WATCHDOG_USEC": "soon"}, None),
    ],
)
def test_watchdog_period_is_half_of_watchdog_usec_for_our_pid(env, expected):
    n = Notifier(None, watchdog_usec_from_env(env, pid=4242))
    assert n.watchdog_period_ns() == expected


def test_module_watchdog_period_uses_our_pid(monkeypatch):
    monkeypatch.setenv("WATCHDOG_USEC", "2000000")
    monkeypatch.setenv("WATCHDOG_PID", str(os.getpid()))
    assert sdnotify.watchdog_period_ns() == 1_000_000_000
