"""The real-time rig on loopback: CAN server, `riskpilot sim hil`, `riskpilot run`, and a scripted ground station.

Used by `riskpilot demo --realtime` and by tests/service.  Every process is started by a
`start_*` function here and stopped by `stop_process`; the ground station (`ScriptedGcs`) lives in
the caller's process and owns one heartbeat thread (`gcs-heartbeat`), started in its constructor
and joined by `close()`.

Processes (all bound to 127.0.0.1, free ports picked per run):

* `python -m can_remote -i virtual -c hil -H 127.0.0.1 -p CAN` : the CAN bus both sides join;
* `python -m riskpilot sim hil --config hil.toml` : the simulated vessel (prints "hil: ready");
* `python -m riskpilot run --config vessel.toml --log-dir DIR` : the service (prints "riskpilot: ready").
"""

from __future__ import annotations

import contextlib
import math
import os
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from autopilot.clock import MonotonicClock
from autopilot.config import builtin_text
from autopilot.messages import VehicleMode
from planner.errors import RiskpilotError

PAPER_WAVES_TOML = """[sim.waves]                      # the paper's tank waves: 2.4 Hz, 2 cm, 0.27 m, beam sea from the west
kind = "regular"
freq_hz = 2.4
height_m = 0.02
wavelength_m = 0.27
direction_from_deg = 270.0
"""


def free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass(frozen=True)
class RigPorts:
    can: int
    nav: int
    gcs: int

    @classmethod
    def free(cls) -> RigPorts:
        return cls(free_tcp_port(), free_udp_port(), free_udp_port())


def wires_toml(ports: RigPorts) -> str:
    """[drivers] [mavlink] [can] for the loopback rig (the service's view; the HIL mirrors the URLs)."""
    return (f'[drivers]\nthruster = "can"\ngcs = "mavlink"\nstate_source = "mavlink"\n\n'
            f'[mavlink]\ngcs_url = "udpout:127.0.0.1:{ports.gcs}"\nnav_url = "udpin:127.0.0.1:{ports.nav}"\n\n'
            f'[can]\ninterface = "remote"\nchannel = "ws://127.0.0.1:{ports.can}/"\ncommand_timeout_s = 0.3\n')


def hil_config_text(ports: RigPorts, seed: int = 1, waves: bool = True, start: tuple[float, float, float] =
                    (0.0, 0.0, 0.0)) -> str:
    """A HIL config: the built-in vessel, the rig's wires, [sim] with the paper's waves (or none)."""
    x, y, hdg = start
    return (builtin_text("vessel.toml") + "\n" + wires_toml(ports) + f"\n[sim]\nseed = {seed}\n\n"
            + (PAPER_WAVES_TOML if waves else "")
            + "\n[sim.gnss]\nrate_hz = 5.0\nnoise_sd_m = 0.02\nlatency_s = 0.1\n"
            + "\n[sim.heading]\nrate_hz = 10.0\nnoise_sd_deg = 1.0\n"
            + "\n[sim.gyro]\nrate_hz = 50.0\nnoise_sd_deg_s = 0.1\n"
            + f"\n[sim.hil]\nprocess_noise = false\nstart_x_m = {x}\nstart_y_m = {y}\nstart_heading_deg = {hdg}\n")


def service_config_text(ports: RigPorts, scenario: str = "two-islands", risk_budget: float = 0.35,
                        loop_extra: str = "") -> str:
    """A service config: the built-in vessel, the rig's wires, [loop] [failsafe] [mission] (defaults elsewhere)."""
    return (builtin_text("vessel.toml") + "\n" + wires_toml(ports)
            + f"\n[loop]\nrate_hz = 20.0\n{loop_extra}\n[failsafe]\nrisk_budget = {risk_budget}\n"
            + f'\n[mission]\nscenario = "{scenario}"\n')


def with_ports(text: str, ports: RigPorts) -> str:
    """deploy/vessel.toml (or deploy/hil.toml) pointed at the rig's ports instead of 54701/14551/14550."""
    return (text.replace("ws://127.0.0.1:54701/", f"ws://127.0.0.1:{ports.can}/")
            .replace("udpin:127.0.0.1:14551", f"udpin:127.0.0.1:{ports.nav}")
            .replace("udpout:127.0.0.1:14550", f"udpout:127.0.0.1:{ports.gcs}"))


# --- processes -------------------------------------------------------------------------------------


def _env() -> dict[str, str]:
    return dict(os.environ, PYTHONUNBUFFERED="1")


