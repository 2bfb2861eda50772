"""A real ground station: MAVProxy, headless on loopback, detects the vessel, uploads a mission and arms it.

MAVProxy is not in the `dev` extra: its declared dependencies pull opencv-python and vtk (about
650 MB). If `mavproxy.py` is missing, this test installs the slim way itself
(`pip install --no-deps MAVProxy`, pymavlink and pyserial are already project dependencies) and
skips with the reason when that is impossible (no network).
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from _drv_common import ORIGIN, free_udp_port
from _drv_loop import LoopStandIn, ModeDecisions

from autopilot.clock import MonotonicClock
from autopilot.messages import ArmCommand, GoalCommand, MissionCommand, SetModeCommand, Telemetry, VehicleMode
from drivers.mavlink_core import MavEndpoint, Signing, UdpTransport, passphrase_key
from drivers.mavlink_vehicle import MavlinkVehicleLink, VehicleOptions

WPS = f"""QGC WPL 110
0\t1\t0\t16\t0\t0\t0\t0\t{ORIGIN.lat_deg}\t{ORIGIN.lon_deg}\t0\t1
1\t0\t3\t16\t0\t1\t0\t0\t{ORIGIN.lat_deg + 1e-4}\t{ORIGIN.lon_deg}\t0\t1
2\t0\t3\t16\t0\t1\t0\t0\t{ORIGIN.lat_deg + 1e-4}\t{ORIGIN.lon_deg + 2e-4}\t0\t1
"""


def _mavproxy() -> str:
    exe = shutil.which("mavproxy.py") or str(Path(sys.executable).parent / "mavproxy.py")
    if Path(exe).exists():
        return exe
    try:
        subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "--quiet", "MAVProxy"],
                       check=True, timeout=180, capture_output=True)
    except (subprocess.SubprocessError, OSError) as exc:
        pytest.skip(f"MAVProxy is not installed and 'pip install --no-deps MAVProxy' failed ({exc})")
    if not Path(exe).exists():
        pytest.skip("MAVProxy installed but mavproxy.py is not next to the interpreter")
    return exe


class MavProxy:
    """mavproxy.py as a ground station on udpin:127.0.0.1:`port` with `modules`: `say` types a command, `out` holds
    its output lines, `close` ends it (stdin closed, killed after 10 s)."""

    def __init__(self, exe: str, port: int, modules: str, cwd: Path) -> None:
        self.proc = subprocess.Popen([exe, f"--master=udpin:127.0.0.1:{port}", "--no-state", "--dialect=common",
                                      "--source-system=255", f"--default-modules={modules}"],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True, cwd=cwd)
        assert self.proc.stdin is not None
        self.out = Lines(self.proc.stdout)

    def say(self, cmd: str) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(cmd + "\n")
        self.proc.stdin.flush()

    def close(self) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.close()
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


class Lines:
    """Collects a process's output lines on a thread; wait() for a regex."""

    def __init__(self, stream) -> None:
        self.lines: list[str] = []
        self._cond = threading.Condition()
        threading.Thread(target=self._pump, args=(stream,), name="mavproxy-stdout", daemon=True).start()

    def _pump(self, stream) -> None:
        for line in stream:
            with self._cond:
                self.lines.append(line.rstrip())
                self._cond.notify_all()

    def wait(self, pattern: str, timeout_s: float = 10.0) -> str | None:
        rx = re.compile(pattern)
        end = time.monotonic() + timeout_s
        with self._cond:
            while True:
                hit = next((ln for ln in self.lines if rx.search(ln)), None)
                if hit is not None or time.monotonic() > end:
                    return hit
                self._cond.wait(0.05)


