"""`riskpilot sim hil --config FILE [--duration S]`: the real-time HIL peer that plays the vessel's hardware.

It runs one `VesselSim` in real time (MonotonicClock, absolute deadlines) and speaks the boat's own
wires through drivers/:

* navigation out over MAVLink to the autopilot's navigation endpoint: ODOMETRY (the fused state a
  navigation computer sends) and the raw sensors the drivers parse, GPS_INPUT (GNSS fix) and
  ATTITUDE (heading + latest gyro yaw rate);
* thruster commands in and status back, as the thruster controller: over CAN with
  `CanThrusterDevice` on the python-can bus of `[can]` (`remote` ws://127.0.0.1:PORT/ across
  processes, `virtual` in-process), or over MAVLink with `MavlinkThrusterDevice`
  (SET_ACTUATOR_CONTROL_TARGET in, ACTUATOR_OUTPUT_STATUS out), as `[drivers] thruster` says.

The config is the service's own vessel config: the same `[drivers]`, `[mavlink]`, `[can]` tell the
HIL which ends to take (it mirrors the service's URLs: the service's `udpin:H:P` becomes our
`udpout:H:P` and vice versa), `[sim]` (hil_sim.sim_config) the waves, current and sensors, and
`[sim.hil]` / `[sim.hil.faults]` (below; every field with unit, range, default and doc) the rates,
the plant, the start pose and scheduled faults.  SIGTERM / SIGINT stop it cleanly (exit status 0).
"""

from __future__ import annotations

import argparse
import json
import math
import re
import signal
import sys
import threading
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from autopilot.clock import Clock, MonotonicClock
from autopilot.config import SERVICE_SECTIONS, read_toml
from autopilot.messages import ThrusterFault
from drivers.can_thruster import CanThrusterDevice
from drivers.config import DriversConfig, check_url, drivers_config_from_dict
from drivers.mavlink_core import open_endpoint
from drivers.mavlink_gcs import MavlinkPeer
from drivers.mavlink_link import open_mavlink_thruster_device
from drivers.mavlink_nav import GeoOrigin
from hil_sim.sensors import GnssFix, GyroReading, HeadingReading
from hil_sim.sim_config import SimConfig, parse_sim
from hil_sim.vessel_sim import OUTPUT_NAMES, Faults, NavOutput, OdometryParams, ThermalParams, VesselSim
from planner.errors import ConfigError
from planner.schema import Field, parse_table, reference_table
from planner.vessel import VesselConfig, vessel_from_dict

FOREVER_S = 1e9
FAULT_CODES = {"overcurrent": ThrusterFault.OVERCURRENT, "stall": ThrusterFault.STALL,
               "undervoltage": ThrusterFault.UNDERVOLTAGE, "overtemp": ThrusterFault.OVERTEMP,
               "cmd_invalid": ThrusterFault.CMD_INVALID, "azimuth_fault": ThrusterFault.AZIMUTH_FAULT}

