"""Scenario files (TOML, ARCHITECTURE.md 'Scenario file'): start, goal, obstacles, bounds, vessel, overrides."""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from autopilot.config import load_vessel, read_toml
from planner.errors import ConfigError
from planner.schema import Field, parse_table
from planner.vessel import VesselConfig, planner_overrides
from planner.world import Goal, MovingObstacle, Pose, World

MAX_COORD_M = 1e6            # positions and vertices (m)
START_FIELDS = (
    Field("x_m", "m", "start position north", lo=-MAX_COORD_M, hi=MAX_COORD_M),
    Field("y_m", "m", "start position east", lo=-MAX_COORD_M, hi=MAX_COORD_M),
    Field("heading_deg", "deg", "start heading, clockwise from north", lo=-720.0, hi=720.0),
    Field("u_mps", "m/s", "start surge speed", lo=-10.0, hi=10.0, default=0.0),
    Field("v_mps", "m/s", "start sway speed", lo=-10.0, hi=10.0, default=0.0),
    Field("r_deg_s", "deg/s", "start yaw rate", lo=-360.0, hi=360.0, default=0.0),
)
GOAL_FIELDS = (
    Field("x_m", "m", "goal position north", lo=-MAX_COORD_M, hi=MAX_COORD_M),
    Field("y_m", "m", "goal position east", lo=-MAX_COORD_M, hi=MAX_COORD_M),
    Field("radius_m", "m", "goal region radius", lo=1e-3, hi=1e6),
    Field("heading_deg", "deg", "heading to arrive on, clockwise from north (absent: any heading)", lo=-720.0,
          hi=720.0, default=math.nan),
    Field("heading_tol_deg", "deg", "how far off heading_deg the arrival may be (> 0)", lo=0.0, hi=180.0,
          default=10.0),
)
TOP_KEYS = ("name", "vessel", "start", "goal", "obstacles", "bounds", "planner", "moving_obstacles", "description")
MAX_MOVING_SPEED_MPS = 100.0  # a moving obstacle faster than this is a typo (ships do under 20 m/s)

BUILTIN_SCENARIOS = ("two-islands", "harbour")


@dataclass(frozen=True)
class Scenario:
    name: str
    source: str
    world: World
    vessel: VesselConfig
    start_nu: tuple[float, float, float]


def _polygon(value: Any, source: str, where: str) -> np.ndarray:
    if not isinstance(value, list) or len(value) < 3:
        raise ConfigError(f"{source}: '{where}' must be a list of at least 3 [x_m, y_m] vertices")
    pts = []
    for k, v in enumerate(value):
        if (not isinstance(v, list) or len(v) != 2
                or not all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in v)):
            raise ConfigError(f"{source}: '{where}[{k}]' must be a pair of numbers [x_m, y_m], got {v!r}")
        if not all(math.isfinite(float(c)) for c in v):
            raise ConfigError(f"{source}: '{where}[{k}]' must be finite, got {v!r}")
        if not all(abs(float(c)) <= MAX_COORD_M for c in v):
            raise ConfigError(f"{source}: '{where}[{k}]' = {v!r} is out of range [-{MAX_COORD_M:g}, {MAX_COORD_M:g}] m")
        pts.append([float(v[0]), float(v[1])])
    arr = np.array(pts)
    x, y = arr[:, 0], arr[:, 1]
    area = 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))
    if area < 1e-9:
        raise ConfigError(f"{source}: '{where}' has zero area (vertices are collinear or repeated, or the outline "
                          "crosses itself)")
    n = len(arr)
    for k in range(1, n):
        if pts[k] == pts[k - 1]:
            raise ConfigError(f"{source}: '{where}[{k}]' = {value[k]!r} repeats the vertex before it; list each "
                              "corner once")
    if pts[-1] == pts[0]:
        raise ConfigError(f"{source}: '{where}[{n - 1}]' = {value[-1]!r} repeats the first vertex; leave it out "
                          "(the last vertex joins the first by itself)")
    crossing = _self_crossing(arr)
    if crossing is not None:
        i, j = crossing
        raise ConfigError(f"{source}: '{where}' crosses itself (the edge from vertex {i} to {(i + 1) % n} meets the "
                          f"edge from vertex {j} to {(j + 1) % n}); list the vertices in order around the outline")
    return arr