def test_mavproxy_detects_the_vessel_uploads_a_mission_and_arms(tmp_path: Path) -> None:
    exe = _mavproxy()
    (tmp_path / "wps.txt").write_text(WPS)
    port = free_udp_port()
    clock = MonotonicClock()
    ep = MavEndpoint(UdpTransport("udpout", "127.0.0.1", port), clock, 1, 1, "veh")
    veh = MavlinkVehicleLink(ep, clock, VehicleOptions(ORIGIN, heartbeat_period_ns=300_000_000,
                                                       params={"CRUISE_SPD": 1.5}))
    got: list = []
    stop = threading.Event()

    def loop() -> None:  # a stand-in onboard loop: obeys arm commands, reports at 5 Hz
        armed = False
        while not stop.wait(0.2):
            for cmd in veh.poll():
                got.append(cmd)
                if isinstance(cmd, ArmCommand):
                    armed = cmd.arm
                veh.command_result(cmd, None)       # carried out: the link acknowledges it now
            veh.send_telemetry(Telemetry(clock.now_ns(), 0.0, 0.0, 0.0, mode=VehicleMode.HOLD, armed=armed))

    ep.start()
    threading.Thread(target=loop, name="test-loop", daemon=True).start()
    mp = MavProxy(exe, port, "wp,param,arm,cmdlong,misc,mode", tmp_path)
    out, say = mp.out, mp.say

    try:
        assert out.wait(r"Detected vehicle 1:1", 15.0), "\n".join(out.lines)
        assert out.wait(r"Mode HOLD", 5.0)
        say("wp load wps.txt")
        assert out.wait(r"Sent all 3 waypoints", 10.0), "\n".join(out.lines)
        assert out.wait(r"Got MISSION_ACK: TYPE_MISSION: ACCEPTED", 5.0)
        say("arm throttle")
        assert out.wait(r"COMPONENT_ARM_DISARM: ACCEPTED", 5.0), "\n".join(out.lines)
        assert out.wait(r"^ARMED", 5.0)  # MAVProxy saw SAFETY_ARMED in our heartbeat
        assert out.wait(r"Received 1 parameters", 10.0), "\n".join(out.lines)  # after its MAVFTP try times out
        say("param show CRUISE_SPD")
        assert out.wait(r"CRUISE_SPD\s+1\.5", 5.0), "\n".join(out.lines)
        say("rtl")                  # MAVProxy's RTL: whatever it sends must be the RTL mode request
        end = time.monotonic() + 5.0
        while time.monotonic() < end and not any(isinstance(c, SetModeCommand) for c in got):
            time.sleep(0.05)
    finally:
        mp.close()
        stop.set()
        veh.close()
    missions = [c for c in got if isinstance(c, MissionCommand)]
    assert len(missions) == 1 and len(missions[0].items) == 3
    xs = [(round(i.x_m, 2), round(i.y_m, 2)) for i in missions[0].items]
    assert xs == [(0.0, 0.0), (11.13, 0.0), (11.13, 16.45)]
    assert [c.arm for c in got if isinstance(c, ArmCommand)] == [True]
    assert [c.mode for c in got if isinstance(c, SetModeCommand)] == [VehicleMode.RTL], got
    assert veh.stats().rejected.get("unsupported_message", 0) == 0


def test_mavproxy_is_locked_out_until_it_signs_with_the_shared_passphrase(tmp_path: Path) -> None:
    exe = _mavproxy()
    port = free_udp_port()
    clock = MonotonicClock()
    ep = MavEndpoint(UdpTransport("udpout", "127.0.0.1", port), clock, 1, 1, "veh",
                     signing=Signing(passphrase_key("sekrit")))
    veh = MavlinkVehicleLink(ep, clock, VehicleOptions(ORIGIN, heartbeat_period_ns=300_000_000))
    ep.start()
    loop = None
    mp = MavProxy(exe, port, "arm,cmdlong,misc,mode", tmp_path)
    out, say = mp.out, mp.say

    try:
        assert out.wait(r"Detected vehicle 1:1", 15.0), "\n".join(out.lines)  # our signed heartbeats are readable
        say("arm throttle")
        assert out.wait(r"COMPONENT_ARM_DISARM", 2.0) is None  # unsigned: rejected, no ACK
        assert veh.stats().rejected.get("unsigned", 0) >= 1 and veh.poll() == []
        loop = LoopStandIn(veh)        # from here the commands are answered as the loop would
        say("module load signing")
        assert out.wait(r"Loaded module signing", 5.0)
        say("signing key sekrit")
        assert out.wait(r"Setup signing key", 5.0)
        say("arm throttle")
        assert out.wait(r"COMPONENT_ARM_DISARM: ACCEPTED", 5.0), "\n".join(out.lines)
    finally:
        mp.close()
        if loop is not None:
            loop.stop()
        veh.close()
    assert loop is not None and [c.arm for c in loop.take() if isinstance(c, ArmCommand)] == [True]
    assert veh.stats().rejected.get("bad_signature", 0) == 0


