"""A python-can bus that stays usable: opened from a config with one error naming it, received on a thread of its
own, and reopened when it dies.

`open_bus` opens the bus a `CanConfig` names (BusUnreachableError: not reachable now, e.g. a python-can-remote
server not up yet; BusOpenError: the config cannot work).  `CanEndpoint` owns a bus and one receive thread
("can-rx:<name>", started in the constructor, stopped by close()): every bad frame, bus error and handler exception
is counted and the thread goes on; a dead bus (a server restarted, a USB adapter re-plugged) is shut down and
reopened on that same thread with a bounded back-off, and an endpoint may start down and open its bus the same way.
The thruster's two sides (drivers.can_thruster) are its subclasses.
"""

from __future__ import annotations

import contextlib
import errno
import socket
import threading
from collections.abc import Callable
from typing import Any

import can

from autopilot.clock import Clock
from autopilot.messages import LinkStats
from drivers.config import CanConfig
from drivers.errors import BusOpenError, BusUnreachableError
from drivers.stats import LinkCounters

ERROR_BACKOFF_S = 0.01  # after a receive error, so a dead adapter does not spin a core
RECV_TIMEOUT_S = 0.05  # the receive thread's poll (how soon it sees close())
DEAD_AFTER_ERRORS = 10  # receive or send errors in a row that make the bus dead (reopened)
REOPEN_FIRST_S = 0.1  # first reopen try after the bus was found dead ...
REOPEN_MAX_S = 1.0  # ... then doubling up to this between tries, for as long as it takes
CLOSE_JOIN_S = 2.0  # close() waits this long for the receive thread (longer only inside a blocking open)


# errors opening a bus that say it is not there *now* (retried); anything else says the config cannot work
_UNREACHABLE_ERRNOS = frozenset({errno.ECONNREFUSED, errno.ECONNRESET, errno.ECONNABORTED, errno.ETIMEDOUT,
                                 errno.EHOSTUNREACH, errno.ENETUNREACH, errno.ENETDOWN, errno.ENODEV, errno.ENXIO,
                                 errno.ENOENT, errno.EBUSY, errno.EAGAIN})


def bus_unreachable(exc: BaseException) -> bool:
    """An error opening a bus that means "not reachable now" rather than "configured wrong": a refused, reset or
    timed-out connection (python-can-remote's server not up yet), a host name that does not resolve yet, an adapter
    or serial device that is not there (ENODEV, ENXIO, ENOENT), also when python-can wraps it (its cause)."""
    seen: BaseException | None = exc
    for _ in range(4):
        if seen is None:
            break
        if type(seen).__name__ == "WebsocketClosed" or isinstance(seen, (ConnectionError, TimeoutError,
                                                                         socket.gaierror)):
            return True
        code = seen.error_code if isinstance(seen, can.CanError) else getattr(seen, "errno", None)
        if code in _UNREACHABLE_ERRNOS:
            return True
        seen = seen.__cause__ or seen.__context__
    return False


def open_bus(cfg: CanConfig, **extra: Any) -> can.BusABC:
    """The python-can bus named in the config; any failure is one error naming it: BusUnreachableError when
    the bus is not reachable now (`bus_unreachable`), else BusOpenError (the config cannot work)."""
    kwargs: dict[str, Any] = dict(extra)
    if cfg.bitrate and cfg.interface not in ("virtual", "remote"):
        kwargs["bitrate"] = cfg.bitrate
    try:
        return can.Bus(interface=cfg.interface, channel=cfg.channel, **kwargs)
    except Exception as exc:  # OSError, CanError, ImportError, ValueError, ... (kvaser without canlib: NameError)
        what = f"CAN bus interface={cfg.interface!r} channel={cfg.channel!r}: {type(exc).__name__}: {exc}"
        if bus_unreachable(exc):
            raise BusUnreachableError(f"cannot reach {what}") from exc
        raise BusOpenError(f"cannot open {what}") from exc


def open_or_down(cfg: CanConfig) -> tuple[can.BusABC | None, str | None]:
    """(the bus, None), or (None, why) when it cannot be reached now; raises BusOpenError when the config cannot
    work.  What the endpoints' `open(cfg)` start from."""
    try:
        return open_bus(cfg), None
    except BusUnreachableError as exc:
        return None, str(exc)


