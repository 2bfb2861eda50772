"""The driver tests' child processes: the python-can-remote server and a fake thruster (CAN or MAVLink), started
until ready and stopped through its stdin."""

from __future__ import annotations

import subprocess
import sys

from _drv_common import LIMITS, REPO, TIMEOUT_NS

from riskpilot import rig


def start_can_remote(port: int, channel: str = "hil") -> subprocess.Popen[bytes]:
    """`python -m can_remote` on 127.0.0.1:port (a virtual bus in its own process); waits until it listens."""
    return rig.start_can_server(port, timeout_s=10.0, channel=channel)


def start_fake_thruster(url: str, mavlink: bool = False) -> subprocess.Popen[str]:
    where = ["--mavlink", url, "--max-thrust-n", str(LIMITS.max_thrust_n)] if mavlink else [
        "--interface", "remote", "--channel", url]
    p = subprocess.Popen([sys.executable, "-m", "drivers.fake_thruster", *where, "--timeout-s", str(TIMEOUT_NS / 1e9)],
                         stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, cwd=REPO)
    assert p.stdout is not None
    line = p.stdout.readline().strip()
    assert line == "ready", f"fake thruster did not start: {line!r}"
    return p


def stop_process(p: subprocess.Popen[str]) -> str:
    if p.poll() is None:
        assert p.stdin is not None
        p.stdin.close()
        try:
            p.wait(5)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
    assert p.stdout is not None
    return p.stdout.read()