def _orient(p: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Twice the signed area of the triangles (p, q, r), row by row: > 0 counter-clockwise, 0 collinear."""
    out: np.ndarray = (q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1]) - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0])
    return out


def _self_crossing(v: np.ndarray) -> tuple[int, int] | None:
    """The first pair (i, j) of edges of the closed polygon `v` (edge k from vertex k to k + 1) that cross or touch
    although they are not neighbours, or neighbours that fold back onto each other; None for a simple polygon.
    Exact orientation tests (a polygon the zero-area and repeated-vertex checks passed)."""
    n = len(v)
    a, b = v, np.roll(v, -1, axis=0)
    d = b - a
    nxt = np.roll(d, -1, axis=0)
    fold = np.nonzero((d[:, 0] * nxt[:, 1] - d[:, 1] * nxt[:, 0] == 0.0) & (np.einsum("ij,ij->i", d, nxt) < 0.0))[0]
    if len(fold):
        return int(fold[0]), (int(fold[0]) + 1) % n
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    for i in range(n - 2):
        js = np.arange(i + 2, n - 1 if i == 0 else n)     # not i's neighbours (edge n - 1 neighbours edge 0)
        js = js[np.all(np.maximum(lo[i], lo[js]) <= np.minimum(hi[i], hi[js]), axis=1)]   # their boxes overlap
        if not len(js):
            continue
        o1, o2 = _orient(a[i], b[i], a[js]), _orient(a[i], b[i], b[js])
        o3, o4 = _orient(a[js], b[js], a[i]), _orient(a[js], b[js], b[i])
        # (collinear edges with overlapping boxes overlap: the box test stands for the extents on their line)
        hit = np.nonzero((o1 * o2 <= 0.0) & (o3 * o4 <= 0.0))[0]
        if len(hit):
            return i, int(js[hit[0]])
    return None


def _top_level_name(data: dict[str, Any], source: str) -> str:
    """Check the top-level keys and the required sections; the scenario's name (default: the file stem)."""
    for key in data:
        if key not in TOP_KEYS:
            raise ConfigError(f"{source}: unknown key '{key}' (expected one of: {', '.join(TOP_KEYS)})")
    name = data.get("name", Path(source).stem)
    if not isinstance(name, str):
        raise ConfigError(f"{source}: 'name' must be a string")
    for sec in ("start", "goal"):
        if sec not in data:
            raise ConfigError(f"{source}: section '[{sec}]' is missing")
    return name


def _obstacles(raw_obs: Any, source: str) -> list[np.ndarray]:
    """The static obstacles ([[obstacles]]) as vertex arrays."""
    if not isinstance(raw_obs, list):
        raise ConfigError(f"{source}: 'obstacles' must be an array of tables ([[obstacles]])")
    obstacles = []
    for k, ob in enumerate(raw_obs):
        if not isinstance(ob, dict) or set(ob) - {"vertices_m", "name"} or "vertices_m" not in ob:
            raise ConfigError(f"{source}: 'obstacles[{k}]' must be a table with 'vertices_m' (and optional 'name')")
        obstacles.append(_polygon(ob["vertices_m"], source, f"obstacles[{k}].vertices_m"))
    return obstacles


def _velocity(vel: Any, source: str, where: str) -> tuple[float, float]:
    """A moving obstacle's [north_mps, east_mps]."""
    if (not isinstance(vel, list) or len(vel) != 2
            or not all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in vel)):
        raise ConfigError(f"{source}: '{where}.velocity_mps' must be [north_mps, east_mps]")
    if not all(math.isfinite(float(c)) for c in vel):
        raise ConfigError(f"{source}: '{where}.velocity_mps' must be finite, got {vel!r}")
    if math.hypot(float(vel[0]), float(vel[1])) > MAX_MOVING_SPEED_MPS:
        raise ConfigError(f"{source}: '{where}.velocity_mps' = {vel!r} is faster than {MAX_MOVING_SPEED_MPS:g} m/s")
    return float(vel[0]), float(vel[1])


def _moving_obstacles(raw_mov: Any, source: str) -> list[MovingObstacle]:
    """The moving obstacles ([[moving_obstacles]]): a polygon at t = 0 and a constant velocity."""
    if not isinstance(raw_mov, list):
        raise ConfigError(f"{source}: 'moving_obstacles' must be an array of tables ([[moving_obstacles]])")
    moving = []
    for k, ob in enumerate(raw_mov):
        where = f"moving_obstacles[{k}]"
        if not isinstance(ob, dict) or set(ob) - {"vertices_m", "velocity_mps", "name"} or "vertices_m" not in ob:
            raise ConfigError(f"{source}: '{where}' must be a table with 'vertices_m' and 'velocity_mps'")
        vel = _velocity(ob.get("velocity_mps"), source, where)
        moving.append(MovingObstacle(_polygon(ob["vertices_m"], source, f"{where}.vertices_m"), vel))
    return moving


