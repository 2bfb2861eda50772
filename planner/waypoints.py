"""Waypoint library W (paper III-B): points off every convex obstacle corner, plus the goal. Pure."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from planner.world import World

FloatArray = NDArray[np.float64]


def convex_corners(poly: FloatArray) -> list[tuple[FloatArray, FloatArray]]:
    """(vertex, outward unit bisector) of every convex corner of a counter-clockwise polygon."""
    out = []
    n = len(poly)
    for i in range(n):
        p_prev, p, p_next = poly[i - 1], poly[i], poly[(i + 1) % n]
        e1 = p - p_prev
        e2 = p_next - p
        cross = e1[0] * e2[1] - e1[1] * e2[0]
        if cross <= 1e-12:  # reflex or straight corner (CCW polygon: left turns are convex)
            continue
        d1 = e1 / np.hypot(*e1)
        d2 = e2 / np.hypot(*e2)
        bis = d1 - d2  # points out of the polygon at a convex corner
        norm = np.hypot(*bis)
        if norm < 1e-12:
            continue
        out.append((p, bis / norm))
    return out


def waypoint_library(world: World, buffer_m: float) -> FloatArray:
    """Waypoints `buffer_m` beyond the C-space boundary off each convex corner (on its outward
    bisector), kept only where they are free; the goal is the last row."""
    dist = world.footprint_radius_m + buffer_m
    pts = []
    for poly in world.obstacles:
        for p, bis in convex_corners(poly):
            pts.append(p + dist * bis)
    cand = np.array(pts).reshape(-1, 2)
    if len(cand):
        clear = world.clearance(cand)
        cand = cand[clear > 0.5 * buffer_m]
    return np.vstack([cand, world.goal.xy()[None, :]])
