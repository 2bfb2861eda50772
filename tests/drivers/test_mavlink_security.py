"""MAVLink 2 signing: key files, rejection and counting of unsigned/forged/replayed packets, the HMAC-first fix."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from _drv_common import KEY, REPO, wait_until
from pymavlink.dialects.v20 import common as mavlink2

from autopilot.clock import MonotonicClock
from drivers.errors import SigningKeyError
from drivers.mavlink_core import (
    MavEndpoint,
    SafeMAVLink,
    Signing,
    UdpTransport,
    load_signing_key,
    open_endpoint,
    passphrase_key,
)
from planner.errors import RiskpilotError


class _Sink:
    def __init__(self) -> None:
        self.packets: list[bytes] = []

    def write(self, buf: bytes) -> None:
        self.packets.append(bytes(buf))


def _signer(key: bytes, sysid: int = 255, compid: int = 190, t10us: int = 10**12) -> tuple[SafeMAVLink, _Sink]:
    sink = _Sink()
    mav = SafeMAVLink(sink, sysid, compid)
    mav.signing.secret_key, mav.signing.sign_outgoing, mav.signing.link_id = key, True, 0
    mav.signing.timestamp = t10us
    return mav, sink


def _heartbeat(mav) -> bytes:
    return bytes(mav.heartbeat_encode(6, 8, 0, 0, 0).pack(mav))


def _receiver(cls, key: bytes = KEY):
    rx = cls(None, 1, 1)
    rx.robust_parsing = True
    rx.signing.secret_key, rx.signing.sign_outgoing = key, True
    rx.signing.timestamp = 10**12
    return rx


def _accepted(rx, pkt: bytes) -> bool:
    msgs = rx.parse_buffer(pkt) or []
    return any(m.get_type() == "HEARTBEAT" for m in msgs)


# ---- key files ----------------------------------------------------------------------------------


def test_key_file_raw_or_hex_with_owner_only_mode_is_accepted(tmp_path: Path) -> None:
    raw, hexf = tmp_path / "raw.key", tmp_path / "hex.key"
    raw.write_bytes(KEY)
    hexf.write_text(KEY.hex() + "\n")
    for p in (raw, hexf):
        p.chmod(0o600)
        assert load_signing_key(p) == KEY
    raw.chmod(0o400)
    assert load_signing_key(raw) == KEY


@pytest.mark.parametrize("mode", [0o644, 0o640, 0o604, 0o660, 0o602])
def test_key_file_readable_or_writable_by_others_is_refused(tmp_path: Path, mode: int) -> None:
    p = tmp_path / "k"
    p.write_bytes(KEY)
    p.chmod(mode)
    with pytest.raises(SigningKeyError, match="chmod 600") as e:
        load_signing_key(p)
    assert isinstance(e.value, RiskpilotError) and f"{mode:04o}" in str(e.value)


def test_key_file_of_the_wrong_size_or_missing_is_refused(tmp_path: Path) -> None:
    p = tmp_path / "short"
    p.write_bytes(b"x" * 31)
    p.chmod(0o600)
    with pytest.raises(SigningKeyError, match="32 raw bytes"):
        load_signing_key(p)
    with pytest.raises(SigningKeyError, match="cannot read"):
        load_signing_key(tmp_path / "absent")


def test_a_refused_key_opens_no_socket(tmp_path: Path) -> None:
    p = tmp_path / "k"
    p.write_bytes(KEY)
    p.chmod(0o644)
    port = _free_udp()
    with pytest.raises(SigningKeyError):
        open_endpoint(f"udpin:127.0.0.1:{port}", MonotonicClock(), 1, 1, signing_key_file=str(p))
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", port))  # still free


def test_passphrase_key_matches_mavproxy() -> None:
    import hashlib

    assert passphrase_key("sekrit") == hashlib.sha256(b"sekrit").digest()


# ---- the HMAC-first fix -------------------------------------------------------------------------


def test_stock_pymavlink_is_locked_out_by_one_forged_packet() -> None:
    """Pins the pymavlink 2.4.50 flaw: if this starts failing, upstream fixed check_signature."""
    genuine, _ = _signer(KEY)
    forger, _ = _signer(os.urandom(32), t10us=10**12 + 10**9)  # wrong key, same stream, future time
    rx = _receiver(mavlink2.MAVLink)
    assert _accepted(rx, _heartbeat(genuine))
    assert not _accepted(rx, _heartbeat(forger))
    assert not _accepted(rx, _heartbeat(genuine))  # the genuine peer is now locked out


def test_forged_packet_does_not_lock_out_the_genuine_peer() -> None:
    genuine, _ = _signer(KEY)
    forger, _ = _signer(os.urandom(32), t10us=10**12 + 10**9)
    rx = _receiver(SafeMAVLink)
    assert _accepted(rx, _heartbeat(genuine))
    for _ in range(3):
        assert not _accepted(rx, _heartbeat(forger))
    assert all(_accepted(rx, _heartbeat(genuine)) for _ in range(5))
    assert rx.sig_rejects == {"bad_signature": 3}


def test_replay_and_unsigned_are_rejected_by_reason() -> None:
    genuine, _ = _signer(KEY)
    rx = _receiver(SafeMAVLink)
    pkt = _heartbeat(genuine)
    assert _accepted(rx, pkt)
    assert not _accepted(rx, pkt)  # the same bytes again: replay
    unsigned = mavlink2.MAVLink(_Sink(), 255, 190)
    assert not _accepted(rx, _heartbeat(unsigned))
    v1 = mavlink2.MAVLink(_Sink(), 255, 190)
    assert not _accepted(rx, bytes(v1.heartbeat_encode(6, 8, 0, 0, 0).pack(v1, force_mavlink1=True)))
    old, _ = _signer(KEY, compid=191, t10us=10**12 - 6000 * 1000 - 1)  # a new stream over a minute behind
    assert not _accepted(rx, _heartbeat(old))
    assert rx.sig_rejects == {"replay": 1, "unsigned": 2, "stale_stream": 1}


def test_signed_link_over_udp_counts_every_rejected_packet_and_keeps_working() -> None:
    clock = MonotonicClock()
    veh = MavEndpoint(UdpTransport("udpin", "127.0.0.1", 0), clock, 1, 1, "veh", signing=Signing(KEY))
    got: list[tuple[int, int]] = []
    veh.add_handler(lambda m, t: got.append((m.get_srcComponent(), m.get_msgId())))
    veh.start()
    addr = ("127.0.0.1", veh.transport.local_port)
    now10us = veh.mav.signing.timestamp  # from the wall clock, as a real peer's would be
    genuine, _ = _signer(KEY, t10us=now10us)
    forger, _ = _signer(os.urandom(32), t10us=now10us + 10**9)
    plain = mavlink2.MAVLink(_Sink(), 255, 190)
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            first = _heartbeat(genuine)
            for pkt in (first, _heartbeat(forger), _heartbeat(plain), first, _heartbeat(genuine)):
                s.sendto(pkt, addr)
            st = wait_until(lambda: (x := veh.stats()).rx + x.rejected_total >= 5 and x)
        assert st.rx == 2 and len(got) == 2
        assert st.rejected == {"bad_signature": 1, "unsigned": 1, "replay": 1}
    finally:
        veh.close()


def test_sends_from_two_threads_are_serialised() -> None:
    clock = MonotonicClock()
    rx = MavEndpoint(UdpTransport("udpin", "127.0.0.1", 0), clock, 1, 1, "rx", signing=Signing(KEY))
    tx = MavEndpoint(UdpTransport("udpout", "127.0.0.1", rx.transport.local_port), clock, 255, 190, "tx",
                     signing=Signing(KEY))
    rx.start()
    n = 400

    def burst() -> None:
        for i in range(n):
            tx.send(tx.mav.named_value_float_encode(i, b"X", float(i)))
            if i % 25 == 0:
                time.sleep(0.002)  # pace a little: the receiver's UDP buffer must not overflow

    try:
        threads = [threading.Thread(target=burst) for _ in range(2)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        st = wait_until(lambda: (x := rx.stats()).rx + x.rejected_total >= 2 * n and x, 5.0) or rx.stats()
        assert st.rejected_total == 0 and st.rx == 2 * n
        assert tx.stats().tx == 2 * n
    finally:
        tx.close()
        rx.close()


# ---- MAVLink 2 from the factory, not at import -----------------------------------------------


def test_mavlink20_is_set_by_the_factory_not_by_import(monkeypatch: pytest.MonkeyPatch) -> None:
    env = {k: v for k, v in os.environ.items() if k != "MAVLINK20"}
    out = subprocess.run([sys.executable, "-c", "import os, drivers.mavlink_link; print('MAVLINK20' in os.environ)"],
                         capture_output=True, text=True, cwd=REPO, env=env, check=True)
    assert out.stdout.strip() == "False"
    monkeypatch.delenv("MAVLINK20", raising=False)
    ep = open_endpoint(f"udpin:127.0.0.1:{_free_udp()}", MonotonicClock(), 1, 1, start=False)
    try:
        assert os.environ["MAVLINK20"] == "1"
        assert hasattr(ep.mav, "odometry_encode") and mavlink2.WIRE_PROTOCOL_VERSION == "2.0"
    finally:
        ep.close()


def _free_udp() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])
