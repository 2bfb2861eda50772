"""Waypoint library W (paper III-B): points off every convex obstacle corner, plus the goal. Pure."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from planner.geometry import point_in_polygon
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
    bisector); the goal is the last row.

    A waypoint is a point known to be safe (paper III-B): it is kept only if every *other*
    obstacle's C-space (and the bounds) is at least `buffer_m` away, so none sits in a gap
    narrower than the buffer.
    """
    world = world.static()  # waypoints belong to the map: moving obstacles do not remove them
    dist = world.footprint_radius_m + buffer_m
    r = world.footprint_radius_m
    keep = []
    for j, poly in enumerate(world.obstacles):
        others = [o for k, o in enumerate(world.obstacles) if k != j]
        for p, bis in convex_corners(poly):
            w = p + dist * bis
            pts = w[None, :]
            ok = True
            for o in others:
                d = float(np.min(_edge_distances(w, o)))
                if point_in_polygon(w, o) or d - r < buffer_m - 1e-9:
                    ok = False
                    break
            if ok and world.bound_edges.n_poly:
                ok = bool(world.clearance(pts)[0] > 0.0) and _bound_clearance(world, w) >= buffer_m - 1e-9
            if ok:
                ok = bool(world.clearance(pts)[0] > 0.0)
            if ok:
                keep.append(w)
    cand = np.array(keep).reshape(-1, 2)
    return np.vstack([cand, world.goal.xy()[None, :]])


def _edge_distances(p: FloatArray, poly: FloatArray) -> FloatArray:
    a = poly
    b = np.roll(poly, -1, axis=0)
    d = b - a
    t = np.clip(np.einsum("ij,ij->i", p - a, d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-300), 0.0, 1.0)
    foot = a + t[:, None] * d
    return np.asarray(np.hypot(*(foot - p).T), dtype=float)


def _bound_clearance(world: World, p: FloatArray) -> float:
    assert world.bounds is not None
    return float(np.min(_edge_distances(p, world.bounds))) - world.footprint_radius_m
