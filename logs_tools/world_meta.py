"""The world (obstacles, bounds, goal, footprint) as MCAP metadata, so a log can be analysed on its own.

Metadata record `riskpilot.world`, one key `world_json`: canonical JSON
``{"name", "start": {"x_m", "y_m", "heading_rad"}, "goal": {"x_m", "y_m", "radius_m"[, "heading_rad",
"heading_tol_rad"]}, "obstacles": [[[x_m, y_m], ...], ...], "bounds": [[x_m, y_m], ...] | null,
"moving": [{"vertices_m": [...], "velocity_mps": [n, e]}], "footprint_radius_m"}``.
The onboard service and the lockstep simulator write it with
``recorder.add_metadata(WORLD_METADATA, world_metadata(world))`` (autopilot.world_meta, re-exported here);
without it the tools fall back to a scenario TOML attachment, then to `--scenario`.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

from autopilot.world_meta import WORLD_METADATA, world_dict, world_metadata
from planner.errors import RiskpilotError
from planner.world import Goal, MovingObstacle, Pose, World

__all__ = ["WORLD_METADATA", "world_dict", "world_metadata", "world_from_dict", "world_from_metadata", "plan_goal",
           "Clearance"]


def _poly(v: Any, where: str) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    if a.ndim != 2 or a.shape[1] != 2 or len(a) < 3 or not np.all(np.isfinite(a)):
        raise ValueError(f"{where} must be at least 3 finite [x_m, y_m] vertices")
    return a


def world_from_dict(d: dict[str, Any], source: str) -> World:
    try:
        st, gl = d["start"], d["goal"]
        return World(
            name=str(d.get("name", "logged")),
            start=Pose(float(st["x_m"]), float(st["y_m"]), float(st["heading_rad"])),
            # (a goal without "heading_rad", as every log before goal headings: any heading)
            goal=Goal(float(gl["x_m"]), float(gl["y_m"]), float(gl["radius_m"]), float(gl.get("heading_rad", math.nan)),
                      float(gl.get("heading_tol_rad", Goal.heading_tol_rad))),
            obstacles=tuple(_poly(p, f"obstacles[{k}]") for k, p in enumerate(d.get("obstacles", []))),
            bounds=None if d.get("bounds") is None else _poly(d["bounds"], "bounds"),
            moving=tuple(MovingObstacle(_poly(m["vertices_m"], f"moving[{k}]"),
                                        (float(m["velocity_mps"][0]), float(m["velocity_mps"][1])))
                         for k, m in enumerate(d.get("moving", []))),
            footprint_radius_m=float(d.get("footprint_radius_m", 0.0)),
        )
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise RiskpilotError(f"{source}: the recorded world is malformed ({type(exc).__name__}: {exc})") from None


def world_from_metadata(meta: dict[str, str], source: str) -> World:
    try:
        d = json.loads(meta["world_json"])
    except (KeyError, ValueError):
        raise RiskpilotError(f"{source}: expected a 'world_json' key holding JSON") from None
    if not isinstance(d, dict):
        raise RiskpilotError(f"{source}: 'world_json' must be a JSON object")
    return world_from_dict(d, source)


def plan_goal(d: dict[str, Any]) -> tuple[float, float, float] | None:
    """The goal (x_m, y_m, radius_m) a logged /riskpilot/plan event was planned to, or None where the event does
    not hold it (logs from before goal_x_m, goal_y_m and goal_radius_m were recorded: NaN or absent)."""
    g = tuple(math.nan if d.get(k) is None else float(d[k]) for k in ("goal_x_m", "goal_y_m", "goal_radius_m"))
    return (g[0], g[1], g[2]) if all(math.isfinite(v) for v in g) else None


# --- clearance used by the summary ------------------------------------------------------------------


class Clearance:
    """Signed hull clearance of logged positions (planner.world.World.clearance: static obstacles and
    bounds; negative = contact).  Moving obstacles are not checked (their mission time base is not logged)."""

    def __init__(self, world: World) -> None:
        self.world = World(world.name, world.start, world.goal, world.obstacles, world.bounds, (),
                           world.footprint_radius_m)

    def of(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return self.world.clearance(np.column_stack([x, y]))
