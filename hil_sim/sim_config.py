"""The `[sim]` config section for waves, wave forces, current, sensors and seed: validation and builders.

Layout (every field: unit, range, default and one line of doc in the tables below; the
reference table in docs/simulator.md is generated from them by `config_reference_markdown`):

    [sim]              seed
    [sim.waves]        kind = "none" | "regular" | "jonswap" | "pm" | "replay", and its parameters
    [sim.wave_forces]  draft, water density, inertia and drift coefficients, heading-table size
    [sim.current]      speed, direction (going to)
    [sim.gnss] [sim.heading] [sim.gyro] [sim.dvl]   enabled, rate, latency, dropouts, noise

Other sub-tables of `[sim]` (the plant's, the HIL link's) belong to other modules: pass their
names as `extra` to `parse_sim`, which then leaves them alone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hil_sim.disturbance_file import END_RULES, ReplayDisturbance
from hil_sim.sensors import DvlParams, GnssParams, GyroParams, HeadingParams, SensorSuite, Timing
from hil_sim.waves import (
    G_MPS2,
    BoxHull,
    CalmWater,
    Current,
    Disturbance,
    ForceParams,
    WaveComponents,
    WaveDisturbance,
    irregular_sea,
    regular_wave,
)
from planner.errors import ConfigError
from planner.schema import Field, parse_table, reference_table
from planner.vessel import VesselConfig

WAVE_KINDS = ("none", "regular", "jonswap", "pm", "replay")

SIM_FIELDS = (
    Field("seed", "-", "seed of the wave realisation and (through its own stream) the sensor noise",
          kind=int, lo=0, hi=2**32 - 1, default=1),
)
WAVE_FIELDS = (
    Field("kind", "-", "sea state: none, regular wave, JONSWAP or Pierson-Moskowitz sea, or a recorded file",
          kind=str, choices=WAVE_KINDS, default="none"),
    Field("direction_from_deg", "deg", "direction the waves come FROM, clockwise from north",
          lo=-360.0, hi=360.0, default=270.0),
    Field("height_m", "m", "regular: wave height H (crest to trough; paper: 0.02)", lo=0.0, hi=20.0,
          default=0.02),
    Field("freq_hz", "Hz", "regular: wave frequency (paper: 2.4)", lo=0.01, hi=20.0, default=2.4),
    Field("wavelength_m", "m", "regular: wavelength; 0 = from deep-water dispersion (paper: 0.27)",
          lo=0.0, hi=2000.0, default=0.0),
    Field("hs_m", "m", "jonswap/pm: significant wave height Hs = 4 sqrt(m0)", lo=0.0, hi=20.0, default=0.02),
    Field("tp_s", "s", "jonswap/pm: spectral peak period Tp", lo=0.05, hi=30.0, default=0.6),
    Field("gamma", "-", "jonswap: peak enhancement factor (1 = Pierson-Moskowitz)", lo=1.0, hi=20.0,
          default=3.3),
    Field("spreading_s", "-", "jonswap/pm: cos-2s spreading exponent; 0 = long-crested", lo=0.0, hi=200.0,
          default=0.0),
    Field("n_components", "-", "jonswap/pm: number of random-phase components", kind=int, lo=1, hi=2000,
          default=200),
    Field("file", "-", "replay: disturbance .npz file (relative to the config file's folder)", kind=str,
          default=""),
    Field("replay_end", "-", "replay: past the end of the file: error, hold the last sample, or repeat",
          kind=str, choices=END_RULES, default="error"),
    Field("replay_strict", "-", "replay: reject step times that are not on the file's sample grid", kind=bool,
          default=False),
)
FORCE_FIELDS = (
    Field("draft_m", "m", "draft T of the box hull the wave pressure is integrated over", lo=0.001, hi=30.0,
          default=0.05),
    Field("rho_kg_m3", "kg/m^3", "water density (1000 fresh / towing tank, 1025 sea)", lo=900.0, hi=1100.0,
          default=1000.0),
    Field("inertia_coeff", "-", "Cm on the Froude-Krylov force (1: pure FK; 1 + Ca approximates diffraction)",
          lo=0.0, hi=5.0, default=1.0),
    Field("drift_coeff", "-", "hull-shape factor C_d of the mean wave drift (W4); 0 turns drift off",
          lo=0.0, hi=1.0, default=0.5),
    Field("heading_table_size", "-", "headings the force coefficients are tabulated at (interpolated)",
          kind=int, lo=8, hi=100_000, default=1440),
)
CURRENT_FIELDS = (
    Field("speed_mps", "m/s", "uniform current speed", lo=0.0, hi=10.0, default=0.0),
    Field("direction_to_deg", "deg", "direction the current flows TOWARDS, clockwise from north",
          lo=-360.0, hi=360.0, default=0.0),
)


def _timing_fields(rate_hz: float, latency_s: float, enabled: bool) -> tuple[Field, ...]:
    return (
        Field("enabled", "-", "whether the sensor exists", kind=bool, default=enabled),
        Field("rate_hz", "Hz", "sample rate (exact: samples at offset + k / rate)", lo=1e-3, hi=1e4,
              default=rate_hz),
        Field("offset_s", "s", "time of the first sample", lo=0.0, hi=3600.0, default=0.0),
        Field("latency_s", "s", "delay from sample time to delivery", lo=0.0, hi=60.0, default=latency_s),
        Field("dropout_prob", "-", "probability that a sample is lost (independent per sample)",
              lo=0.0, hi=1.0, default=0.0),
        Field("outages_s", "s", "scheduled outages: array of [start_s, end_s] windows with no samples",
              kind=list, default=()),
    )


GNSS_FIELDS = _timing_fields(5.0, 0.1, True) + (
    Field("noise_sd_m", "m", "white position noise sd per axis", lo=0.0, hi=100.0, default=0.02),
    Field("bias_walk_m_sqrt_s", "m/sqrt(s)", "position bias random walk (0: no bias)", lo=0.0, hi=10.0,
          default=0.0),
)
HEADING_FIELDS = _timing_fields(10.0, 0.0, True) + (
    Field("kind", "-", "magnetic compass or dual-antenna GNSS heading", kind=str,
          choices=("compass", "dual_antenna"), default="compass"),
    Field("noise_sd_deg", "deg", "white heading noise sd", lo=0.0, hi=90.0, default=1.0),
    Field("bias_deg", "deg", "constant heading bias (declination, mounting)", lo=-180.0, hi=180.0,
          default=0.0),
    Field("deviation_deg", "deg", "compass only: one-cycle deviation amplitude A in A sin(psi)", lo=0.0,
          hi=45.0, default=0.0),
)
GYRO_FIELDS = _timing_fields(50.0, 0.0, True) + (
    Field("noise_sd_deg_s", "deg/s", "white yaw-rate noise sd per sample", lo=0.0, hi=100.0, default=0.1),
    Field("bias_deg_s", "deg/s", "initial yaw-rate bias", lo=-100.0, hi=100.0, default=0.0),
    Field("bias_walk_deg_s_sqrt_s", "deg/s/sqrt(s)", "yaw-rate bias random walk", lo=0.0, hi=10.0,
          default=0.0),
)
DVL_FIELDS = _timing_fields(5.0, 0.0, False) + (
    Field("noise_sd_mps", "m/s", "white body-velocity noise sd per axis (over ground)", lo=0.0, hi=10.0,
          default=0.005),
)

SUBTABLES: dict[str, tuple[Field, ...]] = {
    "waves": WAVE_FIELDS, "wave_forces": FORCE_FIELDS, "current": CURRENT_FIELDS,
    "gnss": GNSS_FIELDS, "heading": HEADING_FIELDS, "gyro": GYRO_FIELDS, "dvl": DVL_FIELDS,
}


@dataclass(frozen=True)
class WaveSpec:
    kind: str
    direction_from_deg: float
    height_m: float
    freq_hz: float
    wavelength_m: float
    hs_m: float
    tp_s: float
    gamma: float
    spreading_s: float
    n_components: int
    file: str
    replay_end: str
    replay_strict: bool


@dataclass(frozen=True)
class SimConfig:
    """The validated `[sim]` section (disturbance and sensor parts)."""

    seed: int
    waves: WaveSpec
    draft_m: float
    forces: ForceParams
    current: Current
    gnss: GnssParams | None
    heading: HeadingParams | None
    gyro: GyroParams | None
    dvl: DvlParams | None
    base_dir: Path = Path(".")


def _outages(value: Any, where: str) -> tuple[tuple[float, float], ...]:
    if not isinstance(value, list | tuple):
        raise ConfigError(f"{where} must be an array of [start_s, end_s] pairs, got {value!r}")
    out = []
    for w in value:
        ok = (isinstance(w, list | tuple) and len(w) == 2
              and all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in w))
        if not ok or not (0.0 <= w[0] < w[1]):
            raise ConfigError(f"{where}: each window must be [start_s, end_s], 0 <= start < end, got {w!r}")
        out.append((float(w[0]), float(w[1])))
    return tuple(sorted(out))


def _table(data: dict[str, Any], name: str, source: str) -> dict[str, Any]:
    raw = data.get(name, {})
    if not isinstance(raw, dict):
        raise ConfigError(f"{source}: [sim.{name}] must be a table")
    spec = SUBTABLES[name]
    listed = {f.key for f in spec if f.kind is list}
    vals = parse_table({k: v for k, v in raw.items() if k not in listed},
                       [f for f in spec if f.kind is not list], source, f"sim.{name}")
    for key in listed:
        vals[key] = _outages(raw[key], f"{source}: 'sim.{name}.{key}'") if key in raw else ()
    return vals


def _timing(v: dict[str, Any]) -> Timing:
    return Timing(v.pop("rate_hz"), v.pop("latency_s"), v.pop("offset_s"), v.pop("dropout_prob"),
                  v.pop("outages_s"))


def parse_sim(table: Any, source: str, extra: tuple[str, ...] = (),
              base_dir: Path | None = None) -> SimConfig:
    """Validate a `[sim]` table (missing keys take their defaults); `extra` names keys/sub-tables owned
    by other modules.  `base_dir` is where a relative replay file is looked for."""
    if table is None:
        table = {}
    if not isinstance(table, dict):
        raise ConfigError(f"{source}: [sim] must be a table")
    mine = {k: v for k, v in table.items() if k not in extra}
    known = [f.key for f in SIM_FIELDS] + list(SUBTABLES) + list(extra)
    for key in mine:
        if key not in known:
            raise ConfigError(f"{source}: unknown key 'sim.{key}' (expected one of: {', '.join(known)})")
    top = parse_table({k: v for k, v in mine.items() if k not in SUBTABLES}, SIM_FIELDS, source, "sim")
    v = {name: _table(mine, name, source) for name in SUBTABLES}
    waves = WaveSpec(**v["waves"])
    if waves.kind == "replay" and not waves.file:
        raise ConfigError(f"{source}: 'sim.waves.file' must name a disturbance file when kind = 'replay'")
    lam_p = G_MPS2 * waves.tp_s**2 / (2.0 * math.pi)
    if waves.kind in ("jonswap", "pm") and waves.hs_m > lam_p / 7.0:
        raise ConfigError(f"{source}: 'sim.waves.hs_m' = {waves.hs_m:g} is steeper than breaking "
                          f"(Hs/lambda_p > 1/7) for tp_s = {waves.tp_s:g}")
    f = v["wave_forces"]
    draft = f.pop("draft_m")
    sensors: dict[str, Any] = {}
    classes = {"gnss": GnssParams, "heading": HeadingParams, "gyro": GyroParams, "dvl": DvlParams}
    for name, cls in classes.items():
        s = v[name]
        enabled = s.pop("enabled")
        try:
            sensors[name] = cls(_timing(s), **s) if enabled else None
        except ConfigError as exc:
            raise ConfigError(f"{source}: [sim.{name}]: {exc}") from None
    return SimConfig(top["seed"], waves, draft, ForceParams(**f), Current(**v["current"]),
                     base_dir=base_dir if base_dir is not None else Path("."), **sensors)


def wave_components(spec: WaveSpec, seed: int) -> WaveComponents | None:
    """The components of a generated sea (None for 'none' and 'replay')."""
    if spec.kind == "regular":
        return regular_wave(spec.height_m, freq_hz=spec.freq_hz, wavelength_m=spec.wavelength_m or None,
                            direction_from_deg=spec.direction_from_deg)
    if spec.kind in ("jonswap", "pm"):
        return irregular_sea(spec.hs_m, spec.tp_s, spec.gamma if spec.kind == "jonswap" else 1.0,
                             spec.direction_from_deg, spec.spreading_s, spec.n_components, seed)
    return None


def build_disturbance(cfg: SimConfig, vessel: VesselConfig) -> Disturbance:
    """The plant's disturbance for this config: calm water, generated waves, or a replayed file."""
    if cfg.waves.kind == "replay":
        path = Path(cfg.waves.file)
        return ReplayDisturbance.from_file(path if path.is_absolute() else cfg.base_dir / path,
                                           end=cfg.waves.replay_end, strict=cfg.waves.replay_strict)
    comp = wave_components(cfg.waves, cfg.seed)
    if comp is None:
        return CalmWater(cfg.current)
    return WaveDisturbance(comp, BoxHull.from_vessel(vessel, cfg.draft_m), cfg.forces, cfg.current)


def build_sensors(cfg: SimConfig, seed: int | None = None) -> SensorSuite:
    """The configured sensors, seeded from `seed` (default: the config's seed)."""
    return SensorSuite(cfg.seed if seed is None else seed, cfg.gnss, cfg.heading, cfg.gyro, cfg.dvl)


def config_reference_markdown() -> str:
    """The `[sim]` reference tables (docs/simulator.md sec. 5 is this text)."""
    lines = []
    for name, spec in (("sim", SIM_FIELDS), *((f"sim.{k}", v) for k, v in SUBTABLES.items())):
        lines += [f"`[{name}]`", "", *reference_table(spec), ""]
    return "\n".join(lines)