def start_can_server(port: int, timeout_s: float = 15.0, channel: str = "hil") -> subprocess.Popen[bytes]:
    """python -m can_remote hosting virtual `channel` on 127.0.0.1:port; returns once it accepts."""
    proc = subprocess.Popen([sys.executable, "-m", "can_remote", "-i", "virtual", "-c", channel, "-H", "127.0.0.1",
                             "-p", str(port)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    end = time.monotonic() + timeout_s
    while True:
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.2):
                return proc
        except OSError:
            if proc.poll() is not None or time.monotonic() > end:
                proc.kill()
                proc.wait()
                raise RiskpilotError("python -m can_remote (the loopback CAN bus) did not start") from None
            time.sleep(0.05)


def _start_until(cmd: list[str], ready: str, what: str, env: dict[str, str] | None, timeout_s: float,
                 stderr: Any = subprocess.PIPE) -> subprocess.Popen[str]:
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=stderr, text=True, env=env or _env())
    assert p.stdout is not None
    result: list[str] = []

    def read() -> None:
        assert p.stdout is not None
        result.append(p.stdout.readline())

    t = threading.Thread(target=read, name=f"wait-{what}", daemon=True)
    t.start()
    t.join(timeout_s)
    line = result[0] if result else ""
    if not line.startswith(ready):
        p.kill()
        out, err = p.communicate(timeout=10)
        raise RiskpilotError(f"{what} did not start: {(line + (out or '') + (err or '')).strip()[-800:]}")
    return p


def start_hil(config: Path, timeout_s: float = 60.0) -> subprocess.Popen[str]:
    """`python -m riskpilot sim hil --config FILE`; returns after its 'hil: ready' line."""
    return _start_until([sys.executable, "-m", "riskpilot", "sim", "hil", "--config", str(config)], "hil: ready",
                        "riskpilot sim hil", None, timeout_s)


def start_service(config: Path, log_dir: Path, *extra: str, env: dict[str, str] | None = None,
                  timeout_s: float = 90.0, stderr: Any = subprocess.PIPE) -> subprocess.Popen[str]:
    """`python -m riskpilot run --config FILE --log-dir DIR`; returns after its 'riskpilot: ready' line."""
    return _start_until([sys.executable, "-m", "riskpilot", "run", "--config", str(config), "--log-dir", str(log_dir),
                         *extra], "riskpilot: ready", "riskpilot run", env, timeout_s, stderr)


def stop_process(p: subprocess.Popen[Any], sig: int = 15, timeout_s: float = 20.0) -> tuple[int, str, str]:
    """Send `sig` and wait; (returncode, stdout, stderr).  Kills it if it does not exit in time (-999)."""
    if p.poll() is None:
        p.send_signal(sig)
    try:
        out, err = p.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        p.kill()
        out, err = p.communicate()
        return -999, out or "", err or ""
    return p.returncode, out or "", err or ""


# --- the ground station --------------------------------------------------------------------------


@dataclass
class Flight:
    """What the ground station saw of one goal."""

    reached: bool = False
    armed: bool = False
    auto: bool = False
    elapsed_s: float = 0.0
    x_m: float = math.nan
    y_m: float = math.nan
    distance_m: float = math.nan
    mission_ack: int | None = None
    recoveries: int = 0                 # times it re-armed / resumed AUTO after a failsafe
    p_hit: float = math.nan
    plan: str = ""
    items_reached: list[int] = field(default_factory=list)   # MISSION_ITEM_REACHED seqs, in order
    modes: list[str] = field(default_factory=list)
    texts: list[str] = field(default_factory=list)


