"""MAVLink transports: UDP (udpin / udpout) and byte streams (serial ports, pty masters in tests)."""

from __future__ import annotations

import contextlib
import os
import select
import socket
from typing import Any, Protocol

from drivers.config import check_url
from drivers.errors import LinkOpenError

MAX_UDP_PEERS = 8


class Transport(Protocol):
    datagrams: bool  # True: each read() returns whole packets (UDP); False: a byte stream

    def read(self, timeout_s: float) -> bytes: ...

    def confirm_sender(self) -> None:
        """The last read carried a valid message: its sender may be replied to (udpin; else nothing)."""
        ...

    def write(self, buf: bytes) -> None: ...

    def close(self) -> None: ...


class UdpTransport:
    """udpin: bind HOST:PORT and reply to every peer a valid MAVLink message came from (the last MAX_UDP_PEERS;
    a datagram that is not one, e.g. a port scan's junk, registers nothing); udpout: send to HOST:PORT."""

    datagrams = True

    def __init__(self, mode: str, host: str, port: int) -> None:
        self.mode = mode
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        with contextlib.suppress(OSError):  # room for bursts (a mission download, a param list)
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        try:
            if mode == "udpin":
                self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                self.sock.bind((host, port))
                self.peers: list[tuple[str, int]] = []
                self._sender: tuple[str, int] | None = None   # of the last datagram read
            else:
                self.sock.bind(("127.0.0.1" if host.startswith("127.") else "", 0))
                self.peers = [(socket.gethostbyname(host), port)]
        except OSError as exc:
            self.sock.close()
            raise LinkOpenError(f"cannot open {mode}:{host}:{port}: {exc.strerror or exc}") from None
        self.sock.setblocking(False)

    @property
    def local_port(self) -> int:
        return int(self.sock.getsockname()[1])

    def read(self, timeout_s: float) -> bytes:
        r, _, _ = select.select([self.sock], [], [], timeout_s)
        if not r:
            return b""
        try:
            data, addr = self.sock.recvfrom(65535)
        except (BlockingIOError, ConnectionRefusedError):
            return b""
        if self.mode == "udpin":
            self._sender = addr
        return data

    def confirm_sender(self) -> None:
        addr = self._sender if self.mode == "udpin" else None
        if addr is None:
            return
        if addr in self.peers:
            self.peers.remove(addr)      # the most recently heard is evicted last
        self.peers.append(addr)
        del self.peers[:-MAX_UDP_PEERS]

    def write(self, buf: bytes) -> None:
        for addr in self.peers:
            # ConnectionRefused: the peer is not up yet (ICMP port unreachable); UDP is fire and forget
            with contextlib.suppress(ConnectionRefusedError):
                self.sock.sendto(buf, addr)

    def close(self) -> None:
        self.sock.close()


class FdTransport:
    """A byte stream on a file descriptor (a serial port's, or a pty master in tests)."""

    datagrams = False

    def __init__(self, fd: int, owner: Any = None) -> None:
        self.fd = fd
        self._owner = owner  # keeps a pyserial object alive

    def read(self, timeout_s: float) -> bytes:
        r, _, _ = select.select([self.fd], [], [], timeout_s)
        if not r:
            return b""
        try:
            return os.read(self.fd, 4096)
        except (BlockingIOError, InterruptedError):
            return b""

    def confirm_sender(self) -> None:
        """A byte stream has one peer."""

    def write(self, buf: bytes) -> None:
        view = memoryview(buf)
        while view:
            n = os.write(self.fd, view)
            view = view[n:]

    def close(self) -> None:
        if self._owner is not None:
            self._owner.close()
        else:
            os.close(self.fd)


def open_serial(device: str, baud: int) -> FdTransport:
    import serial  # pyserial

    try:
        ser = serial.Serial(device, baud, timeout=0, write_timeout=1.0)
    except (serial.SerialException, OSError, ValueError) as exc:
        raise LinkOpenError(f"cannot open serial:{device}:{baud}: {exc}") from None
    return FdTransport(ser.fileno(), owner=ser)


def open_transport(url: str) -> Transport:
    """udpin:HOST:PORT, udpout:HOST:PORT or serial:/DEVICE:BAUD (LinkOpenError if it cannot be opened)."""
    check_url(url, "MAVLink url")
    kind, rest = url.split(":", 1)
    target, _, num = rest.rpartition(":")
    if kind == "serial":
        return open_serial(target, int(num))
    return UdpTransport(kind, target, int(num))
