"""The world (obstacles, bounds, goal, footprint) as the MCAP metadata record `riskpilot.world`, so a log can be
analysed on its own: what the onboard service and the lockstep simulator write (`world_metadata`).  Reading it
back is logs_tools.world_meta.

One key `world_json`: canonical JSON
``{"name", "start": {"x_m", "y_m", "heading_rad"}, "goal": {"x_m", "y_m", "radius_m"[, "heading_rad",
"heading_tol_rad"]}, "obstacles": [[[x_m, y_m], ...], ...], "bounds": [[x_m, y_m], ...] | null,
"moving": [{"vertices_m": [...], "velocity_mps": [n, e]}], "footprint_radius_m"}``.
The goal's heading and its tolerance are written only when the goal has a heading (JSON has no NaN), so a
goal without one is recorded as before; a reader takes their absence as any heading.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from planner.world import Goal, World

WORLD_METADATA = "riskpilot.world"


def world_dict(world: World) -> dict[str, Any]:
    return {
        "name": world.name,
        "start": {"x_m": world.start.x_m, "y_m": world.start.y_m, "heading_rad": world.start.psi_rad},
        "goal": _goal_dict(world.goal),
        "obstacles": [np.asarray(p, dtype=float).tolist() for p in world.obstacles],
        "bounds": None if world.bounds is None else np.asarray(world.bounds, dtype=float).tolist(),
        "moving": [{"vertices_m": np.asarray(m.vertices_m, dtype=float).tolist(),
                    "velocity_mps": [float(m.velocity_mps[0]), float(m.velocity_mps[1])]} for m in world.moving],
        "footprint_radius_m": world.footprint_radius_m,
    }


def _goal_dict(g: Goal) -> dict[str, float]:
    out = {"x_m": g.x_m, "y_m": g.y_m, "radius_m": g.radius_m}
    if g.has_heading:
        out["heading_rad"] = g.heading_rad
        out["heading_tol_rad"] = g.heading_tol_rad
    return out


def world_metadata(world: World) -> dict[str, str]:
    """The `riskpilot.world` metadata record for `world`."""
    return {"world_json": json.dumps(world_dict(world), sort_keys=True, separators=(",", ":"))}