class _Listener(can.Listener):
    """Routes frames to a handler; turns every exception into a counted event (the thread survives)."""

    def __init__(self, handle: Any, counters: LinkCounters, stop: threading.Event) -> None:
        self._handle = handle
        self._counters = counters
        self._stop = stop
        self.last_exception: BaseException | None = None

    def on_message_received(self, msg: can.Message) -> None:
        try:
            if msg.is_error_frame:
                self._counters.on_bus_error()
                return
            self._handle(msg)
        except Exception as exc:  # a bug in a handler must not stop reception
            self.last_exception = exc
            self._counters.reject("listener_error")

    def on_error(self, exc: Exception) -> None:
        """An exception in bus.recv: count, back off, go on."""
        self.last_exception = exc
        self._counters.on_bus_error()
        self._stop.wait(ERROR_BACKOFF_S)


_DEAD_ERRNOS = frozenset({errno.ENODEV, errno.ENETDOWN, errno.ENXIO, errno.EBADF, errno.EPIPE,
                          errno.ECONNRESET, errno.ENOTCONN})


def bus_is_dead(exc: BaseException) -> bool:
    """An error that says the bus itself is gone (not one bad frame): python-can-remote's closed websocket,
    a dropped connection, a removed adapter (ENODEV / ENETDOWN), a bus that was shut down."""
    if type(exc).__name__ == "WebsocketClosed" or isinstance(exc, (ConnectionError, EOFError)):
        return True
    code = getattr(exc, "error_code", None) if isinstance(exc, can.CanError) else getattr(exc, "errno", None)
    if code in _DEAD_ERRNOS:
        return True
    return isinstance(exc, can.CanOperationError) and "closed bus" in str(exc)


def _shutdown_quietly(bus: can.BusABC, counters: LinkCounters, dead: bool) -> None:
    """Shut a bus down without raising; a dead one's socket is closed first (python-can-remote's shutdown
    otherwise waits for the server's close handshake)."""
    if dead:
        sock = getattr(bus, "socket", None)
        if isinstance(sock, socket.socket):
            with contextlib.suppress(OSError):
                sock.close()
    try:
        bus.shutdown()
    except Exception:  # e.g. the python-can-remote server is already gone
        counters.on_bus_error()
        bus._is_shutdown = True  # python-can would retry (and raise) in __del__


