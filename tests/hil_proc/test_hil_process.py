"""The simulator as its own process on loopback: real CAN frames (python-can-remote) and real MAVLink datagrams.

A test client plays the onboard service with the drivers' autopilot side (CanThrusterLink on the
`remote` bus, MavlinkStateSource on a udpin navigation port, MavlinkThrusterLink for the MAVLink
thruster) against `python -m riskpilot sim hil --config FILE` in a child process.
"""

from __future__ import annotations

import math
import signal
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import can
import pytest
from _hil_helpers import free_udp_port, hil_config_text, start_hil, stop, summary, wait_until

from autopilot.clock import MonotonicClock
from autopilot.config import load_vessel, read_toml
from autopilot.messages import GnssFix, HeadingMeasurement, ThrusterFault, ThrusterLimits, YawRateMeasurement
from drivers.can_thruster import CanThrusterLink
from drivers.config import drivers_config_from_dict
from drivers.factory import open_ports
from drivers.limits import limits_from_vessel
from drivers.mavlink_core import MavEndpoint, UdpTransport
from drivers.mavlink_nav import GeoOrigin
from drivers.mavlink_thruster import MavlinkThrusterLink
from drivers.mavlink_vehicle import MavlinkStateSource

LIMITS = ThrusterLimits(max_thrust_n=8.0, azimuth_limit_rad=math.pi, reverse_thrust=True)
CYCLE_S = 0.02  # the client's "control loop": 50 Hz


class Client:
    """The autopilot side: navigation in on a udpin port, thruster link out."""

    def __init__(self, nav_port: int) -> None:
        self.clock = MonotonicClock()
        self.ep = MavEndpoint(UdpTransport("udpin", "127.0.0.1", nav_port), self.clock, 1, 1, "nav")
        self.src: Any = MavlinkStateSource(self.ep, self.clock, GeoOrigin(0.0, 0.0), own_endpoint=True)
        self.ep.start()
        self.link: Any = None

    @classmethod
    def from_ports(cls, src: Any, link: Any, clock: MonotonicClock) -> Client:
        c = cls.__new__(cls)
        c.clock, c.src, c.link = clock, src, link
        return c

    def drive(self, thrust_n: float, azimuth_rad: float, seconds: float) -> None:
        assert self.link is not None
        t_next = time.monotonic()
        end = t_next + seconds
        while time.monotonic() < end:
            self.link.command(thrust_n, azimuth_rad, True)
            t_next += CYCLE_S
            time.sleep(max(0.0, t_next - time.monotonic()))

    def close(self) -> None:
        if self.link is not None:
            self.link.close()
        self.src.close()


@pytest.fixture
def nav_port() -> int:
    return free_udp_port()


@pytest.fixture
def client(nav_port: int) -> Iterator[Client]:
    c = Client(nav_port)
    yield c
    c.close()


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "hil.toml"
    p.write_text(text, encoding="utf-8")
    return p


