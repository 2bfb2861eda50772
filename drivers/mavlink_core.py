"""MAVLink 2 endpoint: the HMAC-first signing fix, key files, locked sends and one rx thread per link.

The codec is pymavlink's generated `common` dialect for MAVLink 2 (imported explicitly, so the
v1 dialect can never be picked by accident); `open_endpoint` also sets MAVLINK20=1 for any
pymavlink `mavutil` user in the process. Each endpoint runs one receive thread named
"mavlink-rx:<name>" (started by start(), stopped by close()); sends are serialised by a lock.
"""

from __future__ import annotations

import collections
import hashlib
import hmac
import math
import os
import stat
import struct
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from autopilot.clock import Clock, WallClock
from autopilot.messages import LinkStats
from drivers.errors import LinkClosedError, SigningKeyError
from drivers.mavlink_transport import (  # re-exported: the endpoint's transports
    FdTransport,
    Transport,
    UdpTransport,
    open_serial,
    open_transport,
)
from drivers.stats import LinkCounters

__all__ = [
    "FdTransport",
    "MavEndpoint",
    "SafeMAVLink",
    "Signing",
    "Transport",
    "UdpTransport",
    "load_signing_key",
    "open_endpoint",
    "open_serial",
    "open_transport",
    "passphrase_key",
]

MAVLink_message = mavlink2.MAVLink_message
SIGNING_EPOCH_S = 1420070400  # 2015-01-01 UTC: MAVLink signing timestamps count 10 us from here
Handler = Callable[[Any, int], None]
Ticker = Callable[[int], None]

# --------------------------------------------------------------------------------------------
# Signing
# --------------------------------------------------------------------------------------------


class SafeMAVLink(mavlink2.MAVLink):  # type: ignore[misc]
    """pymavlink's codec with check_signature fixed: the HMAC is verified before the stream
    timestamp is stored, so a forged packet cannot advance the timestamp and lock out the
    genuine peer (pymavlink 2.4.50 stores it first). Rejections are counted by reason."""

    def __init__(self, file: Any, srcSystem: int = 0, srcComponent: int = 0) -> None:
        super().__init__(file, srcSystem, srcComponent)
        self.robust_parsing = True
        self.sig_rejects: collections.Counter[str] = collections.Counter()
        self._sig_reason: str | None = None

    def check_signature(self, msgbuf: bytearray, srcSystem: int, srcComponent: int) -> bool:
        key = self.signing.secret_key
        assert key is not None
        link_id = msgbuf[-13]
        tlow, thigh = self.mav_sign_unpacker.unpack(msgbuf[-12:-6])
        timestamp = tlow + (thigh << 32)
        digest = hashlib.sha256(bytes(key) + bytes(msgbuf[:-6])).digest()[:6]
        if not hmac.compare_digest(digest, bytes(msgbuf[-6:])):
            self._sig_reason = "bad_signature"
            return False
        stream_key = (link_id, srcSystem, srcComponent)
        last = self.signing.stream_timestamps.get(stream_key)
        if last is not None and timestamp <= last:
            self._sig_reason = "replay"
            return False
        if last is None and timestamp + 6000 * 1000 < self.signing.timestamp:
            self._sig_reason = "stale_stream"  # a new stream more than a minute behind us
            return False
        self.signing.stream_timestamps[stream_key] = timestamp
        self.signing.timestamp = max(self.signing.timestamp, timestamp)
        return True

    def decode(self, msgbuf: bytearray) -> Any:
        self._sig_reason = None
        try:
            return super().decode(msgbuf)
        except mavlink2.MAVError as exc:
            if self.signing.secret_key is not None and str(exc.message).startswith("Invalid signature"):
                self.sig_rejects[self._sig_reason or "unsigned"] += 1
            raise


