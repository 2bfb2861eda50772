"""The whole vessel config as `riskpilot run` reads it: every section validated by its owner, plus [logging], [mission].

Section -> validator (the owner of each section):

| section | validator |
|---|---|
| [hull] [model] [thruster] [noise] [trims] [lqr] [planner] | `planner.vessel.vessel_from_dict` |
| [loop] | `autopilot.loop_config.loop_config_from_dict` |
| [failsafe] | `autopilot.failsafe.failsafe_config_from_dict` |
| [estimator] | `autopilot.estimator_models.estimator_config_from_dict` |
| [drivers] [mavlink] [can] | `drivers.config.drivers_config_from_dict` |
| [sim] (optional: a combined service + HIL file) | `hil_sim.sim_config.parse_sim` and `hil_sim.hil_config.parse_hil` |
| [logging] [mission] | this module (`LOGGING_FIELDS`, `MISSION_FIELDS`) |

Every error is one `ConfigError` naming the file and `section.key`; the CLI prints it as one line
and exits with status 2.
"""

from __future__ import annotations

import dataclasses
import math
import os
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from mcap.writer import CompressionType

from autopilot.config import SERVICE_SECTIONS, read_toml
from autopilot.estimator_models import EstimatorConfig, estimator_config_from_dict
from autopilot.failsafe import FailsafeConfig, failsafe_config_from_dict
from autopilot.loop_config import LoopConfig, loop_config_from_dict
from autopilot.scenario import BUILTIN_SCENARIOS, load_scenario
from drivers.config import DriversConfig, drivers_config_from_dict
from planner.errors import ConfigError
from planner.schema import Field, parse_table
from planner.vessel import VesselConfig, planner_overrides, vessel_from_dict
from planner.world import Goal, Pose, World

# Sections this module owns (validated here, not by vessel_from_dict).
OWN_SECTIONS = ("logging", "mission")

COMPRESSIONS = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}

LOGGING_FIELDS = (
    Field("dir", "-", "log directory when neither --log-dir nor $LOGS_DIRECTORY (systemd LogsDirectory=) is set; "
          "relative to the working directory", kind=str, default="riskpilot-logs"),
    Field("prefix", "-", "file names are PREFIX_0000.mcap, PREFIX_0001.mcap, ... (continuing after the highest "
          "index already there)", kind=str, default="riskpilot"),
    Field("flush_s", "s", "chunks are flushed and fsynced this often: the most a kill -9 or power loss loses",
          lo=0.1, hi=60.0, default=1.0),
    Field("rotate_mb", "MiB", "start a new file once the current one holds this much (0: no size rotation)",
          lo=0.0, hi=1e6, default=64.0),
    Field("rotate_s", "s", "start a new file after this much log time (0: no time rotation)", lo=0.0, hi=1e7,
          default=3600.0),
    Field("chunk_kib", "KiB", "MCAP chunk size (a chunk is also flushed every flush_s)", kind=int, lo=4,
          hi=65536, default=256),
    Field("compression", "-", "chunk compression", kind=str, choices=tuple(COMPRESSIONS), default="zstd"),
    Field("queue_size", "-", "messages the control thread may queue for the writer thread; a full queue drops "
          "(counted in /riskpilot/recorder), never waits", kind=int, lo=64, hi=1_000_000, default=1024),
)

MISSION_FIELDS = (
    Field("scenario", "-", "the operating world: a scenario TOML file (relative to this file's folder) or a "
          "built-in name (two-islands, harbour) whose obstacles and bounds the planner avoids; its start, goal and "
          "vessel are not used; '': open water (no obstacles, no bounds). --scenario overrides",
          kind=str, default=""),
    Field("planner_overrides", "-", "also apply the scenario's [planner] table to this vessel's [planner]",
          kind=bool, default=True),
    Field("goal_radius_m", "m", "acceptance radius of a goal sent without one (DO_REPOSITION, "
          "SET_POSITION_TARGET_LOCAL_NED)", lo=0.01, hi=1e4, default=0.2),
)


@dataclass(frozen=True)
class LoggingConfig:
    dir: str = "riskpilot-logs"
    prefix: str = "riskpilot"
    flush_s: float = 1.0
    rotate_mb: float = 64.0
    rotate_s: float = 3600.0
    chunk_kib: int = 256
    compression: str = "zstd"
    queue_size: int = 1024


@dataclass(frozen=True)
class MissionConfig:
    scenario: str = ""
    planner_overrides: bool = True
    goal_radius_m: float = 0.2


@dataclass(frozen=True)
class ServiceConfig:
    """Everything `riskpilot run` needs, validated; `resolved()` is what goes into the log's metadata."""

    source: str
    text: str                       # the file as read (attached to the log)
    vessel: VesselConfig
    loop: LoopConfig
    failsafe: FailsafeConfig
    estimator: EstimatorConfig
    drivers: DriversConfig
    logging: LoggingConfig
    mission: MissionConfig
    world: World
    log_dir: Path
    log_dir_from: str               # "--log-dir", "$LOGS_DIRECTORY" or "[logging] dir"
    has_sim: bool

    def resolved(self) -> dict[str, Any]:
        """The resolved config (defaults filled in, SI units) as plain data."""
        return {
            "source": self.source,
            "vessel": dataclasses.asdict(self.vessel),
            "loop": dataclasses.asdict(self.loop),
            "failsafe": dataclasses.asdict(self.failsafe),
            "estimator": dataclasses.asdict(self.estimator),
            "drivers": dataclasses.asdict(self.drivers),
            "logging": {**dataclasses.asdict(self.logging), "resolved_dir": str(self.log_dir),
                        "dir_from": self.log_dir_from},
            "mission": {**dataclasses.asdict(self.mission), "world": self.world.name,
                        "obstacles": len(self.world.obstacles), "bounds": self.world.bounds is not None},
        }