def test_hil_process_over_can_and_mavlink(tmp_path: Path, can_server_port: int) -> None:
    """The service's own ports, opened by drivers.factory.open_ports from the same config file the HIL reads
    (CanThrusterLink on the remote bus, MavlinkStateSource on mavlink.nav_url): thrust forward -> the reported
    position advances and the status comes back; silence -> zero thrust; SIGTERM -> clean exit."""
    cfg = write(tmp_path, hil_config_text(can_server_port, free_udp_port(), gcs_port=free_udp_port()))
    dcfg = drivers_config_from_dict(read_toml(cfg), str(cfg))
    clock = MonotonicClock()
    ports = open_ports(dcfg, limits_from_vessel(load_vessel(cfg).thruster), clock)
    hil = start_hil(cfg)
    try:
        assert ports.state is not None and ports.thruster is not None
        client = Client.from_ports(ports.state, ports.thruster, clock)
        first = wait_until(client.src.latest, 5.0)
        assert first is not None, "no ODOMETRY from the HIL process"
        assert abs(first.x_m) < 0.05 and abs(first.u_mps) < 0.05
        client.drive(4.0, 0.0, 3.0)
        st = client.link.status()
        nav = client.src.latest()
        assert st is not None and nav is not None
        # 4 N for 3 s: steady speed 0.36 m/s (x_u u + x_uu u^2 = 4), about 0.8 m covered
        assert nav.x_m - first.x_m > 0.4, nav
        assert 0.2 < nav.u_mps < 0.45, nav
        assert abs(st.thrust_n - 4.0) < 0.05 and st.enabled and st.fault == ThrusterFault.OK, st
        assert st.rpm > 1000 and abs(st.azimuth_rad) < 1e-3 and 15.0 < st.temperature_c < 60.0, st
        assert clock.now_ns() - st.t_ns < 0.2e9  # fresh (status at 50 Hz)
        assert clock.now_ns() - nav.t_ns < 0.2e9
        sensors = client.src.sensors()
        assert any(isinstance(s, GnssFix) for s in sensors)
        assert any(isinstance(s, HeadingMeasurement) for s in sensors)
        assert any(isinstance(s, YawRateMeasurement) for s in sensors)
        # the client stops sending: after can.command_timeout_s (0.3 s) the thruster stops on its own
        time.sleep(1.0)
        st = client.link.status()
        assert st is not None
        assert st.fault == ThrusterFault.CMD_TIMEOUT and not st.enabled, st
        assert abs(st.thrust_n) < 0.05, st
        later = client.src.latest()
        assert later is not None and later.u_mps < nav.u_mps  # coasting down
    finally:
        rc, out, err = stop(hil, signal.SIGTERM)
        ports.close()
    assert rc == 0, (out, err)
    s = summary(out)
    assert s, out
    assert int(s["cmd_timeouts"]) == 1 and int(s["cmd_rx"]) >= 100, s
    assert int(s["odometry"]) > 100 and int(s["status"]) > 100, s
    assert s["cmd_rejected"] == "{}", s


def test_sigint_and_duration_end_it_cleanly(tmp_path: Path, can_server_port: int, nav_port: int,
                                            client: Client) -> None:
    cfg = write(tmp_path, hil_config_text(can_server_port, nav_port))
    hil = start_hil(cfg)
    assert wait_until(client.src.latest, 5.0) is not None
    rc, out, err = stop(hil, signal.SIGINT)
    assert rc == 0, (out, err)
    assert "hil: stopped" in out and not err.strip(), err
    t0 = time.monotonic()
    hil = start_hil(cfg, "--duration", "1.0")
    rc, out, err = stop(hil, 0, timeout_s=10.0)   # signal 0: just wait for it
    assert rc == 0, (out, err)
    assert 0.9 <= float(summary(out)["elapsed_s"]) < 1.5
    assert time.monotonic() - t0 < 10.0


def test_thruster_fault_window_is_reported_over_can(tmp_path: Path, can_server_port: int, nav_port: int,
                                                    client: Client) -> None:
    """A [sim.hil.faults] window: the thruster reports STALL and gives no thrust; the vessel stays put."""
    cfg = write(tmp_path, hil_config_text(can_server_port, nav_port, faults=(
        'thruster_fault_start_s = 0.0\nthruster_fault_end_s = 1000.0\nthruster_fault_code = "stall"')))
    hil = start_hil(cfg)
    try:
        client.link = CanThrusterLink(can.Bus(interface="remote", channel=f"ws://127.0.0.1:{can_server_port}/"),
                                      client.clock, LIMITS)
        assert wait_until(client.src.latest, 5.0) is not None
        client.drive(6.0, 0.0, 1.5)
        st = client.link.status()
        nav = client.src.latest()
        assert st is not None and nav is not None
        assert st.fault == ThrusterFault.STALL and st.thrust_n == 0.0 and not st.enabled, st
        assert abs(nav.x_m) < 0.02 and abs(nav.u_mps) < 0.02, nav
    finally:
        rc, out, err = stop(hil)
    assert rc == 0, (out, err)