def load_signing_key(path: str | Path) -> bytes:
    """The 32-byte key in `path` (raw bytes, or 64 hex digits); refuse a group/world-accessible file."""
    p = Path(path)
    try:
        st = p.stat()
        data = p.read_bytes()
    except OSError as exc:
        raise SigningKeyError(f"signing key file {p}: cannot read it ({exc.strerror})") from None
    if st.st_mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise SigningKeyError(
            f"signing key file {p} is accessible by group or others (mode {stat.S_IMODE(st.st_mode):04o}); "
            f"run: chmod 600 {p}"
        )
    if len(data) == 32:
        return data
    text = data.strip()
    if len(text) == 64:
        try:
            return bytes.fromhex(text.decode("ascii"))
        except (ValueError, UnicodeDecodeError):
            pass
    raise SigningKeyError(f"signing key file {p} must hold 32 raw bytes or 64 hex digits, got {len(data)} bytes")


def passphrase_key(passphrase: str) -> bytes:
    """The key MAVProxy's `signing key <passphrase>` uses: sha256(passphrase)."""
    return hashlib.sha256(passphrase.encode("utf-8")).digest()


@dataclass(frozen=True)
class Signing:
    key: bytes
    link_id: int = 0


# --------------------------------------------------------------------------------------------
# Endpoint
# --------------------------------------------------------------------------------------------

_BAD_DATA_REASONS = (
    ("Bad prefix", "bad_prefix"),
    ("invalid MAVLink CRC", "crc"),
    ("invalid MAVLink message length", "length"),
    ("invalid incompat_flags", "incompat_flags"),
    ("Invalid signature", ""),
)


def bad_data_reason(text: str) -> str:
    for prefix, key in _BAD_DATA_REASONS:
        if text.startswith(prefix):
            return key
    return "bad_data"


class _Writer:
    def __init__(self, transport: Transport) -> None:
        self.transport = transport

    def write(self, buf: bytes) -> None:
        self.transport.write(buf)