HIL_FIELDS = (
    Field("duration_s", "s", "run this long, then stop (0: until SIGTERM/SIGINT; --duration overrides)",
          lo=0.0, hi=FOREVER_S, default=0.0),
    Field("tick_hz", "Hz", "real-time loop rate: read the thruster command, advance the plant, send what is due",
          lo=10.0, hi=1000.0, default=100.0),
    Field("step_hz", "Hz", "fixed internal plant step rate (must divide 1 s in whole ns)", lo=100.0, hi=10000.0,
          default=200.0),
    Field("status_hz", "Hz", "rate of the thruster status (THRUSTER_STATUS / ACTUATOR_OUTPUT_STATUS)",
          lo=1.0, hi=500.0, default=50.0),
    Field("odometry_hz", "Hz", "rate of ODOMETRY (the fused navigation state); 0: none", lo=0.0, hi=500.0,
          default=50.0),
    Field("raw_sensors", "-", "also send the raw sensors of [sim.gnss] / [sim.heading] / [sim.gyro] "
          "as GPS_INPUT and ATTITUDE", kind=bool, default=True),
    Field("nav_url", "-", "where navigation goes ('': mirror of mavlink.nav_url, else of mavlink.gcs_url)",
          kind=str, default=""),
    Field("nav_system_id", "-", "MAVLink system id of the simulated navigation computer", kind=int, lo=1, hi=255,
          default=1),
    Field("nav_component_id", "-", "MAVLink component id of the simulated navigation computer (197: VIO)",
          kind=int, lo=1, hi=255, default=197),
    Field("thruster_url", "-", "drivers.thruster = 'mavlink': where the thruster controller listens "
          "('': mirror of mavlink.thruster_url)", kind=str, default=""),
    Field("plant_vessel", "-", "vessel config whose [hull] [model] [thruster] [noise] the plant uses "
          "('': this file; relative to this file's folder) -- model mismatch", kind=str, default=""),
    Field("truth_log", "-", "CSV file of the true state, the command in force and the thruster status "
          "('': none; relative to the working directory; --truth-log overrides)", kind=str, default=""),
    Field("truth_log_hz", "Hz", "rows per second of the truth log", lo=0.1, hi=1000.0, default=10.0),
    Field("process_noise", "-", "add the plant vessel's [noise] W as white acceleration noise", kind=bool,
          default=True),
    Field("start_x_m", "m", "initial north position", lo=-1e6, hi=1e6, default=0.0),
    Field("start_y_m", "m", "initial east position", lo=-1e6, hi=1e6, default=0.0),
    Field("start_heading_deg", "deg", "initial heading, clockwise from north", lo=-360.0, hi=360.0, default=0.0),
    Field("start_speed_mps", "m/s", "initial surge speed", lo=-20.0, hi=20.0, default=0.0),
    Field("odometry_pos_sd_m", "m", "white noise on the ODOMETRY position, per axis (0: truth)", lo=0.0,
          hi=100.0, default=0.0),
    Field("odometry_heading_sd_deg", "deg", "white noise on the ODOMETRY heading", lo=0.0, hi=90.0, default=0.0),
    Field("odometry_vel_sd_mps", "m/s", "white noise on the ODOMETRY body velocity, per axis", lo=0.0, hi=10.0,
          default=0.0),
    Field("odometry_yaw_rate_sd_deg_s", "deg/s", "white noise on the ODOMETRY yaw rate", lo=0.0, hi=100.0,
          default=0.0),
    Field("ambient_c", "degC", "water / motor ambient temperature", lo=-40.0, hi=60.0, default=20.0),
    Field("temp_rise_full_c", "K", "steady motor temperature rise at full thrust", lo=0.0, hi=200.0,
          default=40.0),
    Field("thermal_time_constant_s", "s", "motor thermal time constant", lo=0.1, hi=3600.0, default=60.0),
    Field("overtemp_c", "degC", "thermal cutout: thrust off, fault OVERTEMP, until 10 K below", lo=0.0,
          hi=200.0, default=85.0),
    Field("rpm_per_sqrt_n", "rpm/sqrt(N)", "reported rpm = this * sqrt(abs(thrust))", lo=0.0, hi=1e5,
          default=600.0),
)
FAULT_FIELDS = (
    Field("thruster_fault_start_s", "s", "thruster fault window start: no thrust, fault code reported",
          lo=0.0, hi=FOREVER_S, default=0.0),
    Field("thruster_fault_end_s", "s", "thruster fault window end (= start: never)", lo=0.0, hi=FOREVER_S,
          default=0.0),
    Field("thruster_fault_code", "-", "fault code the thruster reports in its window", kind=str,
          choices=tuple(FAULT_CODES), default="overcurrent"),
    Field("azimuth_stuck_start_s", "s", "stuck-azimuth window start: the azimuth holds where it is",
          lo=0.0, hi=FOREVER_S, default=0.0),
    Field("azimuth_stuck_end_s", "s", "stuck-azimuth window end (= start: never)", lo=0.0, hi=FOREVER_S,
          default=0.0),
    Field("azimuth_stuck_reported", "-", "the thruster reports AZIMUTH_FAULT while stuck (false: silent)",
          kind=bool, default=True),
    Field("sensor_dropout_start_s", "s", "sensor-dropout window start: the named outputs send nothing",
          lo=0.0, hi=FOREVER_S, default=0.0),
    Field("sensor_dropout_end_s", "s", "sensor-dropout window end (= start: never)", lo=0.0, hi=FOREVER_S,
          default=0.0),
    Field("sensor_dropout_sensors", "-", "comma-separated: gnss, heading, gyro, dvl, odometry", kind=str,
          default="gnss"),
    Field("state_loss_pct", "%", "every navigation message is lost with this probability (whole run)",
          lo=0.0, hi=100.0, default=0.0),
    Field("latency_ms", "ms", "extra delay of every navigation message (whole run)", lo=0.0, hi=10000.0,
          default=0.0),
)