def test_mavproxy_guided_is_refused_outside_guided_and_taken_in_it(tmp_path: Path) -> None:
    """MAVProxy's `guided LAT LON ALT` as MISSION_ITEM_INT current = 2 (a guided-mode go-to): MISSION_ACK ERROR in
    HOLD, ACCEPTED after `mode GUIDED`, and the goal is where MAVProxy was told (it was counted mission_unexpected).
    MAVProxy 1.8.75 sends DO_REPOSITION instead unless `set guided_use_reposition 0` (its older default, and what
    other ground stations' guided go-to still sends)."""
    exe = _mavproxy()
    port = free_udp_port()
    clock = MonotonicClock()
    ep = MavEndpoint(UdpTransport("udpout", "127.0.0.1", port), clock, 1, 1, "veh")
    veh = MavlinkVehicleLink(ep, clock, VehicleOptions(ORIGIN, heartbeat_period_ns=300_000_000))
    ep.start()
    modes = ModeDecisions()
    loop = LoopStandIn(veh, modes)
    stop = threading.Event()

    def report() -> None:  # the mode, as the loop's telemetry would carry it
        while not stop.wait(0.2):
            veh.send_telemetry(Telemetry(clock.now_ns(), 0.0, 0.0, 0.0, mode=modes.mode, armed=True))

    threading.Thread(target=report, name="test-telemetry", daemon=True).start()
    mp = MavProxy(exe, port, "mode,misc", tmp_path)
    out, say = mp.out, mp.say

    lat, lon = ORIGIN.lat_deg + 1e-4, ORIGIN.lon_deg - 2e-4
    try:
        assert out.wait(r"Detected vehicle 1:1", 15.0), "\n".join(out.lines)
        assert out.wait(r"Mode HOLD", 5.0)
        say("set guided_use_reposition 0")
        say(f"guided {lat:.7f} {lon:.7f} 0")
        assert out.wait(r"Got MISSION_ACK: TYPE_MISSION: ERROR", 5.0), "\n".join(out.lines)
        assert out.wait(r"guided go-to refused: needs GUIDED mode", 2.0), "\n".join(out.lines)
        say("mode GUIDED")
        assert out.wait(r"Mode GUIDED", 5.0), "\n".join(out.lines)
        say(f"guided {lat:.7f} {lon:.7f} 0")
        assert out.wait(r"Got MISSION_ACK: TYPE_MISSION: ACCEPTED", 5.0), "\n".join(out.lines)
    finally:
        mp.close()
        stop.set()
        loop.stop()
        veh.close()
    cmds = loop.take()
    goals = [c for c in cmds if isinstance(c, GoalCommand)]
    assert [c.mode for c in cmds if isinstance(c, SetModeCommand)] == [VehicleMode.GUIDED]
    assert len(goals) == 2 and all(g.guided_only for g in goals)
    assert (goals[1].x_m, goals[1].y_m) == pytest.approx(ORIGIN.to_local(lat, lon), abs=0.02)
    assert veh.stats().rejected.get("mission_unexpected", 0) == 0