def test_hil_process_with_the_mavlink_thruster(tmp_path: Path, nav_port: int, client: Client) -> None:
    """drivers.thruster = 'mavlink': SET_ACTUATOR_CONTROL_TARGET in, ACTUATOR_OUTPUT_STATUS back."""
    thr_port = free_udp_port()
    cfg = write(tmp_path, hil_config_text(1, nav_port, thruster="mavlink", thruster_port=thr_port))
    hil = start_hil(cfg)
    try:
        ep = MavEndpoint(UdpTransport("udpout", "127.0.0.1", thr_port), client.clock, 1, 1, "ap-thr")
        client.link = MavlinkThrusterLink(ep, client.clock, LIMITS, 1, 25)
        ep.start()
        first = wait_until(client.src.latest, 5.0)
        assert first is not None
        client.drive(4.0, 0.0, 2.0)
        st = client.link.status()
        nav = client.src.latest()
        assert st is not None and nav is not None
        assert abs(st.thrust_n - 4.0) < 0.05 and st.enabled and st.fault == ThrusterFault.OK, st
        assert nav.x_m - first.x_m > 0.2, nav
        time.sleep(0.8)
        st = client.link.status()
        assert st is not None and st.fault == ThrusterFault.CMD_TIMEOUT and abs(st.thrust_n) < 0.05, st
    finally:
        rc, out, err = stop(hil)
    assert rc == 0, (out, err)
    assert int(summary(out)["cmd_timeouts"]) == 1