def _bounds(data: dict[str, Any], source: str) -> np.ndarray | None:
    """The [bounds] polygon, or None when the scenario has none."""
    if "bounds" not in data:
        return None
    b = data["bounds"]
    if not isinstance(b, dict) or set(b) != {"vertices_m"}:
        raise ConfigError(f"{source}: '[bounds]' must be a table with only 'vertices_m'")
    return _polygon(b["vertices_m"], source, "bounds.vertices_m")


def _vessel(vessel_ref: Any, source: str, base_dir: Path | None) -> VesselConfig:
    """The vessel file named by 'vessel' (relative to `base_dir`), or the built-in vessel without one."""
    if vessel_ref is None:
        return load_vessel(None)
    if not isinstance(vessel_ref, str):
        raise ConfigError(f"{source}: 'vessel' must be a path string")
    vp = Path(vessel_ref)
    if not vp.is_absolute() and base_dir is not None:
        vp = base_dir / vp
    try:
        return load_vessel(vp)
    except ConfigError as exc:
        raise ConfigError(f"{source}: 'vessel' = {vessel_ref!r}: {exc}") from None


def scenario_from_dict(data: dict[str, Any], source: str, base_dir: Path | None = None) -> Scenario:
    """A Scenario from a parsed scenario table; `source` names it in errors, `base_dir` resolves 'vessel'.

    Every problem is one ConfigError naming `source` and the key; the first found is reported, checking
    in this order: top-level keys and sections, [start], [goal], obstacles, moving obstacles, bounds,
    vessel, [planner].
    """
    name = _top_level_name(data, source)
    st = parse_table(data["start"], START_FIELDS, source, "start")
    gl = parse_table(data["goal"], GOAL_FIELDS, source, "goal")
    if gl["heading_tol_deg"] <= 0.0:
        raise ConfigError(f"{source}: 'goal.heading_tol_deg' must be above 0 deg, got {gl['heading_tol_deg']:g}")
    obstacles = _obstacles(data.get("obstacles", []), source)
    moving = _moving_obstacles(data.get("moving_obstacles", []), source)
    bounds = _bounds(data, source)
    vessel = _vessel(data.get("vessel"), source, base_dir)
    if "planner" in data:
        vessel = vessel.with_planner(**planner_overrides(data["planner"], source))
    start, start_nu = start_of(st)
    world = World(
        name=name,
        start=start,
        goal=goal_of(gl),
        obstacles=tuple(obstacles), bounds=bounds, moving=tuple(moving),
        footprint_radius_m=vessel.hull.footprint_radius_m,
    )
    return Scenario(name, source, world, vessel, start_nu)


def start_of(st: dict[str, Any]) -> tuple[Pose, tuple[float, float, float]]:
    """The start pose and body velocity (u, v, r in SI) of a parsed [start] table (START_FIELDS)."""
    return (Pose(st["x_m"], st["y_m"], math.radians(st["heading_deg"])),
            (st["u_mps"], st["v_mps"], math.radians(st["r_deg_s"])))


def goal_of(gl: dict[str, Any]) -> Goal:
    """The Goal of a parsed [goal] table (GOAL_FIELDS; heading_deg NaN: any heading)."""
    return Goal(gl["x_m"], gl["y_m"], gl["radius_m"], math.radians(gl["heading_deg"]),
                math.radians(gl["heading_tol_deg"]))


def load_scenario(ref: str | Path) -> Scenario:
    """A scenario file, or a built-in scenario by name ('two-islands', 'harbour')."""
    text = str(ref)
    if not text.strip():    # (Path("") is ".": "is a directory" named nothing the user typed)
        raise ConfigError("the scenario name is empty; give a scenario TOML file or a built-in name "
                          f"({', '.join(BUILTIN_SCENARIOS)})")
    if text in BUILTIN_SCENARIOS or text.startswith("builtin:"):
        name = text.removeprefix("builtin:")
        if name not in BUILTIN_SCENARIOS:
            raise ConfigError(f"no built-in scenario {name!r} (built-in: {', '.join(BUILTIN_SCENARIOS)})")
        body = resources.files("autopilot").joinpath("data", "scenarios", f"{name}.toml").read_text(encoding="utf-8")
        return scenario_from_dict(tomllib.loads(body), f"builtin:{name}")
    p = Path(text)
    return scenario_from_dict(read_toml(p), str(p), p.parent)