class ScriptedGcs:
    """A pymavlink ground station on udpin:127.0.0.1:PORT (drivers.mavlink_gcs.MavlinkPeer) with 1 Hz heartbeats."""

    def __init__(self, port: int) -> None:
        from drivers.mavlink_link import open_gcs_peer

        self.clock = MonotonicClock()
        self.peer = open_gcs_peer(f"udpin:127.0.0.1:{port}", self.clock)
        self._stop = threading.Event()
        self._hb = threading.Thread(target=self._beat, name="gcs-heartbeat", daemon=True)
        self._hb.start()

    def _beat(self) -> None:
        while not self._stop.wait(0.5):
            with contextlib.suppress(Exception):  # a send error is retried next beat
                self.peer.heartbeat()

    def close(self) -> None:
        self._stop.set()
        self._hb.join(2.0)
        self.peer.ep.close()

    def _vehicle_state(self) -> tuple[int, bool] | None:
        from pymavlink.dialects.v20 import common as mavlink2

        hb = self.peer.wait("HEARTBEAT", 1.5, pred=lambda m: m.type == mavlink2.MAV_TYPE_SURFACE_BOAT)
        if hb is None:
            return None
        return int(hb.custom_mode), bool(hb.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED)

    def fly_to(self, x_m: float, y_m: float, radius_m: float, timeout_s: float = 120.0,
               log: Any = None, via: Sequence[tuple[float, float]] = ()) -> Flight:
        """Upload the goal as a mission (LOCAL_NED; after the waypoints `via`, if any), arm, AUTO; wait for HOLD
        at the goal, resuming after a failsafe away from it (`_watch`), for at most `timeout_s` in all.  `log`
        gets one line per step."""
        from pymavlink.dialects.v20 import common as mavlink2

        f = Flight()
        t0 = time.monotonic()
        say = log or (lambda s: None)
        if self.peer.wait_vehicle(30.0) is None:
            raise RiskpilotError("ground station: no heartbeat from the vehicle within 30 s")
        f.mission_ack = self.peer.upload_mission([*via, (x_m, y_m)], frame=mavlink2.MAV_FRAME_LOCAL_NED,
                                                 acceptance_radius_m=radius_m, timeout_s=10.0)
        path = "".join(f"({a:g}, {b:g}) m, " for a, b in via)
        say(f"mission uploaded (ack {f.mission_ack}): {'waypoints ' + path if via else ''}goal ({x_m:g}, {y_m:g}) m, "
            f"radius {radius_m:g} m")
        end = t0 + timeout_s
        self._arm(f, end)
        say(f"armed after {time.monotonic() - t0:.1f} s")
        self._engage_auto(f, end)
        say(f"AUTO after {time.monotonic() - t0:.1f} s")
        since = self.peer.mark()
        self._watch(f, x_m, y_m, radius_m, end, since, say)
        if f.reached:       # the last MISSION_ITEM_REACHED may still be on its way (a loaded machine)
            n = len(via) + 1
            self.peer.wait("MISSION_ITEM_REACHED", 2.0, pred=lambda m: m.seq == n - 1, since=since)
        self._collect(f, since)
        f.elapsed_s = time.monotonic() - t0
        say(f"{'goal reached' if f.reached else 'goal NOT reached'} after {f.elapsed_s:.1f} s at "
            f"({f.x_m:.2f}, {f.y_m:.2f}) m, {f.distance_m:.3f} m from the goal")
        return f

    def _arm(self, f: Flight, end: float) -> None:
        """Request arming until the vehicle reports armed (f.armed) or `end`."""
        while time.monotonic() < end and not f.armed:       # arming is refused until the failsafes clear
            self.peer.arm(True)
            st = self._vehicle_state()
            f.armed = bool(st and st[1])
            if not f.armed:
                time.sleep(0.5)

    def _engage_auto(self, f: Flight, end: float) -> None:
        """Request AUTO until the vehicle reports it (f.auto) or `end`."""
        while time.monotonic() < end and not f.auto:
            self.peer.set_mode(VehicleMode.AUTO)
            st = self._vehicle_state()
            f.auto = bool(st and st[0] == VehicleMode.AUTO)

    def _watch(self, f: Flight, x_m: float, y_m: float, radius_m: float, end: float, since: int,
               say: Callable[[str], Any]) -> None:
        """Until `end`: record mode changes (f.modes) and the last position since `since` (f.x_m, f.y_m,
        f.distance_m); f.reached and return at HOLD within radius + 0.1 m of the goal.  A failsafe (not AUTO,
        or disarmed) more than radius + 0.3 m from the goal is resumed (`_resume`), at most every 3 s."""
        last_mode = int(VehicleMode.AUTO)
        next_retry = 0.0
        while time.monotonic() < end:
            st = self._vehicle_state()
            if st is None:
                continue
            if st[0] != last_mode:
                f.modes.append(_mode_name(st[0]))
                last_mode = st[0]
            pos = self.peer.received("LOCAL_POSITION_NED", since)
            if pos:
                f.x_m, f.y_m = float(pos[-1].x), float(pos[-1].y)
                f.distance_m = math.hypot(f.x_m - x_m, f.y_m - y_m)
            if st[0] == VehicleMode.HOLD and f.distance_m <= radius_m + 0.1:
                f.reached = True
                break
            if (st[0] != VehicleMode.AUTO or not st[1]) and not f.distance_m <= radius_m + 0.3 \
                    and time.monotonic() >= next_retry:
                self._resume(f, st, say)
                next_retry = time.monotonic() + 3.0

    def _resume(self, f: Flight, st: tuple[int, bool], say: Callable[[str], Any]) -> None:
        """A failsafe took over (HOLD, or disarmed): an operator re-arms and resumes AUTO once it clears."""
        f.recoveries += 1
        say(f"{_mode_name(st[0])}{'' if st[1] else ' disarmed'} away from the goal: re-arming and resuming AUTO")
        if not st[1]:
            self.peer.arm(True)
        self.peer.set_mode(VehicleMode.AUTO)

    def _collect(self, f: Flight, since: int) -> None:
        """The last finite P_HIT (f.p_hit), the status texts (f.texts) and the last plan (f.plan) since `since`."""
        for m in self.peer.received("NAMED_VALUE_FLOAT", since):
            if m.name.rstrip("\0") == "P_HIT" and math.isfinite(m.value):
                f.p_hit = float(m.value)
        f.texts = [m.text.rstrip("\0") for m in self.peer.received("STATUSTEXT", since)]
        f.items_reached = [int(m.seq) for m in self.peer.received("MISSION_ITEM_REACHED", since)]
        plans = [t for t in f.texts if t.startswith("PLAN ")]
        f.plan = plans[-1][5:] if plans else ""


def _mode_name(mode: int) -> str:
    """A custom_mode as its VehicleMode name, or the number when it is not one."""
    return VehicleMode(mode).name if mode in VehicleMode._value2member_map_ else str(mode)
