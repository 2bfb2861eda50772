"""Helpers of the service tests (plain names, importable from the tests; the fixtures are in conftest.py):
the repository paths, the HIL rig handle, a NOTIFY_SOCKET stand-in, MCAP log readers, arming once allowed."""

from __future__ import annotations

import json
import socket
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

from riskpilot import rig

REPO = Path(__file__).resolve().parent.parent.parent
MCAP_JS = REPO / "tools" / "mcap-js"
VESSEL_EXAMPLE = REPO / "deploy" / "vessel.toml"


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


def arm_when_allowed(gcs: rig.ScriptedGcs, timeout_s: float) -> int | None:
    """Ask the service to arm every 0.5 s until it accepts (arming is refused until the failsafes clear: no nav yet,
    the thruster link down) or `timeout_s`; the last COMMAND_ACK result (None: no answer)."""
    from pymavlink.dialects.v20 import common as mavlink2

    end = time.monotonic() + timeout_s
    result = None
    while True:
        result = gcs.peer.arm(True)
        if result == mavlink2.MAV_RESULT_ACCEPTED or time.monotonic() >= end:
            return result
        time.sleep(0.5)
