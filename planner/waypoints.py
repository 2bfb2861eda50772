"""Waypoint library W (paper III-B): points off every convex obstacle corner, plus the goal. Pure."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from planner.geometry import stack_rings
from planner.world import World

FloatArray = NDArray[np.float64]


def convex_corners(poly: FloatArray) -> list[tuple[FloatArray, FloatArray]]:
    """(vertex, outward unit bisector) of every convex corner of a counter-clockwise polygon."""
    _, _, _, prv, nxt = stack_rings([poly])
    k, bis = _corners(poly, prv, nxt)
    return list(zip(poly[k], bis, strict=True))


def _corners(v: FloatArray, prv: NDArray[np.intp], nxt: NDArray[np.intp]) -> tuple[NDArray[np.intp], FloatArray]:
    """The convex corners among vertices v (rows) with ring neighbours prv, nxt: their indices and outward
    unit bisectors.  Left turns beyond 1e-12 (CCW polygons) with a bisector of norm >= 1e-12; the edges
    as unit vectors e / np.hypot(e), the bisector d1 - d2 over its np.hypot (element-wise, as on each
    corner's 2-vectors)."""
    e1 = v - v[prv]   # into each vertex
    e2 = v[nxt] - v   # out of it
    cross = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    k = np.flatnonzero(cross > 1e-12)  # reflex or straight corners are left out
    e1, e2 = e1[k], e2[k]
    d1 = e1 / np.hypot(e1[:, 0], e1[:, 1])[:, None]
    d2 = e2 / np.hypot(e2[:, 0], e2[:, 1])[:, None]
    bis = d1 - d2  # points out of the polygon at a convex corner
    norm = np.hypot(bis[:, 0], bis[:, 1])
    keep = norm >= 1e-12
    return k[keep], bis[keep] / norm[keep, None]


GOAL_RINGS = tuple(k / 20.0 for k in range(1, 20))   # goal_waypoint's candidate rings: 5 %, 10 %, ... 95 % of the radius
GOAL_RAYS = 32                                       # ... and points per ring
CLEARANCE_OVER_MARGIN = 2.0   # goal_waypoint: a metre of clearance is worth this many metres of margin inside the circle


def goal_waypoint(world: World) -> FloatArray:
    """The goal's waypoint (and the heuristic's goal node): its centre where the hull fits (static
    clearance > 0, the paper's case).

    A goal drawn on a quay or a breakwater has its centre in the C-space obstacle: a waypoint
    maneuver onto it could never be flown, and no path would reach the visibility graph's goal node.
    The waypoint is then the free point of the goal circle (rings at GOAL_RINGS of the radius,
    GOAL_RAYS points each from north clockwise; the first, nearest the centre, of equals) that
    maximises min(clearance, CLEARANCE_OVER_MARGIN * (radius - |p - centre|)): away from the obstacle,
    but far enough inside the circle that the vessel, arriving with its tracking error, is in it and
    the loop does not replan hops along the obstacle (a collision costs more than a replan, so the
    clearance counts double).  The centre itself when no point is free (the planner then reports an
    invalid goal).  Judged on World.fixed(): the static map and the parked (zero-velocity) moving obstacles.
    """
    world = world.fixed()
    g = world.goal
    centre = g.xy()
    if g.radius_m <= 0.0 or float(world.clearance(centre[None, :])[0]) > 0.0:
        return centre
    ang = np.tile(np.arange(GOAL_RAYS) * (2.0 * np.pi / GOAL_RAYS), len(GOAL_RINGS))
    rad = np.repeat(np.array(GOAL_RINGS) * g.radius_m, GOAL_RAYS)
    cand = np.stack([g.x_m + rad * np.cos(ang), g.y_m + rad * np.sin(ang)], axis=1)
    clear = world.clearance(cand)
    score = np.where(clear > 0.0, np.minimum(clear, CLEARANCE_OVER_MARGIN * (g.radius_m - rad)), -np.inf)
    k = int(np.argmax(score))
    return cand[k] if clear[k] > 0.0 else centre


def waypoint_library(world: World, buffer_m: float, goal_xy: FloatArray | None = None) -> FloatArray:
    """Waypoints `buffer_m` beyond the C-space boundary off each convex corner (on its outward
    bisector); the goal's (goal_waypoint, or `goal_xy` when the caller has it) is the last row.

    A waypoint is a point known to be safe (paper III-B): it is kept only if every *other*
    obstacle's C-space (and the bounds) is at least `buffer_m` away, so none sits in a gap
    narrower than the buffer.  All candidates are tested at once (the same arithmetic as one at a
    time: _edge_distances over every obstacle edge, the crossing-number test, World.clearance),
    against every obstacle edge (each obstacle's nearest edge and crossing count by reduceat; a
    candidate's own obstacle is left out).
    """
    goal = (goal_waypoint(world) if goal_xy is None else np.array(goal_xy, dtype=float))[None, :]
    world = world.static()  # waypoints belong to the map: moving obstacles do not remove them
    dist = world.footprint_radius_m + buffer_m
    r = world.footprint_radius_m
    obs = world.obstacles
    if not obs:
        return goal
    a, sizes, starts, prv, nxt = stack_rings(obs)   # every obstacle's vertices, with their ring neighbours
    k, bis = _corners(a, prv, nxt)
    if len(k) == 0:
        return goal
    w = a[k] + dist * bis
    own = np.repeat(np.arange(len(obs)), sizes)[k]
    ok = np.ones(len(w), dtype=bool)
    if len(obs) > 1:
        b = a[nxt]
        n_w, n_e = len(w), len(a)
        # every (candidate, obstacle edge): the edge's distance and its crossing-number step
        d = _edge_distances_many(np.repeat(w, n_e, axis=0), np.tile(a, (n_w, 1)), np.tile(b, (n_w, 1))).reshape(n_w, n_e)
        nearest = np.minimum.reduceat(d, starts, axis=1)
        x, y = w[:, 0:1], w[:, 1:2]
        x0, y0, x1, y1 = a[:, 0], a[:, 1], b[:, 0], b[:, 1]
        with np.errstate(divide="ignore", invalid="ignore"):
            flips = ((y0 > y) != (y1 > y)) & (x < x0 + (y - y0) * (x1 - x0) / (y1 - y0))
        count = np.add.reduceat(flips.view(np.int8), starts, axis=1, dtype=np.int64)
        other = own[:, None] != np.arange(len(obs))[None, :]
        bad = other & ((count % 2 == 1) | (nearest - r < buffer_m - 1e-9))
        ok &= ~bad.any(axis=1)
    k = np.flatnonzero(ok)
    if len(k):
        ok[k[~(world.clearance(w[k]) > 0.0)]] = False
    if world.bound_edges.n_poly:
        assert world.bounds is not None
        bnd = world.bounds
        k = np.flatnonzero(ok)
        kk = np.repeat(k, len(bnd))
        d = _edge_distances_many(w[kk], np.tile(bnd, (len(k), 1)), np.tile(np.roll(bnd, -1, axis=0), (len(k), 1)))
        clear_b = d.reshape(len(k), len(bnd)).min(axis=1) - r >= buffer_m - 1e-9
        ok[k[~clear_b]] = False
    cand = w[ok].reshape(-1, 2)
    return np.vstack([cand, goal])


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