_URL = re.compile(r"^(udpin|udpout):([^:]+):(\d{1,5})$")


@dataclass(frozen=True)
class Window:
    start_s: float
    end_s: float

    def active(self, t_s: float) -> bool:
        return self.start_s <= t_s < self.end_s


@dataclass(frozen=True)
class FaultSchedule:
    """Fault windows [start, end) in sim seconds since the HIL started, and the whole-run faults."""

    thruster: Window
    thruster_code: ThrusterFault
    azimuth: Window
    azimuth_reported: bool
    dropout: Window
    dropout_names: frozenset[str]
    state_loss_pct: float
    latency_ms: float

    def at(self, t_s: float) -> Faults:
        return Faults(thruster_failed=self.thruster.active(t_s), thruster_fault_code=self.thruster_code,
                      azimuth_stuck=self.azimuth.active(t_s), azimuth_stuck_reported=self.azimuth_reported,
                      sensor_dropout=self.dropout_names if self.dropout.active(t_s) else frozenset(),
                      state_loss_pct=self.state_loss_pct, latency_ms=self.latency_ms)


@dataclass(frozen=True)
class HilConfig:
    """Everything `riskpilot sim hil` needs, validated."""

    source: str
    vessel: VesselConfig          # the service's (planner's) vessel: wire scaling of MAVLink thrust
    plant_vessel: VesselConfig    # what the plant integrates (model mismatch when it differs)
    sim: SimConfig
    drivers: DriversConfig
    hil: dict[str, Any]
    faults: FaultSchedule
    nav_url: str
    thruster_url: str


def peer_url(url: str, where: str) -> str:
    """The other end of a UDP MAVLink url: udpin:H:P -> udpout:H:P (0.0.0.0 -> 127.0.0.1), udpout -> udpin."""
    m = _URL.match(url)
    if not m:
        raise ConfigError(f"{where} = {url!r} cannot be mirrored (only udpin:/udpout: urls): set it in [sim.hil]")
    kind, host, port = m.groups()
    if kind == "udpin":
        return f"udpout:{'127.0.0.1' if host in ('0.0.0.0', '') else host}:{port}"
    return f"udpin:{host}:{port}"


def _window(v: dict[str, Any], name: str, source: str) -> Window:
    w = Window(v[f"{name}_start_s"], v[f"{name}_end_s"])
    if w.end_s < w.start_s:
        raise ConfigError(f"{source}: 'sim.hil.faults.{name}_end_s' must not be before {name}_start_s")
    return w