def _scenario_planner_table(ref: str) -> Mapping[str, Any] | None:
    """The [planner] table of a scenario file or built-in scenario (None if it has none)."""
    name = ref.removeprefix("builtin:")
    if ref in BUILTIN_SCENARIOS or ref.startswith("builtin:"):
        body = resources.files("autopilot").joinpath("data", "scenarios", f"{name}.toml").read_text(encoding="utf-8")
        data = tomllib.loads(body)
    else:
        data = read_toml(ref)
    table = data.get("planner")
    return table if isinstance(table, Mapping) else None


def build_world(mission: MissionConfig, vessel: VesselConfig, source: str, scenario: str | None,
                base_dir: Path) -> tuple[World, VesselConfig]:
    """The operating world (obstacles, bounds) and the vessel with the scenario's planner overrides applied."""
    ref = scenario if scenario is not None else mission.scenario
    if not ref:
        world = World("open-water", Pose(0.0, 0.0, 0.0), Goal(0.0, 0.0, mission.goal_radius_m), (),
                      footprint_radius_m=vessel.hull.footprint_radius_m)
        return world, vessel
    where = "--scenario" if scenario is not None else f"{source}: 'mission.scenario'"
    if ref not in BUILTIN_SCENARIOS and not ref.startswith("builtin:"):
        p = Path(ref)
        if not p.is_absolute() and scenario is None:
            p = base_dir / p
        ref = str(p)
    try:
        sc = load_scenario(ref)
        table = _scenario_planner_table(ref) if mission.planner_overrides else None
        if table is not None:
            vessel = vessel.with_planner(**planner_overrides(table, ref))
    except ConfigError as exc:
        raise ConfigError(f"{where} = {ref!r}: {exc}") from None
    w = sc.world
    world = World(w.name, w.start, Goal(w.goal.x_m, w.goal.y_m, mission.goal_radius_m), w.obstacles, w.bounds, w.moving,
                  vessel.hull.footprint_radius_m)
    return world, vessel


def resolve_log_dir(cli: str | None, env: Mapping[str, str], cfg: LoggingConfig) -> tuple[Path, str]:
    """--log-dir, else $LOGS_DIRECTORY (systemd; the first of a colon-separated list), else [logging] dir."""
    if cli:
        return Path(cli), "--log-dir"
    logs = env.get("LOGS_DIRECTORY", "")
    if logs:
        return Path(logs.split(":")[0]), "$LOGS_DIRECTORY"
    return Path(cfg.dir), "[logging] dir"


def load_service_config(path: str | os.PathLike[str], *, scenario: str | None = None, log_dir: str | None = None,
                        environ: Mapping[str, str] | None = None) -> ServiceConfig:
    """Read and validate a vessel config for `riskpilot run` (see the module docstring)."""
    p = Path(path)
    src = str(p)
    data = read_toml(p)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:  # pragma: no cover - read_toml just read it
        raise ConfigError(f"{src}: cannot read ({exc.strerror})") from None
    model = {k: v for k, v in data.items() if k not in OWN_SECTIONS}
    vessel = vessel_from_dict(model, src, SERVICE_SECTIONS)
    loop = loop_config_from_dict(data.get("loop"), src)
    failsafe = failsafe_config_from_dict(data.get("failsafe"), src)
    estimator = estimator_config_from_dict(data.get("estimator"), src)
    drivers = drivers_config_from_dict(data, src)
    sel = drivers.drivers
    if sel.state_source != "mavlink":
        raise ConfigError(f"{src}: 'drivers.state_source' = {sel.state_source!r}: riskpilot run needs 'mavlink' "
                          "('sim' is the lockstep simulator's in-process state)")
    if sel.thruster == "none":
        raise ConfigError(f"{src}: 'drivers.thruster' = 'none': riskpilot run needs 'can' or 'mavlink'")
    if sel.gcs == "none":
        raise ConfigError(f"{src}: 'drivers.gcs' = 'none': riskpilot run takes its goals and arming from a ground "
                          "station, set 'mavlink'")
    has_sim = "sim" in data
    if has_sim:
        from hil_sim.hil_config import parse_hil
        from hil_sim.sim_config import parse_sim

        sim_table = data["sim"]
        parse_sim(sim_table, src, extra=("hil",), base_dir=p.parent)
        parse_hil(sim_table.get("hil", {}) if isinstance(sim_table, dict) else {}, src)
    logging_cfg = LoggingConfig(**parse_table(data.get("logging", {}), LOGGING_FIELDS, src, "logging"))
    if not logging_cfg.prefix or "/" in logging_cfg.prefix:
        raise ConfigError(f"{src}: 'logging.prefix' must be a non-empty file-name prefix without '/'")
    mission = MissionConfig(**parse_table(data.get("mission", {}), MISSION_FIELDS, src, "mission"))
    world, vessel = build_world(mission, vessel, src, scenario, p.parent)
    env = os.environ if environ is None else environ
    out_dir, out_from = resolve_log_dir(log_dir, env, logging_cfg)
    if not math.isfinite(loop.rate_hz):  # pragma: no cover - the validator checks ranges
        raise ConfigError(f"{src}: 'loop.rate_hz' must be finite")
    return ServiceConfig(src, text, vessel, loop, failsafe, estimator, drivers, logging_cfg, mission, world, out_dir,
                         out_from, has_sim)


def reference_markdown() -> str:
    """The [logging] and [mission] tables of docs/service.md (a test keeps them in step)."""
    from autopilot.loop_config import reference_markdown as tables

    return tables({"logging": LOGGING_FIELDS, "mission": MISSION_FIELDS})
