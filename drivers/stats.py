"""Thread-safe link counters behind every driver's `stats()`."""

from __future__ import annotations

import threading
from collections import Counter

from autopilot.messages import LinkStats


class LinkCounters:
    """tx / rx / rejected-by-reason / bus errors / last valid receipt, updated from any thread.

    A link that reopens its bus (the CAN endpoints) also counts `reconnect_attempts` (every try to
    reopen it) and `reconnects` (the tries that succeeded); `LinkStats` does not carry them.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.tx = 0
        self.rx = 0
        self.bus_errors = 0
        self.rejected: Counter[str] = Counter()
        self.last_rx_ns: int | None = None
        self.reconnect_attempts = 0
        self.reconnects = 0

    def on_tx(self) -> None:
        with self._lock:
            self.tx += 1

    def on_rx(self, t_ns: int) -> None:
        with self._lock:
            self.rx += 1
            self.last_rx_ns = t_ns

    def reject(self, reason: str) -> None:
        with self._lock:
            self.rejected[reason] += 1

    def on_bus_error(self) -> None:
        with self._lock:
            self.bus_errors += 1

    def on_reconnect_attempt(self, ok: bool) -> None:
        with self._lock:
            self.reconnect_attempts += 1
            self.reconnects += int(ok)

    def snapshot(self, t_ns: int) -> LinkStats:
        with self._lock:
            return LinkStats(
                t_ns=t_ns,
                tx=self.tx,
                rx=self.rx,
                rejected=dict(self.rejected),
                bus_errors=self.bus_errors,
                last_rx_ns=self.last_rx_ns,
            )