def parse_hil(table: Any, source: str) -> tuple[dict[str, Any], FaultSchedule]:
    """Validate `[sim.hil]` (and its `[sim.hil.faults]`); missing keys take their defaults."""
    if table is None:
        table = {}
    if not isinstance(table, dict):
        raise ConfigError(f"{source}: [sim.hil] must be a table")
    faults_raw = table.get("faults", {})
    hil = parse_table({k: v for k, v in table.items() if k != "faults"}, HIL_FIELDS, source, "sim.hil")
    f = parse_table(faults_raw, FAULT_FIELDS, source, "sim.hil.faults")
    names = frozenset(n.strip() for n in f["sensor_dropout_sensors"].split(",") if n.strip())
    bad = sorted(names - set(OUTPUT_NAMES))
    if bad:
        raise ConfigError(f"{source}: 'sim.hil.faults.sensor_dropout_sensors' names {bad[0]!r}; expected some of "
                          f"{', '.join(OUTPUT_NAMES)}")
    sched = FaultSchedule(_window(f, "thruster_fault", source), FAULT_CODES[f["thruster_fault_code"]],
                          _window(f, "azimuth_stuck", source), f["azimuth_stuck_reported"],
                          _window(f, "sensor_dropout", source), names, f["state_loss_pct"], f["latency_ms"])
    if hil["overtemp_c"] - 10.0 <= hil["ambient_c"]:
        raise ConfigError(f"{source}: 'sim.hil.overtemp_c' must be more than 10 K above 'sim.hil.ambient_c' "
                          f"(the cutout resets 10 K below it)")
    try:
        VesselSim.check_step_hz(hil["step_hz"])
    except ConfigError as exc:
        raise ConfigError(f"{source}: 'sim.hil.step_hz': {exc}") from None
    return hil, sched


def load_hil_config(path: str | Path) -> HilConfig:
    """Read and validate a HIL config file (a vessel config with [sim], [drivers], [mavlink], [can])."""
    p = Path(path)
    src = str(p)
    data = read_toml(p)
    vessel = vessel_from_dict(data, src, SERVICE_SECTIONS)
    sim_table = data.get("sim", {})
    sim = parse_sim(sim_table, src, extra=("hil",), base_dir=p.parent)
    hil, sched = parse_hil(sim_table.get("hil", {}) if isinstance(sim_table, dict) else {}, src)
    drivers = drivers_config_from_dict(data, src)
    plant = vessel
    if hil["plant_vessel"]:
        pp = Path(hil["plant_vessel"])
        pp = pp if pp.is_absolute() else p.parent / pp
        plant = vessel_from_dict(read_toml(pp), str(pp), SERVICE_SECTIONS)
    mav = drivers.mavlink
    if hil["nav_url"]:
        check_url(hil["nav_url"], f"{src}: 'sim.hil.nav_url'")
        nav_url = hil["nav_url"]
    elif mav.nav_url:
        nav_url = peer_url(mav.nav_url, f"{src}: 'mavlink.nav_url'")
    else:
        nav_url = peer_url(mav.gcs_url, f"{src}: 'mavlink.gcs_url'")
    thr_url = ""
    if drivers.drivers.thruster == "mavlink":
        if hil["thruster_url"]:
            check_url(hil["thruster_url"], f"{src}: 'sim.hil.thruster_url'")
            thr_url = hil["thruster_url"]
        else:
            thr_url = peer_url(mav.thruster_url, f"{src}: 'mavlink.thruster_url'")
    return HilConfig(src, vessel, plant, sim, drivers, hil, sched, nav_url, thr_url)


TRUTH_COLUMNS = ("t_s", "x_m", "y_m", "psi_rad", "u_mps", "v_mps", "r_rad_s", "thrust_n", "azimuth_rad",
                 "temperature_c", "fault", "cmd_thrust_n", "cmd_azimuth_rad", "cmd_enable")


def build_sim(cfg: HilConfig, seed: int | None = None) -> VesselSim:
    """The VesselSim a HIL config describes (starting at sim time 0); `seed` overrides sim.seed."""
    h = cfg.hil
    odo = OdometryParams(h["odometry_hz"], h["odometry_pos_sd_m"], math.radians(h["odometry_heading_sd_deg"]),
                         h["odometry_vel_sd_mps"], math.radians(h["odometry_yaw_rate_sd_deg_s"]))
    thermal = ThermalParams(h["ambient_c"], h["temp_rise_full_c"], h["thermal_time_constant_s"], h["overtemp_c"],
                            10.0, h["rpm_per_sqrt_n"])
    return VesselSim(cfg.vessel, cfg.sim, seed, cfg.plant_vessel, step_hz=h["step_hz"],
                     process_noise=h["process_noise"], thermal=thermal, odometry=odo,
                     start=(h["start_x_m"], h["start_y_m"], math.radians(h["start_heading_deg"])),
                     nu0=(h["start_speed_mps"], 0.0, 0.0))


