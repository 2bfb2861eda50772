"""sd_notify through a real NOTIFY_SOCKET: a real `riskpilot run` process against a real `riskpilot sim hil` process.

READY=1 only once the drivers are up (and never when they cannot be opened as configured; a CAN bus not
reachable yet is waited for, disarmed), WATCHDOG=1 at half of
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

import pytest
from _service_helpers import REPO, NotifySocket, Rig, arm_when_allowed, read_cycles, read_indexed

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
    """A CAN config that cannot work (python-can's gs_usb interface without pyusb installed): one error line naming
    the bus, exit 2, and READY=1 is never sent.  (A bus that cannot be *reached* is waited for: the test below.)"""
    import importlib.util

    if importlib.util.find_spec("usb") is not None:
        pytest.skip("pyusb is installed: gs_usb would look for an adapter instead of failing to load")
    ports = rig.RigPorts(rig.free_tcp_port(), rig.free_udp_port(), rig.free_udp_port())
    cfg = tmp_path / "vessel.toml"
    text = rig.with_ports((REPO / "deploy" / "vessel.toml").read_text(encoding="utf-8"), ports)
    assert 'interface = "remote"' in text
    cfg.write_text(text.replace('interface = "remote"', 'interface = "gs_usb"', 1), encoding="utf-8")
    env = dict(os.environ, NOTIFY_SOCKET=str(notify_socket.path), WATCHDOG_USEC=str(WATCHDOG_USEC))
    proc = subprocess.run([sys.executable, "-m", "riskpilot", "run", "--config", str(cfg), "--log-dir",
                           str(tmp_path / "logs")], capture_output=True, text=True, timeout=60, env=env)
    got = notify_socket.drain(0.2)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("riskpilot: error: cannot open CAN bus interface='gs_usb'") \
        and "Traceback" not in proc.stderr, lines
    assert not any(m.startswith("READY=1") for _, m in got), got


def test_a_can_server_not_up_at_start_is_waited_for_disarmed(tmp_path: Path, notify_socket: NotifySocket):
    """Boot order gone wrong: `riskpilot run` starts before the python-can-remote server.  It does not exit: READY=1,
    one stderr line saying why the thruster is down, STATUS says it too, arming is refused with the thruster_lost
    failsafe named; then the server and the simulated vessel start, the link comes up by itself (a second line) and
    the same ground station can arm.  SIGTERM: exit 0."""
    from pymavlink.dialects.v20 import common as mavlink2

    ports = rig.RigPorts.free()
    cfg = tmp_path / "vessel.toml"
    cfg.write_text(rig.with_ports((REPO / "deploy" / "vessel.toml").read_text(encoding="utf-8"), ports),
                   encoding="utf-8")
    hil_cfg = tmp_path / "hil.toml"
    hil_cfg.write_text(rig.hil_config_text(ports), encoding="utf-8")
    env = dict(os.environ, PYTHONUNBUFFERED="1", NOTIFY_SOCKET=str(notify_socket.path),
               WATCHDOG_USEC=str(WATCHDOG_USEC))
    svc = rig.start_service(cfg, tmp_path / "logs", env=env)     # returns after "riskpilot: ready ..." on stdout
    gcs = rig.ScriptedGcs(ports.gcs)
    server = hil = None
    try:
        assert gcs.peer.wait_vehicle(30.0) is not None
        since = gcs.peer.mark()
        refused = gcs.peer.arm(True)
        texts: list[str] = []
        end = time.monotonic() + 10.0
        while time.monotonic() < end and not any("thruster_lost" in t for t in texts):
            time.sleep(0.1)
            texts = [m.text.rstrip("\0") for m in gcs.peer.received("STATUSTEXT", since)]
        assert refused == mavlink2.MAV_RESULT_FAILED and any("thruster_lost" in t for t in texts), (refused, texts)
        got = notify_socket.drain(2.5)
        assert any(m.startswith("READY=1") for _, m in notify_socket.messages), notify_socket.messages
        status = [m for _, m in got if m.startswith("STATUS=") and "disarmed" in m]
        assert status and all(f"thruster bus down: cannot reach CAN bus interface='remote' "
                              f"channel='ws://127.0.0.1:{ports.can}/'" in m for m in status), status
        assert svc.poll() is None
        server = rig.start_can_server(ports.can)
        hil = rig.start_hil(hil_cfg)
        # the link reopens within ~1 s; the estimator needs the HIL's first fixes
        assert arm_when_allowed(gcs, 90.0) == mavlink2.MAV_RESULT_ACCEPTED
        assert gcs.peer.arm(False) == mavlink2.MAV_RESULT_ACCEPTED
    finally:
        gcs.close()
        rc, out, err = rig.stop_process(svc)
        if hil is not None:
            rig.stop_process(hil, timeout_s=10.0)
        if server is not None:
            rig.stop_process(server, timeout_s=5.0)
    assert rc == 0, err
    assert "Traceback" not in err, err
    lines = err.strip().splitlines()
    down = [ln for ln in lines if ln.startswith("riskpilot: thruster link down at start")]
    up = [ln for ln in lines if ln.startswith("riskpilot: thruster CAN bus up after ")]
    assert len(down) == 1 and f"cannot reach CAN bus interface='remote' channel='ws://127.0.0.1:{ports.can}/'" \
        f": ConnectionRefusedError" in down[0], lines
    assert len(up) == 1 and lines.index(up[0]) > lines.index(down[0]), lines