class MavEndpoint:
    """One MAVLink transport with our identity: parse + dispatch on an rx thread, locked sends, counters."""

    def __init__(
        self,
        transport: Transport,
        clock: Clock,
        system_id: int,
        component_id: int,
        name: str = "mav",
        signing: Signing | None = None,
        wall_clock: Clock | None = None,
        tick_s: float = 0.02,
    ) -> None:
        self.transport = transport
        self.clock = clock
        self.name = name
        self.system_id = system_id
        self.component_id = component_id
        self.mav = SafeMAVLink(_Writer(transport), system_id, component_id)
        self.counters = LinkCounters()
        self._send_lock = threading.Lock()
        self._handlers: list[Handler] = []
        self._tickers: list[Ticker] = []
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._tick_s = tick_s
        self.last_exception: BaseException | None = None
        self.closed = False
        if signing is not None:
            if len(signing.key) != 32:
                raise SigningKeyError("a MAVLink signing key must be 32 bytes")
            wall_ns = (wall_clock or WallClock()).now_ns()
            s = self.mav.signing
            s.secret_key = bytes(signing.key)
            s.sign_outgoing = True
            s.allow_unsigned_callback = None  # never accept unsigned packets once a key is set
            s.link_id = signing.link_id
            s.timestamp = max(0, (wall_ns // 1000 - SIGNING_EPOCH_S * 1_000_000) // 10)

    @property
    def signed(self) -> bool:
        return self.mav.signing.secret_key is not None

    def add_handler(self, fn: Handler) -> None:
        self._handlers.append(fn)

    def add_ticker(self, fn: Ticker) -> None:
        self._tickers.append(fn)

    def start(self) -> MavEndpoint:
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name=f"mavlink-rx:{self.name}", daemon=True)
            self._thread.start()
        return self

    def send(self, msg: Any) -> bool:
        """Pack (sequence number, signature) and write under the send lock; False if the write failed."""
        if self.closed:
            raise LinkClosedError(f"MAVLink link {self.name!r} used after close()")
        with self._send_lock:
            try:
                buf = msg.pack(self.mav)
            except (struct.error, ValueError, OverflowError):
                self.counters.reject("encode_error")  # a value the field cannot hold
                return False
            try:
                self.transport.write(buf)
            except OSError:
                self.counters.on_bus_error()
                return False
        self.counters.on_tx()
        return True

    def feed(self, data: bytes, t_ns: int) -> int:
        """Parse bytes and dispatch every message (the rx thread calls this; tests and benches may too); returns
        how many valid messages were dispatched."""
        try:
            msgs = self.mav.parse_buffer(data) or []
        except Exception as exc:  # the generated parser raising is a bug to count, not to die of
            self.last_exception = exc
            self.counters.reject("parse_error")
            self._reset_parser()
            return 0
        if self.transport.datagrams and self.mav.buf_len() > 0:
            self.counters.reject("truncated")  # MAVLink packets never span UDP datagrams
            self._reset_parser()
        return sum(self._dispatch(m, t_ns) for m in msgs)

    def _reset_parser(self) -> None:
        self.mav.buf = bytearray()
        self.mav.buf_index = 0
        self.mav.expected_length = mavlink2.HEADER_LEN_V1 + 2

    def _dispatch(self, m: Any, t_ns: int) -> bool:
        mid = m.get_msgId()
        if mid == mavlink2.MAVLINK_MSG_ID_BAD_DATA:
            reason = bad_data_reason(str(getattr(m, "reason", "")))
            if reason:
                self.counters.reject(reason)
            return False
        if isinstance(m, mavlink2.MAVLink_unknown):
            self.counters.reject("unknown_msgid")
            return False
        if m.get_srcSystem() == self.system_id and m.get_srcComponent() == self.component_id:
            self.counters.reject("own_echo")
            return False
        self.counters.on_rx(t_ns)
        for h in self._handlers:
            try:
                h(m, t_ns)
            except Exception as exc:
                self.last_exception = exc
                self.counters.reject("handler_error")
        return True

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data = self.transport.read(self._tick_s)
            except (OSError, ValueError) as exc:
                if self._stop.is_set():
                    break
                self.last_exception = exc
                self.counters.on_bus_error()
                self._stop.wait(self._tick_s)
                data = b""
            t_ns = self.clock.now_ns()
            if data and self.feed(data, t_ns):
                self.transport.confirm_sender()     # (udpin: only a valid message's sender is replied to)
            for tick in self._tickers:
                try:
                    tick(t_ns)
                except LinkClosedError:
                    return
                except Exception as exc:
                    self.last_exception = exc
                    self.counters.reject("ticker_error")

    def stats(self) -> LinkStats:
        st = self.counters.snapshot(self.clock.now_ns())
        rejected = dict(st.rejected)
        for k, v in self.mav.sig_rejects.items():
            rejected[k] = rejected.get(k, 0) + v
        return LinkStats(
            t_ns=st.t_ns,
            tx=st.tx,
            rx=st.rx,
            rejected=rejected,
            bus_errors=st.bus_errors,
            last_rx_ns=st.last_rx_ns,
        )

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=1.0)
        self.transport.close()


def open_endpoint(
    url: str,
    clock: Clock,
    system_id: int,
    component_id: int,
    name: str = "mav",
    signing_key_file: str = "",
    signing_link_id: int = 0,
    start: bool = True,
) -> MavEndpoint:
    """The factory: MAVLINK20=1 (for mavutil users), transport from `url`, signing from a key file."""
    os.environ["MAVLINK20"] = "1"
    signing = Signing(load_signing_key(signing_key_file), signing_link_id) if signing_key_file else None
    ep = MavEndpoint(open_transport(url), clock, system_id, component_id, name=name, signing=signing)
    return ep.start() if start else ep


def param_int(x: float, default: int = -1) -> int:
    """A float command parameter as an int (NaN/inf: `default`; found by the fuzz tests)."""
    return int(x) if math.isfinite(x) and abs(x) < 2**31 else default