class NavSender:
    """Sends VesselSim outputs as MAVLink: ODOMETRY, GPS_INPUT (GNSS) and ATTITUDE (heading + last gyro)."""

    def __init__(self, peer: MavlinkPeer, origin: GeoOrigin, covariance: Any, raw: bool,
                 gnss_sd_m: float) -> None:
        self.peer = peer
        self.origin = origin
        self.cov = covariance
        self.raw = raw
        self.gnss_sd_m = gnss_sd_m
        self.last_gyro: float | None = None
        self.sent = {"ODOMETRY": 0, "GPS_INPUT": 0, "ATTITUDE": 0}

    def send(self, item: Any) -> None:
        ep = self.peer.ep
        if isinstance(item, NavOutput):
            ok = self.peer.send_odometry(item.x_m, item.y_m, item.psi_rad, item.u_mps, item.v_mps, item.r_rad_s,
                                         covariance=self.cov, time_usec=item.t_ns // 1000)
            self.sent["ODOMETRY"] += ok
        elif not self.raw:
            return
        elif isinstance(item, GyroReading):
            self.last_gyro = item.yaw_rate_rad_s
        elif isinstance(item, HeadingReading):
            if self.last_gyro is None:
                return
            msg = ep.mav.attitude_encode(item.t_ns // 1_000_000 & 0xFFFFFFFF, 0.0, 0.0, item.heading_rad, 0.0, 0.0,
                                         self.last_gyro)
            self.sent["ATTITUDE"] += ep.send(msg)
        elif isinstance(item, GnssFix):
            lat, lon = self.origin.to_e7(item.x_m, item.y_m)
            from pymavlink.dialects.v20 import common as mavlink2

            ignore = (mavlink2.GPS_INPUT_IGNORE_FLAG_VEL_HORIZ | mavlink2.GPS_INPUT_IGNORE_FLAG_VEL_VERT
                      | mavlink2.GPS_INPUT_IGNORE_FLAG_SPEED_ACCURACY | mavlink2.GPS_INPUT_IGNORE_FLAG_VERTICAL_ACCURACY)
            msg = ep.mav.gps_input_encode(item.t_ns // 1000, 0, ignore, 0, 0, 3, lat, lon, float(self.origin.alt_m),
                                          1.0, 1.0, 0.0, 0.0, 0.0, 0.0, float(self.gnss_sd_m), 0.0, 12, 0)
            self.sent["GPS_INPUT"] += ep.send(msg)


class HilRunner:
    """The real-time loop; `stop()` (from a signal handler or another thread) ends it at the next tick."""

    def __init__(self, cfg: HilConfig, clock: Clock | None = None, duration_s: float | None = None,
                 seed: int | None = None, truth_log: str | None = None) -> None:
        self.cfg = cfg
        self.clock = clock or MonotonicClock()
        self.duration_s = cfg.hil["duration_s"] if duration_s is None else duration_s
        self.sim = build_sim(cfg, seed)
        self.truth_path = cfg.hil["truth_log"] if truth_log is None else truth_log
        self._truth: Any = None
        self.truth_rows = 0
        self._stop = threading.Event()
        self._override: Faults | None = None   # set by control commands; None: the [sim.hil.faults] schedule
        self._override_lock = threading.Lock()
        self._status_requests = 0
        self.overruns = 0
        self.max_lag_ns = 0
        self.status_sent = 0
        self.device: Any = None
        self.nav: NavSender | None = None

    def stop(self) -> None:
        self._stop.set()

    def control(self, line: str) -> str | None:
        """One control command (from --control-stdin); returns an error sentence, or None.

        `fault KEY=VALUE ...` overrides the fault schedule (keys of vessel_sim.Faults: thruster_failed,
        thruster_fault_code, azimuth_stuck, azimuth_stuck_reported, sensor_dropout (comma list or none),
        state_loss_pct, latency_ms); `clear` returns to the schedule; `status` prints one JSON line;
        `stop` ends the run.
        """
        words = line.split()
        if not words:
            return None
        cmd, args = words[0], words[1:]
        if cmd == "stop":
            self.stop()
            return None
        if cmd == "clear":
            with self._override_lock:
                self._override = None
            return None
        if cmd == "status":
            with self._override_lock:
                self._status_requests += 1
            return None
        if cmd != "fault":
            return f"unknown control command {cmd!r} (expected fault, clear, status, stop)"
        with self._override_lock:
            base = self._override or self.sim.faults
        changes: dict[str, Any] = {}
        for a in args:
            key, sep, value = a.partition("=")
            try:
                if not sep:
                    raise ValueError("expected KEY=VALUE")
                if key in ("thruster_failed", "azimuth_stuck", "azimuth_stuck_reported"):
                    if value not in ("0", "1", "true", "false", "on", "off"):
                        raise ValueError("expected 0/1, true/false or on/off")
                    changes[key] = value in ("1", "true", "on")
                elif key == "thruster_fault_code":
                    if value not in FAULT_CODES:
                        raise ValueError(f"expected one of {', '.join(FAULT_CODES)}")
                    changes[key] = FAULT_CODES[value]
                elif key == "sensor_dropout":
                    changes[key] = frozenset() if value == "none" else frozenset(value.split(","))
                elif key in ("state_loss_pct", "latency_ms"):
                    changes[key] = float(value)
                else:
                    raise ValueError("unknown key")
            except ValueError as exc:
                return f"fault {a!r}: {exc}"
        try:
            new = replace(base, **changes)
        except ConfigError as exc:
            return f"fault: {exc}"
        with self._override_lock:
            self._override = new
        return None

    def _status_line(self, ts_ns: int) -> str:
        st = self.sim.thruster_status()
        f = self.sim.faults
        return json.dumps({"t_s": round(ts_ns * 1e-9, 3), "x_m": self.sim.x, "y_m": self.sim.y, "psi_rad": self.sim.psi,
                           "u_mps": self.sim.u, "thrust_n": st.thrust_n, "azimuth_rad": st.azimuth_rad,
                           "fault": st.fault.name, "faults": {"thruster_failed": f.thruster_failed,
                                                              "azimuth_stuck": f.azimuth_stuck,
                                                              "sensor_dropout": sorted(f.sensor_dropout),
                                                              "state_loss_pct": f.state_loss_pct,
                                                              "latency_ms": f.latency_ms}})

    def open(self) -> None:
        cfg = self.cfg
        mav = cfg.drivers.mavlink
        kind = cfg.drivers.drivers.thruster
        ep = None
        try:
            if kind == "can":
                self.device = CanThrusterDevice.open(cfg.drivers.can, self.clock)
            elif kind == "mavlink":
                self.device = open_mavlink_thruster_device(
                    cfg.thruster_url, self.clock, cfg.vessel.thruster.max_thrust_n, cfg.drivers.can.command_timeout_ns,
                    mav.thruster_system_id, mav.thruster_component_id, mav.signing_key_file)
            ep = open_endpoint(cfg.nav_url, self.clock, cfg.hil["nav_system_id"], cfg.hil["nav_component_id"],
                               name="hil-nav", signing_key_file=mav.signing_key_file,
                               signing_link_id=mav.signing_link_id)
            if self.truth_path:
                try:
                    self._truth = open(self.truth_path, "w", encoding="utf-8", newline="")  # noqa: SIM115
                except OSError as exc:
                    raise ConfigError(f"truth log {self.truth_path}: cannot write it ({exc.strerror})") from None
                self._truth.write(",".join(TRUTH_COLUMNS) + "\n")
        except BaseException:
            if ep is not None:
                ep.close()
            self.close()
            raise
        gnss = cfg.sim.gnss
        self.nav = NavSender(MavlinkPeer(ep, self.clock), GeoOrigin(mav.origin_lat_deg, mav.origin_lon_deg,
                                                                    mav.origin_alt_m),
                             self.sim.odometry.covariance(), cfg.hil["raw_sensors"],
                             gnss.noise_sd_m if gnss is not None else 0.0)

    def close(self) -> None:
        if self.device is not None:
            self.device.close()
        if self.nav is not None:
            self.nav.peer.ep.close()
        if self._truth is not None:
            self._truth.close()
            self._truth = None

    def _log_truth(self) -> None:
        s = self.sim
        tc, ac, en = s._cmd
        row = (s.t_ns * 1e-9, s.x, s.y, s.psi, s.u, s.v, s.r, s.thrust_n, s.azimuth_rad, s.temperature_c)
        self._truth.write(",".join(f"{v:.9g}" for v in row)
                          + f",{int(s.thruster_fault())},{tc:.6g},{ac:.6g},{int(en)}\n")
        self.truth_rows += 1

    def run(self) -> dict[str, Any]:
        """Run until stop() or the duration; returns the summary counters."""
        clock, sim = self.clock, self.sim
        period = round(1e9 / self.cfg.hil["tick_hz"])
        status_period = round(1e9 / self.cfg.hil["status_hz"])
        t0 = clock.now_ns()
        end = t0 + round(self.duration_s * 1e9) if self.duration_s > 0 else None
        next_tick, next_status, next_log = t0, t0, t0
        log_period = round(1e9 / self.cfg.hil["truth_log_hz"])
        sched = self.cfg.faults
        faults = sched.at(0.0)
        sim.set_faults(faults)
        assert self.nav is not None
        while not self._stop.is_set():
            now = clock.now_ns()
            if end is not None and now >= end:
                break
            ts = now - t0
            with self._override_lock:
                f = self._override if self._override is not None else sched.at(ts * 1e-9)
                n_status, self._status_requests = self._status_requests, 0
            if f != faults:
                faults = sim.set_faults(f)
            for _ in range(n_status):
                print("hil: status " + self._status_line(ts), flush=True)
            dev = self.device
            if dev is not None:
                sp = dev.setpoint()
                sim.command(sp.thrust_n, sp.azimuth_rad, sp.enable, ts)
            for item in sim.poll_outputs(ts):
                self.nav.send(item)
            if dev is not None and now >= next_status:
                st = sim.thruster_status()
                fault = st.fault if st.fault != ThrusterFault.OK else None   # None: the device's watchdog decides
                enabled = False if sim.faults.thruster_failed else None  # None: the device's setpoint
                self.status_sent += dev.send_status(st.thrust_n, st.rpm, st.azimuth_rad, st.temperature_c, fault,
                                                    enabled)
                next_status += status_period
                if next_status <= now:
                    next_status = now + status_period
            if self._truth is not None and now >= next_log:
                self._log_truth()
                next_log += log_period
                if next_log <= now:
                    next_log = now + log_period
            next_tick += period
            lag = clock.now_ns() - next_tick
            if lag > 0:   # late: keep the absolute grid, skip the ticks already missed
                self.overruns += 1
                self.max_lag_ns = max(self.max_lag_ns, lag)
                next_tick += (lag // period + 1) * period
            clock.sleep_until_ns(next_tick)
        return self.summary(clock.now_ns() - t0)

    def summary(self, elapsed_ns: int) -> dict[str, Any]:
        dev = self.device
        st = dev.stats() if dev is not None else None
        return {
            "elapsed_s": round(elapsed_ns * 1e-9, 3),
            "sim_s": round(self.sim.t_ns * 1e-9, 3),
            "steps": self.sim.steps,
            **({k.lower(): v for k, v in self.nav.sent.items()} if self.nav else {}),
            "status": self.status_sent,
            "cmd_rx": st.rx if st else 0,
            "cmd_rejected": dict(st.rejected) if st else {},
            "cmd_timeouts": dev.timeouts if dev is not None else 0,
            "lost": self.sim.lost,
            "truth_rows": self.truth_rows,
            "overruns": self.overruns,
            "max_lag_ms": round(self.max_lag_ns * 1e-6, 3),
            "x_m": round(self.sim.x, 4),
            "y_m": round(self.sim.y, 4),
        }


def cmd_hil(args: argparse.Namespace) -> int:
    cfg = load_hil_config(args.config)
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration >= 0):
        raise ConfigError(f"--duration must be a number of seconds >= 0, got {args.duration!r}")
    if args.seed is not None and not (0 <= args.seed < 2**32):
        raise ConfigError(f"--seed must be in [0, 2^32), got {args.seed}")
    runner = HilRunner(cfg, duration_s=args.duration, seed=args.seed, truth_log=args.truth_log)

    def on_signal(signum: int, frame: Any) -> None:
        runner.stop()

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGTERM, signal.SIGINT)}  # before opening: no window
    try:
        runner.open()
        if args.control_stdin:
            threading.Thread(target=_read_control, args=(runner,), name="hil-control", daemon=True).start()
        thr = cfg.drivers.drivers.thruster
        where = {"can": f"can:{cfg.drivers.can.interface}:{cfg.drivers.can.channel}",
                 "mavlink": f"mavlink:{cfg.thruster_url}", "none": "none"}[thr]
        print(f"hil: ready nav={cfg.nav_url} thruster={where} step_hz={cfg.hil['step_hz']:g} "
              f"tick_hz={cfg.hil['tick_hz']:g} seed={runner.sim.seed}", flush=True)
        summary = runner.run()
    finally:
        runner.close()
        for s, h in old.items():
            signal.signal(s, h)
    text = " ".join(f"{k}={json.dumps(v, separators=(',', ':')) if isinstance(v, dict) else v}"
                    for k, v in summary.items())
    print("hil: stopped " + text, flush=True)
    return 0


