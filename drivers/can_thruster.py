"""The azimuthing thruster over CAN: DBC codec (cantools), the autopilot's ThrusterLink and the device side.

Frames are defined in drivers/thruster.dbc: THRUSTER_CMD (0x100) from the autopilot every control
cycle, and THRUSTER_STATUS (0x101) from the thruster, each with a 4-bit rolling counter and an 8-bit
checksum: a receiver rejects a bad checksum and a repeated counter (a frozen sender), so a stuck status
frame ages like a silent thruster. Receiving runs on one thread per endpoint (named "can-rx:link" / "can-rx:device", started
in the constructor, stopped by close()); every bad frame, bus error and listener exception is counted
and the thread keeps going. An endpoint opened from a config reopens a dead bus (a python-can-remote
server restarted, a USB adapter re-plugged) on that same thread, with a bounded back-off; opened from a
config while its bus cannot be reached (`BusUnreachableError`: the server not up yet), it starts down and
opens the bus the same way. A config that cannot work (`BusOpenError`) is raised at once.
"""

from __future__ import annotations

import contextlib
import errno
import functools
import math
import socket
import threading
from collections.abc import Callable
from importlib import resources
from typing import Any

import can
import cantools

from autopilot.clock import Clock
from autopilot.messages import LinkStats, ThrusterCommand, ThrusterFault, ThrusterLimits, ThrusterStatus
from drivers.config import CanConfig
from drivers.errors import BusOpenError, BusUnreachableError, LinkClosedError
from drivers.limits import clamp_setpoint
from drivers.stats import LinkCounters
from drivers.watchdog import CommandWatchdog, WatchdogDevice

CMD_NAME = "THRUSTER_CMD"
STATUS_NAME = "THRUSTER_STATUS"
ERROR_BACKOFF_S = 0.01  # after a receive error, so a dead adapter does not spin a core
RECV_TIMEOUT_S = 0.05  # the receive thread's poll (how soon it sees close())
DEAD_AFTER_ERRORS = 10  # receive or send errors in a row that make the bus dead (reopened)
REOPEN_FIRST_S = 0.1  # first reopen try after the bus was found dead ...
REOPEN_MAX_S = 1.0  # ... then doubling up to this between tries, for as long as it takes
CLOSE_JOIN_S = 2.0  # close() waits this long for the receive thread (longer only inside a blocking open)


