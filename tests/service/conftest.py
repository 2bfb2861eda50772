"""Fixtures of the service tests: a loopback CAN bus process, a real HIL process, a NOTIFY_SOCKET, log readers."""

from __future__ import annotations

import json
import shutil
import socket
import subprocess
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from riskpilot import rig

REPO = Path(__file__).resolve().parent.parent.parent
MCAP_JS = REPO / "tools" / "mcap-js"
VESSEL_EXAMPLE = REPO / "deploy" / "vessel.toml"


@pytest.fixture(scope="session")
def can_port() -> Iterator[int]:
    """One python-can-remote server process (virtual channel 'hil', 127.0.0.1 only) for the session."""
    port = rig.free_tcp_port()
    proc = rig.start_can_server(port)
    yield port
    rig.stop_process(proc, timeout_s=5.0)


@dataclass
class Rig:
    ports: rig.RigPorts
    dir: Path
    hil: subprocess.Popen[str]
    vessel_toml: Path       # deploy/vessel.toml pointed at this rig's ports

    def service(self, *extra: str, env: dict[str, str] | None = None, log_dir: Path | None = None,
                config: Path | None = None) -> subprocess.Popen[str]:
        return rig.start_service(config or self.vessel_toml, log_dir or self.dir / "logs", *extra, env=env)

    def logs(self) -> list[Path]:
        return sorted((self.dir / "logs").glob("riskpilot_*.mcap"))


@pytest.fixture
def hil_rig(tmp_path: Path, can_port: int) -> Iterator[Rig]:
    """`riskpilot sim hil` (paper waves, the built-in vessel at the origin) as its own process on fresh ports,
    and deploy/vessel.toml pointed at the same ports."""
    ports = rig.RigPorts(can_port, rig.free_udp_port(), rig.free_udp_port())
    hil_cfg = tmp_path / "hil.toml"
    hil_cfg.write_text(rig.hil_config_text(ports), encoding="utf-8")
    vessel = tmp_path / "vessel.toml"
    vessel.write_text(rig.with_ports(VESSEL_EXAMPLE.read_text(encoding="utf-8"), ports), encoding="utf-8")
    hil = rig.start_hil(hil_cfg)
    yield Rig(ports, tmp_path, hil, vessel)
    rig.stop_process(hil, timeout_s=10.0)


class NotifySocket:
    """An AF_UNIX datagram socket bound in tmp_path playing systemd's notify socket; records (t, datagram)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(str(path))
        self.sock.settimeout(0.1)
        self.messages: list[tuple[float, str]] = []

    def drain(self, seconds: float) -> list[tuple[float, str]]:
        """Receive for `seconds`; returns what arrived meanwhile (also appended to `messages`)."""
        import time

        got: list[tuple[float, str]] = []
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            try:
                data = self.sock.recv(4096)
            except TimeoutError:
                continue
            got.append((time.monotonic(), data.decode("utf-8")))
        self.messages += got
        return got

    def with_key(self, key: str) -> list[tuple[float, str]]:
        return [(t, m) for t, m in self.messages if any(line.startswith(key) for line in m.splitlines())]

    def close(self) -> None:
        self.sock.close()


@pytest.fixture
def notify_socket(tmp_path: Path) -> Iterator[NotifySocket]:
    ns = NotifySocket(tmp_path / "notify.sock")
    yield ns
    ns.close()


@pytest.fixture
def mcap_js() -> Callable[..., dict[str, Any]]:
    """Run tools/mcap-js/read_mcap.mjs (npm @mcap/core); `npm install` first if node_modules is missing;
    skips with the reason only when node is absent."""
    node = shutil.which("node")
    if node is None:
        pytest.skip("node is not installed: the @mcap/core cross-check needs node 20")
    if not (MCAP_JS / "node_modules" / "@mcap" / "core").is_dir():
        npm = shutil.which("npm")
        if npm is None:
            pytest.skip("npm is not installed and tools/mcap-js/node_modules is missing")
        proc = subprocess.run([npm, "install", "--no-audit", "--no-fund"], cwd=MCAP_JS, capture_output=True,
                              text=True, timeout=300)
        assert proc.returncode == 0, f"npm install in tools/mcap-js failed: {proc.stderr[-500:]}"

    def run(path: str | Path, *extra: str) -> dict[str, Any]:
        proc = subprocess.run([node, str(MCAP_JS / "read_mcap.mjs"), str(path), *extra], capture_output=True,
                              text=True, timeout=60, cwd=MCAP_JS)
        assert proc.returncode == 0, f"read_mcap.mjs failed: {proc.stderr}"
        return json.loads(proc.stdout)

    return run


def read_cycles(path: Path) -> list[tuple[int, int]]:
    """(cycle, log_time_ns) of every /riskpilot/cycle message, read with the python mcap reader (no summary needed)."""
    from mcap.reader import make_reader

    out: list[tuple[int, int]] = []
    with path.open("rb") as fh:
        for _schema, _channel, message in make_reader(fh).iter_messages(topics=["/riskpilot/cycle"]):
            out.append((json.loads(message.data)["cycle"], message.log_time))
    return out


def read_indexed(path: Path) -> dict[str, int]:
    """Message count per topic through the summary/index (fails on an unfinished file)."""
    from mcap.reader import make_reader

    with path.open("rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None, f"{path}: no summary (file not finished)"
        counts = {ch.topic: summary.statistics.channel_message_counts.get(cid, 0)
                  for cid, ch in summary.channels.items()}
    return counts