def _read_control(runner: HilRunner) -> None:
    """Feed stdin lines to runner.control until end of input, which stops the run."""
    for line in sys.stdin:
        err = runner.control(line)
        if err:
            print(f"hil: error: {err}", file=sys.stderr, flush=True)
    runner.stop()


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("hil", help="real-time HIL peer: play the vessel's hardware (MAVLink nav out, CAN/MAVLink "
                                   "thruster in) for a running 'riskpilot run'",
                       description="Run the simulated vessel in real time against a running service, over the "
                                   "wires the boat uses (see docs/hil.md).  SIGTERM/SIGINT stop it.")
    p.add_argument("--config", required=True, help="vessel config with [sim], [sim.hil], [drivers], [mavlink], [can]")
    p.add_argument("--duration", type=float, default=None, help="seconds to run (default: sim.hil.duration_s; "
                                                                "0: until stopped)")
    p.add_argument("--seed", type=int, default=None, help="seed of waves, sensors and noise (default: sim.seed)")
    p.add_argument("--truth-log", default=None, metavar="FILE",
                   help="write the true state as CSV (default: sim.hil.truth_log)")
    p.add_argument("--control-stdin", action="store_true",
                   help="read control commands from stdin: 'fault KEY=VALUE ...', 'clear', 'status', 'stop' "
                        "(end of input stops the run)")
    p.set_defaults(func=cmd_hil)


def main(argv: list[str] | None = None) -> int:
    """`python -m hil_sim.hil --config FILE`: the same as `riskpilot sim hil`."""
    ap = argparse.ArgumentParser(prog="python -m hil_sim.hil")
    sub = ap.add_subparsers(dest="cmd")
    register(sub)
    args = ap.parse_args(["hil", *(sys.argv[1:] if argv is None else argv)])
    from planner.errors import RiskpilotError

    try:
        return cmd_hil(args)
    except RiskpilotError as exc:
        print(f"hil: error: {exc}", file=sys.stderr)
        return 2



def config_reference_markdown() -> str:
    """The `[sim.hil]` and `[sim.hil.faults]` reference tables (docs/hil.md holds this text)."""
    lines: list[str] = []
    for name, spec in (("sim.hil", HIL_FIELDS), ("sim.hil.faults", FAULT_FIELDS)):
        lines += [f"`[{name}]`", "", *reference_table(spec), ""]
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