class FrameError(Exception):
    """A frame that failed validation; `reason` is the counter key ("checksum", "length", ...)."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


@functools.cache
def load_database() -> Any:
    """The thruster DBC shipped in drivers/ (parsed once)."""
    text = resources.files("drivers").joinpath("thruster.dbc").read_text(encoding="utf-8")
    return cantools.database.load_string(text, database_format="dbc")


def checksum(frame_id: int, data7: bytes) -> int:
    """0xFF - ((sum(bytes 0..6) + id_lo + id_hi) mod 256): the checksum in byte 7 of both frames."""
    return 0xFF - ((sum(data7[:7]) + (frame_id & 0xFF) + ((frame_id >> 8) & 0xFF)) & 0xFF)


class ThrusterCodec:
    """Encode/decode of the two thruster frames, counter and checksum included."""

    def __init__(self) -> None:
        db = load_database()
        self.cmd = db.get_message_by_name(CMD_NAME)
        self.status = db.get_message_by_name(STATUS_NAME)
        self.cmd_id: int = self.cmd.frame_id
        self.status_id: int = self.status.frame_id
        sig = self.cmd.get_signal_by_name("ThrustN")
        self.thrust_step_n: float = sig.scale
        self.wire_max_thrust_n: float = float(sig.maximum)
        self.azimuth_step_rad: float = self.cmd.get_signal_by_name("AzimuthRad").scale
        self.wire_max_status_thrust_n: float = float(self.status.get_signal_by_name("ThrustN").maximum)
        self.wire_max_rpm: float = float(self.status.get_signal_by_name("Rpm").maximum)

    def quantize(self, thrust_n: float, azimuth_rad: float) -> tuple[float, float]:
        """The values as the wire carries them (what the receiver will decode)."""
        t = round(thrust_n / self.thrust_step_n) * self.thrust_step_n
        a = round(azimuth_rad / self.azimuth_step_rad) * self.azimuth_step_rad
        return round(t, 6), round(a, 6)

    def encode_command(self, thrust_n: float, azimuth_rad: float, enable: bool, counter: int) -> bytes:
        values = {
            "ThrustN": thrust_n,
            "AzimuthRad": azimuth_rad,
            "Enable": int(enable),
            "Counter": counter & 0xF,
            "Checksum": 0,
        }
        body = bytearray(self.cmd.encode(values))
        body[7] = checksum(self.cmd_id, bytes(body))
        return bytes(body)

    def decode_command(self, data: bytes | bytearray) -> tuple[float, float, bool, int]:
        """(thrust_n, azimuth_rad, enable, counter); raises FrameError on length, checksum or range."""
        if len(data) != 8:
            raise FrameError("length")
        if data[7] != checksum(self.cmd_id, bytes(data)):
            raise FrameError("checksum")
        v = self.cmd.decode(bytes(data), decode_choices=False)
        if not (-math.pi - 1e-3 <= v["AzimuthRad"] <= math.pi + 1e-3):
            raise FrameError("range")
        return float(v["ThrustN"]), float(v["AzimuthRad"]), bool(v["Enable"]), int(v["Counter"])

    def encode_status(
        self,
        thrust_n: float,
        rpm: float,
        azimuth_rad: float,
        temperature_c: float,
        fault: ThrusterFault,
        enabled: bool,
        counter: int,
    ) -> bytes:
        """One THRUSTER_STATUS; values outside the wire range are clipped to it (never raised)."""

        def clip(x: float, name: str) -> float:
            s = self.status.get_signal_by_name(name)
            return min(max(x, float(s.minimum)), float(s.maximum))

        body = bytearray(
            self.status.encode(
                {
                    "ThrustN": clip(thrust_n, "ThrustN"),
                    "Rpm": clip(rpm, "Rpm"),
                    "AzimuthRad": clip(azimuth_rad, "AzimuthRad"),
                    "TemperatureC": int(round(clip(temperature_c, "TemperatureC"))),
                    "Fault": int(fault),
                    "Enabled": int(enabled),
                    "Counter": counter & 0xF,
                    "Checksum": 0,
                }
            )
        )
        body[7] = checksum(self.status_id, bytes(body))
        return bytes(body)

    def decode_status(self, data: bytes | bytearray, t_ns: int) -> tuple[ThrusterStatus, int]:
        """(status stamped t_ns, counter); raises FrameError on length, checksum, range or fault code."""
        if len(data) != 8:
            raise FrameError("length")
        if data[7] != checksum(self.status_id, bytes(data)):
            raise FrameError("checksum")
        v = self.status.decode(bytes(data), decode_choices=False)
        if not (-math.pi - 1e-3 <= v["AzimuthRad"] <= math.pi + 1e-3):
            raise FrameError("range")
        try:
            fault = ThrusterFault(int(v["Fault"]))
        except ValueError:
            raise FrameError("fault_code") from None
        st = ThrusterStatus(
            t_ns=t_ns,
            thrust_n=float(v["ThrustN"]),
            rpm=float(v["Rpm"]),
            azimuth_rad=float(v["AzimuthRad"]),
            temperature_c=float(v["TemperatureC"]),
            fault=fault,
            enabled=bool(v["Enabled"]),
        )
        return st, int(v["Counter"])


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


class _CanEndpoint:
    """Bus + receive thread + counters shared by both sides.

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
        self.codec = ThrusterCodec()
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


class CanThrusterLink(_CanEndpoint):
    """The autopilot's ThrusterLink over CAN: sends THRUSTER_CMD, keeps the latest valid THRUSTER_STATUS.

    As the device does for commands, a status with a bad checksum is rejected ("checksum") and one whose
    counter repeats the previous one is rejected as stale ("counter_stale": a frozen controller repeating its
    last frame); neither replaces `status()` nor counts as a receipt, so the status ages and the loop's
    thruster_lost failsafe acts. A jump is accepted and counted (`counter_gaps`: lost frames).
    """

    def __init__(self, bus: can.BusABC | None, clock: Clock, limits: ThrusterLimits, own_bus: bool = True,
                 reopen: Callable[[], can.BusABC] | None = None, down_reason: str | None = None) -> None:
        self.limits = limits
        self._counter = 0
        self._status: ThrusterStatus | None = None
        self._last_status_counter: int | None = None
        self.counter_gaps = 0
        super().__init__(bus, clock, own_bus, reopen, name="link", down_reason=down_reason)

    @classmethod
    def open(cls, cfg: CanConfig, clock: Clock, limits: ThrusterLimits) -> CanThrusterLink:
        """The link on the configured bus; it reopens that bus when it dies.  A bus that cannot be reached now
        (BusUnreachableError: the python-can-remote server not up yet, the adapter not plugged in) does not fail:
        the link starts down (`down_reason`, command() sent=False, no status: the loop's thruster_lost) and opens
        it on its receive thread with the same back-off.  A config that cannot work raises BusOpenError."""
        bus, why = open_or_down(cfg)
        return cls(bus, clock, limits, own_bus=True, reopen=functools.partial(open_bus, cfg), down_reason=why)

    def command(self, thrust_n: float, azimuth_rad: float, enable: bool) -> ThrusterCommand:
        if self.closed:
            raise LinkClosedError("CAN thruster link used after close()")
        t, a, en, limited = clamp_setpoint(
            self.limits, thrust_n, azimuth_rad, enable, wire_max_thrust_n=self.codec.wire_max_thrust_n
        )
        t, a = self.codec.quantize(t, a)
        data = self.codec.encode_command(t, a, en, self._counter)
        sent = self._send(self.codec.cmd_id, data)
        if sent:
            self._counter = (self._counter + 1) & 0xF
        return ThrusterCommand(
            t_ns=self.clock.now_ns(), thrust_n=t, azimuth_rad=a, enable=en, limited=limited, sent=sent
        )

    def status(self) -> ThrusterStatus | None:
        return self._status

    def _on_reopen(self) -> None:
        self._last_status_counter = None  # the thruster's counter may have moved on while the bus was down

    def _on_frame(self, msg: can.Message) -> None:
        if msg.is_remote_frame or msg.is_extended_id or msg.arbitration_id != self.codec.status_id:
            self.counters.reject("foreign")
            return
        t_ns = self.clock.now_ns()
        try:
            st, counter = self.codec.decode_status(msg.data, t_ns)
        except FrameError as exc:
            self.counters.reject(exc.reason)
            return
        except Exception:  # cantools decode errors on garbage
            self.counters.reject("decode")
            return
        if self._last_status_counter is not None:
            step = (counter - self._last_status_counter) & 0xF
            if step == 0:
                self.counters.reject("counter_stale")
                return
            if step != 1:
                self.counter_gaps += 1
        self._last_status_counter = counter
        self._status = st
        self.counters.on_rx(t_ns)


