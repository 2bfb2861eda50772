"""Visibility graph over the inner C-space obstacles (paper IV-C): the polygons, their edges and which
node pairs see each other; the base of planner.heuristic.Heuristic (which adds the Dijkstra distances). Pure.

The graph lives on *inner* approximations of the C-space obstacles (planner.inner_cspace): each polygon
offset by the footprint radius with its convex corners bevelled (chords of the rounded corners), which
lies inside the true C-space obstacle, so every path the vessel can fly goes around these polygons.

Here: the graph's nodes and edge layouts and the tests of single segments (visible, segments_clear).
The batched tests of node pairs that the Dijkstra distances ask are planner.visibility_pairs
(PairVisibility, which VisibilityGraph inherits).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from planner.geometry import stack_rings
from planner.inner_cspace import _EPS, _strictly_inside, inner_cspace_polygon
from planner.visibility_pairs import _PAIR_CHUNK, PairVisibility, _PairTables
from planner.waypoints import goal_waypoint
from planner.world import World

FloatArray = NDArray[np.float64]

# the names this module held before inner_cspace and visibility_pairs were split off stay importable here
__all__ = ["FloatArray", "PairVisibility", "VisibilityGraph", "inner_cspace_polygon",
           "_EPS", "_PAIR_CHUNK", "_PairTables", "_strictly_inside"]


class VisibilityGraph(PairVisibility):
    """The inner C-space polygons of one (map, goal), their edges in the layouts the crossing tests use,
    the graph nodes (goal centre first, then every polygon vertex) and the tests of which pairs see
    each other (Heuristic._dijkstra asks them for the pairs it needs)."""

    def __init__(self, world: World, goal_node: FloatArray | None = None) -> None:
        r = world.footprint_radius_m
        self.polys = [inner_cspace_polygon(p, r) for p in world.obstacles]
        verts, sizes, starts, _, nxt = stack_rings(self.polys)   # each vertex's successor on its polygon
        self.lo = np.minimum.reduceat(verts, starts, axis=0) if len(sizes) else np.zeros((0, 2))
        self.hi = np.maximum.reduceat(verts, starts, axis=0) if len(sizes) else np.zeros((0, 2))
        self.ea = verts
        self.eb = verts[nxt]
        # rows for segments_clear's broadcasting: both edge ends [ea, eb], edge starts and edge vectors
        self._ends_x = np.concatenate([self.ea[:, 0], self.eb[:, 0]])[None, :]
        self._ends_y = np.concatenate([self.ea[:, 1], self.eb[:, 1]])[None, :]
        self._eax, self._eay = self.ea[:, 0][None, :], self.ea[:, 1][None, :]
        e = self.eb - self.ea
        self._ex, self._ey = e[:, 0][None, :], e[:, 1][None, :]
        # the same edges per polygon, padded with zero-length edges at the first vertex (never a proper
        # crossing), for segments_clear's pruned path
        m = int(sizes.max()) if len(sizes) else 1
        col = np.arange(m)[None, :]
        self._pad_real = col < sizes[:, None]
        ia = np.where(self._pad_real, starts[:, None] + col, starts[:, None])
        ib = np.where(self._pad_real, nxt[np.minimum(ia, max(len(verts) - 1, 0))], starts[:, None])
        pad_a, pad_b = verts[ia], verts[ib]
        pad_e = pad_b - pad_a
        self._pad = tuple(np.ascontiguousarray(x) for x in (pad_a[..., 0], pad_a[..., 1], pad_b[..., 0], pad_b[..., 1],
                                                              pad_e[..., 0], pad_e[..., 1]))
        # the goal node: the goal's waypoint (planner.waypoints.goal_waypoint), its centre unless that lies in
        # a C-space obstacle, else the freest point of the goal circle; the circle lies within goal_radius
        # of it (a path into the circle reaches the node at most that much later, as a path to the centre
        # enters the circle a radius earlier, where the circle is free); `goal_node` is it when the caller has it
        goal = goal_waypoint(world) if goal_node is None else goal_node
        self.goal_radius = world.goal.radius_m + float(np.hypot(goal[0] - world.goal.x_m, goal[1] - world.goal.y_m))
        # the goal node is a proper graph node only outside every polygon; otherwise nothing "sees" it and
        # an infinite h says nothing about reachability (no point of the goal circle is free: invalid goal)
        # (a polygon whose y-range does not hold the goal has no crossing of its ray: not inside)
        self.goal_free = not any(_strictly_inside(goal, p) for p, lo, hi in zip(self.polys, self.lo[:, 1], self.hi[:, 1],
                                                                                 strict=True) if lo <= goal[1] < hi)
        self.nodes = np.vstack([goal[None, :], verts])
        self._owner_of = None           # PairVisibility's caches, built on first use
        self._tables = None

    def visible(self, a: FloatArray, b: FloatArray) -> bool:
        """The open segment ab crosses no polygon interior (touching vertices and edges is allowed)."""
        if len(self.ea) == 0:
            return True
        d = b - a
        c1 = d[0] * (self.ea[:, 1] - a[1]) - d[1] * (self.ea[:, 0] - a[0])
        c2 = d[0] * (self.eb[:, 1] - a[1]) - d[1] * (self.eb[:, 0] - a[0])
        e = self.eb - self.ea
        c3 = e[:, 0] * (a[1] - self.ea[:, 1]) - e[:, 1] * (a[0] - self.ea[:, 0])
        c4 = e[:, 0] * (b[1] - self.ea[:, 1]) - e[:, 1] * (b[0] - self.ea[:, 0])
        eps = 1e-12
        proper = (((c1 > eps) & (c2 < -eps)) | ((c1 < -eps) & (c2 > eps))) & \
                 (((c3 > eps) & (c4 < -eps)) | ((c3 < -eps) & (c4 > eps)))
        if proper.any():
            return False
        # a segment between vertices of one polygon may run through its interior without a proper
        # crossing (a diagonal), or along collinear vertices: test sample points strictly inside
        for s in (0.5, 0.25, 0.75):
            m = a + s * d
            cand = np.flatnonzero(np.all((self.lo <= m) & (m <= self.hi), axis=1))
            for j in cand:
                if _strictly_inside(m, self.polys[j]):
                    return False
        return True

    def segments_clear(self, a: FloatArray, b: FloatArray) -> NDArray[np.bool_]:
        """For segments a[k] -> b[k] (k, 2): no proper crossing of any inner C-space polygon edge.

        A segment that fails certainly collides (the inner polygons lie inside the C-space
        obstacles), so this is a safe pre-filter for waypoint legs; passing it proves nothing.
        """
        if len(self.ea) == 0 or len(a) == 0:
            return np.ones(len(a), dtype=bool)
        k, n = len(a), len(self.ea)
        if k * n > 4096:
            return self._segments_clear_pruned(a, b)
        ax, ay = a[:, 0:1], a[:, 1:2]
        dx, dy = b[:, 0:1] - ax, b[:, 1:2] - ay
        # the edge ends against the segment's line (both ends at once: c1 | c2), then the segment's ends
        # against each edge's line (c3 for a, c4 for b); as signs beyond eps, a product -1 is strict
        c12 = dx * (self._ends_y - ay) - dy * (self._ends_x - ax)
        q = np.concatenate([a, b])
        c34 = self._ex * (q[:, 1:2] - self._eay) - self._ey * (q[:, 0:1] - self._eax)
        s12 = (c12 > _EPS).view(np.int8) - (c12 < -_EPS).view(np.int8)
        s34 = (c34 > _EPS).view(np.int8) - (c34 < -_EPS).view(np.int8)
        proper = s12[:, :n] * s12[:, n:] + s34[:k] * s34[k:] == -2
        return np.asarray(~proper.any(axis=1), dtype=bool)

    def _segments_clear_pruned(self, a: FloatArray, b: FloatArray) -> NDArray[np.bool_]:
        """segments_clear for many segments: the same test, only against the edges of polygons whose
        bounding box (widened by 1e-6) meets the segment's; a segment can only cross an edge inside both
        boxes.  (c1, c2 of all of a polygon's padded edges from its vertex columns, as _crosses.)"""
        t = self._table()
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        seg, poly = np.nonzero((lo[:, 0:1] <= t.hi[:, 0]) & (hi[:, 0:1] >= t.lo[:, 0]) &
                               (lo[:, 1:2] <= t.hi[:, 1]) & (hi[:, 1:2] >= t.lo[:, 1]))
        ok = np.ones(len(a), dtype=bool)
        if len(seg) == 0:
            return ok
        ax, ay = a[seg, 0:1], a[seg, 1:2]
        bx, by = b[seg, 0:1], b[seg, 1:2]
        dx, dy = bx - ax, by - ay
        eax, eay, _, _, ex, ey = self._pad
        eax, eay, ex, ey = eax[poly], eay[poly], ex[poly], ey[poly]
        c12 = dx * (t.vy[poly] - ay) - dy * (t.vx[poly] - ax)
        c3 = ex * (ay - eay) - ey * (ax - eax)
        c4 = ex * (by - eay) - ey * (bx - eax)
        s12 = (c12 > _EPS).view(np.int8) - (c12 < -_EPS).view(np.int8)
        s3 = (c3 > _EPS).view(np.int8) - (c3 < -_EPS).view(np.int8)
        s4 = (c4 > _EPS).view(np.int8) - (c4 < -_EPS).view(np.int8)
        proper = s12[:, :-1] * s12[:, 1:] + s3 * s4 == -2
        ok[seg[proper.any(axis=1)]] = False
        return ok
