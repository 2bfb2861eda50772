"""Fixtures of the service tests: a loopback CAN bus process, a real HIL process, a NOTIFY_SOCKET, log readers."""

from __future__ import annotations

import json
import shutil
import subprocess
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from _service_helpers import MCAP_JS, VESSEL_EXAMPLE, NotifySocket, Rig

from riskpilot import rig


@pytest.fixture(scope="session")
def can_port() -> Iterator[int]:
    """One python-can-remote server process (virtual channel 'hil', 127.0.0.1 only) for the session."""
    port = rig.free_tcp_port()
    proc = rig.start_can_server(port)
    yield port
    rig.stop_process(proc, timeout_s=5.0)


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