class CanThrusterDevice(_CanEndpoint, WatchdogDevice):
    """The thruster's side (for the simulator): obeys valid THRUSTER_CMD frames, stops on a timeout.

    A frame whose counter repeats the previous one is rejected ("counter_stale"); a jump is
    accepted and counted ("counter_gap", i.e. lost frames). `setpoint()` gives zero thrust,
    disabled, once no valid command arrived for `command_timeout_ns`.
    """

    def __init__(self, bus: can.BusABC | None, clock: Clock, command_timeout_ns: int, own_bus: bool = True,
                 reopen: Callable[[], can.BusABC] | None = None, down_reason: str | None = None) -> None:
        self.watchdog = CommandWatchdog(command_timeout_ns)
        self._last_counter: int | None = None
        self.counter_gaps = 0
        self._status_counter = 0
        self._status_lock = threading.Lock()
        super().__init__(bus, clock, own_bus, reopen, name="device", down_reason=down_reason)

    @property
    def timeouts(self) -> int:
        return self.watchdog.timeouts

    @classmethod
    def open(cls, cfg: CanConfig, clock: Clock) -> CanThrusterDevice:
        """The device on the configured bus; it reopens that bus when it dies, and starts down (as the link does)
        when it cannot be reached now."""
        bus, why = open_or_down(cfg)
        return cls(bus, clock, cfg.command_timeout_ns, own_bus=True, reopen=functools.partial(open_bus, cfg),
                   down_reason=why)

    def _on_reopen(self) -> None:
        self._last_counter = None  # the link's counter may have moved on while the bus was down

    def _on_frame(self, msg: can.Message) -> None:
        if msg.is_remote_frame or msg.is_extended_id or msg.arbitration_id != self.codec.cmd_id:
            self.counters.reject("foreign")
            return
        try:
            thrust_n, azimuth_rad, enable, counter = self.codec.decode_command(msg.data)
        except FrameError as exc:
            self.counters.reject(exc.reason)
            return
        except Exception:
            self.counters.reject("decode")
            return
        if self._last_counter is not None:
            step = (counter - self._last_counter) & 0xF
            if step == 0:
                self.counters.reject("counter_stale")
                return
            if step != 1:
                self.counter_gaps += 1
        self._last_counter = counter
        t_ns = self.clock.now_ns()
        self.watchdog.accept(
            ThrusterCommand(
                t_ns=t_ns, thrust_n=thrust_n if enable else 0.0, azimuth_rad=azimuth_rad, enable=enable
            )
        )
        self.counters.on_rx(t_ns)

    def send_status(
        self,
        thrust_n: float,
        rpm: float,
        azimuth_rad: float,
        temperature_c: float,
        fault: ThrusterFault | None = None,
        enabled: bool | None = None,
    ) -> bool:
        """Send one THRUSTER_STATUS (the rolling counter advances when it was sent); fault defaults to
        CMD_TIMEOUT while timed out, else OK."""
        now = self.clock.now_ns()
        fault, enabled = self.watchdog.status_defaults(now, fault, enabled)
        with self._status_lock:
            data = self.codec.encode_status(thrust_n, rpm, azimuth_rad, temperature_c, fault, enabled,
                                            self._status_counter)
            sent = self._send(self.codec.status_id, data)
            if sent:
                self._status_counter = (self._status_counter + 1) & 0xF
        return sent
