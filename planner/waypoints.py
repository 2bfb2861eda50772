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
    bisector); the goal is the last row.

    A waypoint is a point known to be safe (paper III-B): it is kept only if every *other*
    obstacle's C-space (and the bounds) is at least `buffer_m` away, so none sits in a gap
    narrower than the buffer.  All candidates are tested at once (the same arithmetic as one at a
    time: _edge_distances over every obstacle edge, the crossing-number test, World.clearance).
    """
    world = world.static()  # waypoints belong to the map: moving obstacles do not remove them
    dist = world.footprint_radius_m + buffer_m
    r = world.footprint_radius_m
    pts, owner = [], []
    for j, poly in enumerate(world.obstacles):
        for p, bis in convex_corners(poly):
            pts.append(p + dist * bis)
            owner.append(j)
    if not pts:
        return world.goal.xy()[None, :].copy()
    w = np.array(pts)
    own = np.array(owner)
    ok = np.ones(len(w), dtype=bool)
    obs = world.obstacles
    if len(obs) > 1:
        a = np.vstack(obs)
        b = np.vstack([np.roll(o, -1, axis=0) for o in obs])
        poly_of = np.repeat(np.arange(len(obs)), [len(o) for o in obs])
        # every (candidate, edge of another obstacle): the edge's distance and its crossing-number step
        ci, ei = np.nonzero(own[:, None] != poly_of[None, :])
        d = _edge_distances_many(w[ci], a[ei], b[ei])
        nearest = np.full((len(w), len(obs)), np.inf)
        np.minimum.at(nearest, (ci, poly_of[ei]), d)
        x, y = w[ci, 0], w[ci, 1]
        x0, y0, x1, y1 = a[ei, 0], a[ei, 1], b[ei, 0], b[ei, 1]
        with np.errstate(divide="ignore", invalid="ignore"):
            flips = ((y0 > y) != (y1 > y)) & (x < x0 + (y - y0) * (x1 - x0) / (y1 - y0))
        count = np.zeros((len(w), len(obs)), dtype=np.int64)
        np.add.at(count, (ci, poly_of[ei]), flips)
        other = own[:, None] != np.arange(len(obs))[None, :]
        bad = other & ((count % 2 == 1) | (nearest - r < buffer_m - 1e-9))
        ok &= ~bad.any(axis=1)
    free = world.clearance(w) > 0.0
    ok &= free
    if world.bound_edges.n_poly:
        assert world.bounds is not None
        bnd = world.bounds
        k = np.flatnonzero(ok)
        kk = np.repeat(k, len(bnd))
        d = _edge_distances_many(w[kk], np.tile(bnd, (len(k), 1)), np.tile(np.roll(bnd, -1, axis=0), (len(k), 1)))
        clear_b = d.reshape(len(k), len(bnd)).min(axis=1) - r >= buffer_m - 1e-9
        ok[k[~clear_b]] = False
    cand = w[ok].reshape(-1, 2)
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


def _edge_distances_many(p: FloatArray, a: FloatArray, b: FloatArray) -> FloatArray:
    """Row k: _edge_distances(p[k], ...) for the single edge a[k] -> b[k], with the same arithmetic."""
    d = b - a
    t = np.clip(np.einsum("ij,ij->i", p - a, d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-300), 0.0, 1.0)
    foot = a + t[:, None] * d
    return np.asarray(np.hypot(*(foot - p).T), dtype=float)
