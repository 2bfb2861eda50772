"""Loading TOML files (vessel configs, scenarios) into the planner's frozen dataclasses, with clear errors."""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

from planner.errors import ConfigError
from planner.vessel import VesselConfig, vessel_from_dict

# Top-level tables of a vessel config that belong to the onboard layers, not to the planner model.
SERVICE_SECTIONS = ("loop", "drivers", "failsafe", "logging", "estimator", "mavlink", "can", "sim", "mission")

BUILTIN_VESSEL = "builtin:vessel.toml"


def read_toml(path: str | Path) -> dict[str, Any]:
    """Parse a TOML file; a missing, unreadable or malformed file is one ConfigError naming it."""
    p = Path(path)
    try:
        with p.open("rb") as fh:
            data = fh.read()
        if data.startswith(b"\xef\xbb\xbf"):   # (tomllib: 'Invalid statement (at line 1, column 1)')
            raise ConfigError(f"{p}: starts with a byte-order mark (BOM); save it as UTF-8 without one")
        return tomllib.loads(data.decode("utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"{p}: no such file") from None
    except IsADirectoryError:
        raise ConfigError(f"{p}: is a directory, expected a TOML file") from None
    except PermissionError:
        raise ConfigError(f"{p}: permission denied") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{p}: not a text file (TOML must be UTF-8)") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML ({exc})") from None


def builtin_text(name: str) -> str:
    """Text of a data file shipped in autopilot/data."""
    return resources.files("autopilot").joinpath("data", name).read_text(encoding="utf-8")


def builtin_vessel_dict() -> dict[str, Any]:
    return tomllib.loads(builtin_text("vessel.toml"))


def load_vessel(path: str | Path | None = None) -> VesselConfig:
    """The vessel config at `path`, or the built-in default vessel when `path` is None."""
    if path is None:
        return vessel_from_dict(builtin_vessel_dict(), BUILTIN_VESSEL, SERVICE_SECTIONS)
    return vessel_from_dict(read_toml(path), str(path), SERVICE_SECTIONS)