class CanEndpoint:
    """Bus + receive thread + counters: the base of a CAN device driver's both sides (drivers.can_thruster).

    One thread per endpoint, `can-rx:<name>`, started here and stopped by close(), receives and, when
    the bus is dead (an error that says so, or DEAD_AFTER_ERRORS receive or send errors in a row) and the
    endpoint can reopen it (`reopen`: given by `open(cfg)`), shuts the dead bus down and reopens it on
    the same thread, REOPEN_FIRST_S after the failure, then doubling up to REOPEN_MAX_S between tries.
    While it is down a send fails (`sent=False`, counted in bus_errors) without raising.

    `bus` may be None (with `reopen`): the endpoint starts down, as after a failure, and opens the bus
    on its thread (`open(cfg)` does this when the bus cannot be reached at start).  `down_reason` says
    why it is down, in one line (None while up); `notice`, if set, is called on the receive thread with
    a one-line text when the bus goes down and when it is up again.
    """

    def __init__(self, bus: can.BusABC | None, clock: Clock, own_bus: bool,
                 reopen: Callable[[], can.BusABC] | None = None, name: str = "can",
                 down_reason: str | None = None) -> None:
        if bus is None and (reopen is None or not own_bus):
            raise ValueError("an endpoint without a bus needs reopen= to open one")
        self.bus: can.BusABC | None = bus
        self.clock = clock
        self.counters = LinkCounters()
        self._own_bus = own_bus
        self._reopen = reopen if own_bus else None
        self._stop = threading.Event()
        self._send_lock = threading.Lock()
        self._dead = threading.Event()        # set by either thread; the receive thread reopens
        self._rx_errors_in_row = 0
        self._tx_errors_in_row = 0
        self.name = name
        self.down_since_ns: int | None = None if bus is not None else clock.now_ns()  # found dead (None: up)
        self._down_reason: str | None = None if bus is not None else (down_reason or "CAN bus not opened yet")
        self.notice: Callable[[str], None] | None = None
        self.listener = _Listener(self._on_frame, self.counters, self._stop)
        self.closed = False
        self._thread = threading.Thread(target=self._run, name=f"can-rx:{name}", daemon=True)
        self._thread.start()

    # --- the receive thread -----------------------------------------------------------------
    def _run(self) -> None:
        while not self._stop.is_set():
            bus = self.bus
            if bus is None or (self._dead.is_set() and self._reopen is not None):
                self._recover()
                continue
            try:
                msg = bus.recv(RECV_TIMEOUT_S)
            except Exception as exc:
                self._rx_errors_in_row += 1
                if bus_is_dead(exc) or self._rx_errors_in_row >= DEAD_AFTER_ERRORS:
                    self._dead.set()
                self.listener.on_error(exc)
                continue
            self._rx_errors_in_row = 0
            if msg is not None:
                self.listener.on_message_received(msg)

    def _recover(self) -> None:
        """Shut the dead bus down, then reopen it with a bounded back-off until it opens or close() is called."""
        with self._send_lock:
            old, self.bus = self.bus, None
        if self.down_since_ns is None:
            self.down_since_ns = self.clock.now_ns()
        if old is not None:
            exc = self.listener.last_exception
            self._down_reason = "CAN bus lost" + (f": {type(exc).__name__}: {exc}" if exc is not None else "")
            self._say(f"{self._down_reason}; reopening it every {REOPEN_MAX_S:g} s at most")
            _shutdown_quietly(old, self.counters, dead=True)
        assert self._reopen is not None
        wait_s = REOPEN_FIRST_S
        tries = 0
        while not self._stop.wait(wait_s):
            tries += 1
            try:
                new = self._reopen()
            except Exception as exc:  # BusOpenError, or anything else an adapter's constructor raises
                self.counters.on_reconnect_attempt(False)
                self._down_reason = str(exc) if isinstance(exc, BusOpenError) else f"{type(exc).__name__}: {exc}"
                wait_s = min(2 * wait_s, REOPEN_MAX_S)
                continue
            self.counters.on_reconnect_attempt(True)
            with self._send_lock:
                if self._stop.is_set():  # close() came while opening: it will not see this bus
                    _shutdown_quietly(new, self.counters, dead=False)
                    return
                self.bus = new
                self._rx_errors_in_row = self._tx_errors_in_row = 0
                self._dead.clear()
                down_ns = self.clock.now_ns() - (self.down_since_ns or 0)
                self.down_since_ns = None
                self._down_reason = None
            self._on_reopen()
            self._say(f"CAN bus up after {tries} tries, {down_ns / 1e9:.1f} s down")
            return

    def _say(self, text: str) -> None:
        fn = self.notice
        if fn is not None:
            try:
                fn(text)
            except Exception:  # a notice must not stop the receive thread
                self.counters.reject("listener_error")

    def _on_reopen(self) -> None:
        """Forget per-stream state (rolling counters) after the bus came back."""

    def _on_frame(self, msg: can.Message) -> None:
        raise NotImplementedError

    # --- sending ------------------------------------------------------------------------------
    def _send(self, frame_id: int, data: bytes) -> bool:
        msg = can.Message(arbitration_id=frame_id, data=data, is_extended_id=False)
        with self._send_lock:
            bus = self.bus
            if bus is None:  # down, reopening
                self.counters.on_bus_error()
                return False
            try:
                bus.send(msg, timeout=0.01)
            except Exception as exc:  # can.CanError, OSError, WebsocketClosed, ...: never into the loop
                self.counters.on_bus_error()
                self._tx_errors_in_row += 1
                if bus_is_dead(exc) or self._tx_errors_in_row >= DEAD_AFTER_ERRORS:
                    self._dead.set()
                return False
            self._tx_errors_in_row = 0
        self.counters.on_tx()
        return True

    @property
    def down_reason(self) -> str | None:
        """Why the bus is down, one line naming interface and channel (the last open error), or None while up."""
        if self.bus_up:
            return None
        return self._down_reason or "CAN bus down"

    @property
    def bus_up(self) -> bool:
        """False while the bus is known dead (being reopened, or for good without `reopen`)."""
        return self.bus is not None and not self._dead.is_set()

    def stats(self) -> LinkStats:
        return self.counters.snapshot(self.clock.now_ns())

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        self._stop.set()
        self._thread.join(CLOSE_JOIN_S)
        with self._send_lock:
            bus, self.bus = self.bus, None
        if self._own_bus and bus is not None:
            _shutdown_quietly(bus, self.counters, dead=self._dead.is_set())
