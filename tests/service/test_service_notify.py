"""sd_notify through a real NOTIFY_SOCKET: a real `riskpilot run` process against a real `riskpilot sim hil` process.

READY=1 only once the drivers are up (and never when they cannot be opened), WATCHDOG=1 at half of
WATCHDOG_USEC while the loop runs, STATUS= text, STOPPING=1 on SIGTERM, exit status 0 and a
finished MCAP file (summary and index) that both the python reader and its cycle counter accept.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from _service_helpers import REPO, NotifySocket, Rig, read_cycles, read_indexed

from riskpilot import rig

WATCHDOG_USEC = 1_000_000           # as WatchdogSec=1s: a ping every 0.5 s


def test_ready_watchdog_stopping_and_a_finished_log(hil_rig: Rig, notify_socket: NotifySocket):
    env = dict(os.environ, PYTHONUNBUFFERED="1", NOTIFY_SOCKET=str(notify_socket.path),
               WATCHDOG_USEC=str(WATCHDOG_USEC))
    t_start = time.monotonic()
    svc = hil_rig.service(env=env)          # returns after "riskpilot: ready ..." on stdout
    t_ready_line = time.monotonic()
    got = notify_socket.drain(3.0)
    ready = [(t, m) for t, m in got if m.startswith("READY=1")]
    assert len(ready) == 1, got
    assert "STATUS=ready gcs=mavlink:udpout:127.0.0.1:" in ready[0][1] and "thruster=can:remote:ws://" in ready[0][1]
    assert ready[0][0] <= t_ready_line + 0.5          # sent with (just before) the ready line: drivers were open
    pings = [t for t, m in got if m == "WATCHDOG=1" and t > ready[0][0]]
    assert 4 <= len(pings) <= 8, got                # every ~0.5 s over 3 s
    gaps = [b - a for a, b in zip(pings, pings[1:])]
    assert max(gaps) < 0.9, gaps
    assert any(m.startswith("STATUS=HOLD disarmed") for _, m in got), got
    assert not any(m.startswith("STOPPING=1") for _, m in got)

    rc, out, err = rig.stop_process(svc, signal.SIGTERM)
    after = notify_socket.drain(0.3)
    assert rc == 0, err
    assert "Traceback" not in err
    stopping = [m for _, m in after if m.startswith("STOPPING=1")]
    assert len(stopping) == 1 and "SIGTERM" in stopping[0], after
    assert not any(m == "WATCHDOG=1" for _, m in after[[m for _, m in after].index(stopping[0]) + 1:])
    assert "riskpilot: stopped (SIGTERM)" in out

    logs = hil_rig.logs()
    assert len(logs) == 1
    counts = read_indexed(logs[0])                  # a summary and an index: the file was finished
    cycles = [c for c, _ in read_cycles(logs[0])]
    assert counts["/riskpilot/cycle"] == len(cycles) >= 50
    assert cycles == list(range(1, len(cycles) + 1))  # every cycle, no gap
    print(f"notify: READY {ready[0][0] - t_start:.1f} s after start, {len(pings)} pings in 3 s, "
          f"{len(cycles)} cycles logged")


def test_no_ready_when_a_driver_cannot_be_opened(tmp_path: Path, notify_socket: NotifySocket):
    """Nothing listens on the CAN server port: one error line, exit 2, and READY=1 is never sent."""
    ports = rig.RigPorts(rig.free_tcp_port(), rig.free_udp_port(), rig.free_udp_port())
    cfg = tmp_path / "vessel.toml"
    cfg.write_text(rig.with_ports((REPO / "deploy" / "vessel.toml").read_text(encoding="utf-8"), ports),
                   encoding="utf-8")
    env = dict(os.environ, NOTIFY_SOCKET=str(notify_socket.path), WATCHDOG_USEC=str(WATCHDOG_USEC))
    proc = subprocess.run([sys.executable, "-m", "riskpilot", "run", "--config", str(cfg), "--log-dir",
                           str(tmp_path / "logs")], capture_output=True, text=True, timeout=60, env=env)
    got = notify_socket.drain(0.2)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("riskpilot: error:") and "Traceback" not in proc.stderr, lines
    assert "ws://127.0.0.1:" in lines[0]
    assert not any(m.startswith("READY=1") for _, m in got), got
