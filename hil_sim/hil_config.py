"""The HIL peer's configuration: `[sim.hil]` and `[sim.hil.faults]` (every field with unit, range,
default and doc), the fault schedule, the MAVLink peer URLs mirrored from the service's, and the
`VesselSim` a config describes.  `hil_sim.hil` runs it in real time."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from autopilot.config import SERVICE_SECTIONS, read_toml
from autopilot.messages import ThrusterFault
from drivers.config import DriversConfig, check_url, drivers_config_from_dict
from hil_sim.sim_config import SimConfig, parse_sim
from hil_sim.vessel_io import OUTPUT_NAMES, Faults, OdometryParams, ThermalParams
from hil_sim.vessel_sim import VesselSim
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
    Field("thruster_fault_end_s", "s",
          "thruster fault window end, exclusive (equal to the start, as by default: no thruster fault)",
          lo=0.0, hi=FOREVER_S, default=0.0),
    Field("thruster_fault_code", "-", "fault code the thruster reports in its window", kind=str,
          choices=tuple(FAULT_CODES), default="overcurrent"),
    Field("azimuth_stuck_start_s", "s", "stuck-azimuth window start: the azimuth holds where it is",
          lo=0.0, hi=FOREVER_S, default=0.0),
    Field("azimuth_stuck_end_s", "s",
          "stuck-azimuth window end, exclusive (equal to the start, as by default: no stuck azimuth)",
          lo=0.0, hi=FOREVER_S, default=0.0),
    Field("azimuth_stuck_reported", "-", "the thruster reports AZIMUTH_FAULT while stuck (false: silent)",
          kind=bool, default=True),
    Field("sensor_dropout_start_s", "s", "sensor-dropout window start: the named outputs send nothing",
          lo=0.0, hi=FOREVER_S, default=0.0),
    Field("sensor_dropout_end_s", "s",
          "sensor-dropout window end, exclusive (equal to the start, as by default: no sensor dropout)",
          lo=0.0, hi=FOREVER_S, default=0.0),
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


def config_reference_markdown() -> str:
    """The `[sim.hil]` and `[sim.hil.faults]` reference tables (docs/hil.md holds this text)."""
    lines: list[str] = []
    for name, spec in (("sim.hil", HIL_FIELDS), ("sim.hil.faults", FAULT_FIELDS)):
        lines += [f"`[{name}]`", "", *reference_table(spec), ""]
    return "\n".join(lines)
