"""WATCHDOG=1 only while the loop is healthy: the notify thread of riskpilot.service against a loop that stalls.

In process, with a stand-in for the Autopilot (its cycle counter and newest cycle are all the
notify thread reads) and a real AF_UNIX notify socket: pings every half WATCHDOG_USEC while cycles
advance, none while the counter stands still or the loop watchdog reports a stall, and they
resume with the loop.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from types import SimpleNamespace

from _service_helpers import VESSEL_EXAMPLE, NotifySocket

from autopilot.sdnotify import Notifier
from riskpilot.service import Service
from riskpilot.service_config import load_service_config


@dataclass
class _Cycle:
    t_ns: int


class FakeLoop:
    """Counts cycles at 20 Hz on its own thread while `running`."""

    def __init__(self) -> None:
        self.cycle = 0
        self.last: _Cycle | None = None
        self.running = threading.Event()
        self._stop = threading.Event()
        self.t = threading.Thread(target=self._run, daemon=True)
        self.t.start()

    def _run(self) -> None:
        while not self._stop.wait(0.05):
            if self.running.is_set():
                self.cycle += 1
                self.last = _Cycle(time.monotonic_ns())

    def close(self) -> None:
        self._stop.set()
        self.t.join(1)


def test_pings_stop_while_the_loop_stalls_and_resume(notify_socket: NotifySocket):
    cfg = load_service_config(VESSEL_EXAMPLE, environ={})
    svc = Service(cfg, notifier=Notifier(str(notify_socket.path), watchdog_usec=200_000))   # a ping every 0.1 s
    loop = FakeLoop()
    svc.autopilot = loop  # type: ignore[assignment]
    svc.watchdog = SimpleNamespace(stalled=False)  # type: ignore[assignment]
    svc.status_text = lambda: "test"  # type: ignore[method-assign]
    th = threading.Thread(target=svc._notify_main, daemon=True)
    th.start()
    try:
        loop.running.set()
        healthy = notify_socket.drain(1.0)
        loop.running.clear()
        notify_socket.drain(0.3)                                   # the newest cycle ages past watchdog_s
        stalled = notify_socket.drain(1.0)
        loop.running.set()
        resumed = notify_socket.drain(1.0)
        svc.watchdog = SimpleNamespace(stalled=True)  # type: ignore[assignment]
        notify_socket.drain(0.2)
        watchdog_stall = notify_socket.drain(0.8)
    finally:
        svc._notify_stop.set()
        th.join(2)
        loop.close()

    def pings(msgs: list[tuple[float, str]]) -> int:
        return sum(m == "WATCHDOG=1" for _, m in msgs)

    assert 7 <= pings(healthy) <= 11, healthy
    assert pings(stalled) == 0, stalled
    assert 7 <= pings(resumed) <= 11, resumed
    assert pings(watchdog_stall) == 0, watchdog_stall
    assert any(m == "STATUS=test" for _, m in healthy)
