"""systemd notify protocol (READY, WATCHDOG, STOPPING, STATUS) over $NOTIFY_SOCKET, non-blocking.

No libsystemd: one AF_UNIX datagram per call, sent with MSG_DONTWAIT so a full socket queue
(``net.unix.max_dgram_qlen``, 10 here) drops the notification instead of stalling the loop.
Without ``NOTIFY_SOCKET`` (not run by systemd, or ``Type=`` is not notify) every call is a no-op
that returns False.  A socket path starting with '@' is in the abstract namespace.

The environment is read when a ``Notifier`` is built (``Notifier.from_env()``), not at import.
"""

from __future__ import annotations

import os
import socket
from collections.abc import Mapping


class Notifier:
    """Sends sd_notify datagrams to one socket address; ``address=None`` makes every call a no-op."""

    def __init__(self, address: str | None, watchdog_usec: int | None = None) -> None:
        self.address = address
        self.watchdog_usec = watchdog_usec
        self.sent = 0
        self.failed = 0
        self.last_error = ""
        self._sock: socket.socket | None = None
        if address:
            self._addr: str | bytes = "\0" + address[1:] if address.startswith("@") else address
            self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)

    @classmethod
    def from_env(cls, environ: Mapping[str, str] | None = None, pid: int | None = None) -> Notifier:
        """Build from NOTIFY_SOCKET, WATCHDOG_USEC and WATCHDOG_PID (defaults: os.environ, os.getpid())."""
        env = os.environ if environ is None else environ
        return cls(env.get("NOTIFY_SOCKET") or None, watchdog_usec_from_env(env, pid))

    @property
    def enabled(self) -> bool:
        return self._sock is not None

    def notify(self, state: str) -> bool:
        """Send newline-separated assignments (e.g. "READY=1\\nSTATUS=up"); True if the datagram left."""
        if self._sock is None:
            return False
        try:
            self._sock.sendto(state.encode("utf-8"), socket.MSG_DONTWAIT, self._addr)
        except OSError as exc:  # EAGAIN (queue full), ECONNREFUSED, ENOENT: never raise into the loop
            self.failed += 1
            self.last_error = f"{type(exc).__name__}: {exc}"
            return False
        self.sent += 1
        return True

    def ready(self, status: str | None = None) -> bool:
        """Tell systemd start-up is complete (Type=notify): READY=1, with an optional STATUS line."""
        return self.notify("READY=1" + (f"\nSTATUS={status}" if status else ""))

    def watchdog(self) -> bool:
        """Ping the watchdog (WatchdogSec=); call only while the loop is healthy."""
        return self.notify("WATCHDOG=1")

    def stopping(self, status: str | None = None) -> bool:
        """Tell systemd a clean shutdown has begun."""
        return self.notify("STOPPING=1" + (f"\nSTATUS={status}" if status else ""))

    def status(self, text: str) -> bool:
        """Free-form status shown by `systemctl status` (one line)."""
        return self.notify("STATUS=" + text.replace("\n", " "))

    def watchdog_period_ns(self) -> int | None:
        """How often to ping: half of WATCHDOG_USEC, in ns (None when no watchdog is armed for us)."""
        if not self.watchdog_usec:
            return None
        return self.watchdog_usec * 1000 // 2

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None


def watchdog_usec_from_env(environ: Mapping[str, str], pid: int | None = None) -> int | None:
    """WATCHDOG_USEC if it is meant for this process (WATCHDOG_PID unset or equal to our pid), else None."""
    raw = environ.get("WATCHDOG_USEC")
    if not raw:
        return None
    target = environ.get("WATCHDOG_PID")
    me = os.getpid() if pid is None else pid
    try:
        usec = int(raw)
        if target is not None and target != "" and int(target) != me:
            return None
    except ValueError:
        return None
    return usec if usec > 0 else None


def _once(state: str) -> bool:
    n = Notifier.from_env()
    try:
        return n.notify(state)
    finally:
        n.close()


def ready(status: str | None = None) -> bool:
    """One-shot READY=1 (reads NOTIFY_SOCKET now); the loop should keep a Notifier instead."""
    n = Notifier.from_env()
    try:
        return n.ready(status)
    finally:
        n.close()


def watchdog() -> bool:
    """One-shot WATCHDOG=1."""
    return _once("WATCHDOG=1")


def stopping(status: str | None = None) -> bool:
    """One-shot STOPPING=1."""
    return _once("STOPPING=1" + (f"\nSTATUS={status}" if status else ""))


def status(text: str) -> bool:
    """One-shot STATUS=text."""
    return _once("STATUS=" + text.replace("\n", " "))


def watchdog_period_ns() -> int | None:
    """Half of WATCHDOG_USEC in ns when the watchdog is armed for this process, else None."""
    usec = watchdog_usec_from_env(os.environ)
    return None if usec is None else usec * 1000 // 2