@pytest.mark.parametrize("edit, needle", [
    (("[sim.hil]\n", "[sim.hil]\nbogus_key = 1\n"), "sim.hil.bogus_key"),
    (("tick_hz = 100.0", "tick_hz = 5.0"), "sim.hil.tick_hz"),
    (('sensor_dropout_sensors = "gnss"', 'sensor_dropout_sensors = "gnss,sonar"'), "sensor_dropout_sensors"),
    (("thruster_fault_end_s = 0.0", "thruster_fault_start_s2 = 0.0"), "thruster_fault_start_s2"),
    (("height_m = 0.02", "height_m = -1"), "sim.waves.height_m"),
    (('nav_url = "udpin:127.0.0.1:14551"', 'nav_url = "serial:/dev/ttyUSB0:57600"'), "mavlink.nav_url"),
])
def test_bad_config_is_one_line_and_exit_2(tmp_path: Path, edit: tuple[str, str], needle: str,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    """In process (the CLI's main), so six cases cost no interpreter start-ups; the subprocess case is below."""
    from _hil_helpers import example_text

    from riskpilot.cli import main

    text = example_text()
    assert edit[0] in text
    cfg = write(tmp_path, text.replace(edit[0], edit[1], 1))
    rc = main(["sim", "hil", "--config", str(cfg)])
    err = capsys.readouterr().err
    assert rc == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and str(cfg) in lines[0], err


def test_missing_config_file_is_exit_2(tmp_path: Path) -> None:
    import subprocess
    import sys

    from _hil_helpers import REPO

    p = subprocess.run([sys.executable, "-m", "riskpilot", "sim", "hil", "--config", str(tmp_path / "nope.toml")],
                       capture_output=True, text=True, cwd=REPO, timeout=30)
    assert p.returncode == 2 and "no such file" in p.stderr and len(p.stderr.strip().splitlines()) == 1


def _count_odometry(client: Client, seconds: float) -> tuple[int, list[int]]:
    """ODOMETRY messages seen by the state source over `seconds` (distinct sender stamps), and the stamps."""
    stamps: list[int] = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        nav = client.src.latest()
        if nav is not None and (not stamps or nav.source_time_us != stamps[-1]):
            stamps.append(nav.source_time_us)
        time.sleep(0.002)
    return len(stamps), stamps


@pytest.mark.slow
def test_real_time_pacing_and_message_loss_over_the_wire(tmp_path: Path, can_server_port: int, nav_port: int,
                                                        client: Client) -> None:
    """20 s in real time: ODOMETRY at 50 Hz with sender stamps 20 ms apart, sim time = wall time; then a
    second run with state_loss_pct = 50 delivers half of them."""
    cfg = write(tmp_path, hil_config_text(can_server_port, nav_port))
    hil = start_hil(cfg, "--duration", "22")
    assert wait_until(client.src.latest, 5.0) is not None
    n, stamps = _count_odometry(client, 20.0)
    rc, out, err = stop(hil, 0, timeout_s=15.0)
    assert rc == 0, (out, err)
    s = summary(out)
    assert abs(float(s["sim_s"]) - float(s["elapsed_s"])) < 0.05, s
    steps = [b - a for a, b in zip(stamps, stamps[1:])]
    assert sorted(steps)[len(steps) // 2] == 20_000, steps[:20]   # the median stamp step is exactly 20 ms
    assert 0.9 * 1000 <= n <= 1000 * 1.02, n   # (polling may merge a few under load)
    cfg = write(tmp_path, hil_config_text(can_server_port, nav_port, faults="state_loss_pct = 50.0"))
    hil = start_hil(cfg, "--duration", "12")
    assert wait_until(client.src.latest, 5.0) is not None
    n_lossy, _ = _count_odometry(client, 10.0)
    rc, out, err = stop(hil, 0, timeout_s=15.0)
    assert rc == 0, (out, err)
    assert 200 <= n_lossy <= 300, n_lossy     # 500 sent in 10 s, half lost: 250 (binomial sd 11)
    assert int(summary(out)["lost"]) > 0


def test_truth_log_and_seed_override(tmp_path: Path, nav_port: int, client: Client) -> None:
    """--truth-log writes the true state as CSV at sim.hil.truth_log_hz; --seed is echoed in the ready line.
    (drivers.thruster = 'none': no thruster device, the plant idles.)"""
    import csv

    cfg = write(tmp_path, hil_config_text(1, nav_port, thruster="none"))
    log = tmp_path / "truth.csv"
    hil = start_hil(cfg, "--duration", "1.0", "--seed", "42", "--truth-log", str(log))
    assert hil.args_ready_line.strip().endswith("seed=42")  # type: ignore[attr-defined]
    rc, out, err = stop(hil, 0, timeout_s=10.0)
    assert rc == 0, (out, err)
    rows = list(csv.DictReader(log.open(encoding="utf-8")))
    assert 9 <= len(rows) <= 11 and int(summary(out)["truth_rows"]) == len(rows)
    t = [float(r["t_s"]) for r in rows]
    assert t == sorted(t) and t[0] < 0.05 and all(0.05 < b - a < 0.15 for a, b in zip(t, t[1:]))
    assert {"x_m", "psi_rad", "thrust_n", "fault", "cmd_enable"} <= set(rows[0])
    assert all(r["cmd_enable"] == "0" for r in rows)


def test_signed_navigation_link(tmp_path: Path, can_server_port: int) -> None:
    """With [mavlink] signing_key_file set, the HIL signs its navigation messages with the same key, so the
    service's state source (which rejects every unsigned packet) accepts them; a wrong key is rejected."""
    import os

    key = tmp_path / "mavlink.key"
    key.write_bytes(bytes(range(32)))
    os.chmod(key, 0o600)
    text = hil_config_text(can_server_port, free_udp_port(), gcs_port=free_udp_port())
    text = text.replace("[mavlink]\n", f'[mavlink]\nsigning_key_file = "{key}"\n', 1)
    cfg = write(tmp_path, text)
    clock = MonotonicClock()
    dcfg = drivers_config_from_dict(read_toml(cfg), str(cfg))
    ports = open_ports(dcfg, limits_from_vessel(load_vessel(cfg).thruster), clock)
    hil = start_hil(cfg)
    try:
        assert ports.state is not None
        assert wait_until(ports.state.latest, 5.0) is not None
        assert not ports.state.stats().rejected
    finally:
        rc, out, err = stop(hil)
    assert rc == 0, (out, err)
    # the same service with another key: everything from the HIL is rejected as a bad signature
    ports.close()
    other = tmp_path / "other.key"
    other.write_bytes(bytes(range(1, 33)))
    os.chmod(other, 0o600)
    cfg2 = tmp_path / "service-other-key.toml"
    cfg2.write_text(text.replace(str(key), str(other)), encoding="utf-8")
    ports = open_ports(drivers_config_from_dict(read_toml(cfg2), str(cfg2)),
                       limits_from_vessel(load_vessel(cfg2).thruster), clock)
    hil = start_hil(cfg)
    try:
        assert ports.state is not None
        time.sleep(1.0)
        assert ports.state.latest() is None
        rejected = ports.state.ep.stats().rejected   # counted on the navigation endpoint (mavlink.nav_url)
        assert rejected.get("bad_signature", 0) > 10, rejected
    finally:
        stop(hil)
        ports.close()


def test_faults_switched_at_run_time_over_the_control_channel(tmp_path: Path, can_server_port: int,
                                                              nav_port: int, client: Client) -> None:
    """--control-stdin: 'fault ...' overrides the schedule mid-run, 'clear' returns to it, 'status' prints a
    JSON line, a bad command is one error line and the run goes on, end of input stops it (exit 0)."""
    import json

    cfg = write(tmp_path, hil_config_text(can_server_port, nav_port))
    hil = start_hil(cfg, "--control-stdin")
    assert hil.stdin is not None and hil.stdout is not None

    def send(line: str) -> None:
        assert hil.stdin is not None
        hil.stdin.write(line + "\n")
        hil.stdin.flush()

    try:
        client.link = CanThrusterLink(can.Bus(interface="remote", channel=f"ws://127.0.0.1:{can_server_port}/"),
                                      client.clock, LIMITS)
        assert wait_until(client.src.latest, 5.0) is not None
        client.drive(4.0, 0.0, 1.0)
        st = client.link.status()
        assert st is not None and st.fault == ThrusterFault.OK and abs(st.thrust_n - 4.0) < 0.05, st
        send("fault thruster_failed=1 thruster_fault_code=stall")
        send("bogus command")
        client.drive(4.0, 0.0, 1.0)
        st = client.link.status()
        assert st is not None and st.fault == ThrusterFault.STALL and abs(st.thrust_n) < 0.05, st
        send("status")
        line = hil.stdout.readline()
        assert line.startswith("hil: status "), line
        doc = json.loads(line[len("hil: status "):])
        assert doc["fault"] == "STALL" and doc["faults"]["thruster_failed"] is True
        send("clear")
        client.drive(4.0, 0.0, 1.0)
        st = client.link.status()
        assert st is not None and st.fault == ThrusterFault.OK and abs(st.thrust_n - 4.0) < 0.05, st
        hil.stdin.close()   # end of input: stop
        rc = hil.wait(10)
        out, err = hil.stdout.read(), (hil.stderr.read() if hil.stderr else "")
    finally:
        if hil.poll() is None:
            stop(hil)
    assert rc == 0 and "hil: stopped" in out, (out, err)
    assert err.strip().splitlines() == ["hil: error: unknown control command 'bogus' (expected fault, clear, "
                                        "status, stop)"], err


def test_can_server_killed_and_restarted_under_a_running_hil(tmp_path: Path, nav_port: int, client: Client) -> None:
    """SIGKILL the python-can-remote server under a running `riskpilot sim hil`, start it again on the same
    port: the HIL's CanThrusterDevice and the client's CanThrusterLink (both opened from the config) reopen the
    bus by themselves; commands reach the simulated thruster again and its status comes back."""
    from _hil_helpers import free_tcp_port, start_can_server

    from drivers.config import CanConfig

    port = free_tcp_port()
    server = start_can_server(port)
    cfg = write(tmp_path, hil_config_text(port, nav_port))
    hil = start_hil(cfg)
    try:
        client.link = CanThrusterLink.open(CanConfig("remote", f"ws://127.0.0.1:{port}/", 0, 0.3), client.clock,
                                           LIMITS)
        assert wait_until(client.src.latest, 5.0) is not None
        client.drive(3.0, 0.0, 1.0)
        st = client.link.status()
        assert st is not None and abs(st.thrust_n - 3.0) < 0.05, st
        server.send_signal(signal.SIGKILL)
        server.wait()
        client.drive(3.0, 0.0, 1.0)  # into a dead bus: nothing raises, the status only ages
        lost = client.link.status()
        assert lost is not None and client.clock.now_ns() - lost.t_ns > 0.8e9
        assert not client.link.bus_up and hil.poll() is None
        server = start_can_server(port)
        t_back = client.clock.now_ns()
        ok = False
        end = time.monotonic() + 5.0
        while time.monotonic() < end and not ok:
            client.drive(2.0, 0.0, 0.1)
            s = client.link.status()
            ok = s is not None and s.t_ns > t_back and abs(s.thrust_n - 2.0) < 0.05 and s.enabled
        assert ok, (client.link.status(), client.link.counters.reconnect_attempts)
        assert client.link.counters.reconnects == 1
    finally:
        rc, out, err = stop(hil, signal.SIGTERM)
        if server.poll() is None:
            server.terminate()
        server.wait(5)
    assert rc == 0, (out, err)
    s = summary(out)
    assert int(s["cmd_rx"]) >= 50 and s["cmd_rejected"] == "{}", s  # before and after the outage
