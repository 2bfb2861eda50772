"""A plain pymavlink (mavutil) ground station for the MAVLink vehicle tests, as operators script one."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2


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
