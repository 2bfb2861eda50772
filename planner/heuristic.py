"""A* heuristic (paper IV-C, eq 11): visibility graph over obstacle corners + Dijkstra from the goal. Pure.

h(x) = min over graph nodes n visible from x of (C(n) + |x - n|) / U_max, with C(n) the shortest
graph distance from n to the goal (the goal region's radius taken off), computed once per
(map, goal).  The graph lives on *inner* approximations of the C-space obstacles: each polygon
offset by the footprint radius with its convex corners bevelled (chords of the rounded corners),
which lies inside the true C-space obstacle, so any path the vessel can fly is a path around these
polygons and h never overestimates (admissible).  U_max is the fastest reference speed over
ground of any trim (sideslip included).  Bounds and moving obstacles are ignored (still admissible).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from planner.world import World

FloatArray = NDArray[np.float64]


def inner_cspace_polygon(poly: FloatArray, radius: float) -> FloatArray:
    """Polygon offset by `radius` with convex corners bevelled; contained in poly (+) disc(radius)."""
    if radius <= 0.0:
        return poly.copy()
    n = len(poly)
    out = []
    for i in range(n):
        p_prev, p, p_next = poly[i - 1], poly[i], poly[(i + 1) % n]
        e1 = p - p_prev
        e2 = p_next - p
        n1 = np.array([e1[1], -e1[0]]) / math.hypot(*e1)  # outward normal of a CCW polygon
        n2 = np.array([e2[1], -e2[0]]) / math.hypot(*e2)
        cross = e1[0] * e2[1] - e1[1] * e2[0]
        if cross > 1e-12:   # convex corner: the two offset edge ends (a chord of the rounded corner)
            out.append(p + radius * n1)
            out.append(p + radius * n2)
        else:               # reflex or flat corner: the vertex itself is inside the C-space obstacle
            out.append(p.copy())
    return np.array(out)


class Heuristic:
    """Visibility graph and Dijkstra distances for one (map, goal); `__call__` gives h in seconds."""

    def __init__(self, world: World, u_max: float) -> None:
        self.u_max = u_max
        r = world.footprint_radius_m
        self.polys = [inner_cspace_polygon(p, r) for p in world.obstacles]
        edges = [(p, np.roll(p, -1, axis=0)) for p in self.polys]
        self.lo = np.array([p.min(axis=0) for p in self.polys]).reshape(-1, 2)
        self.hi = np.array([p.max(axis=0) for p in self.polys]).reshape(-1, 2)
        self.ea = np.vstack([a for a, _ in edges]) if edges else np.zeros((0, 2))
        self.eb = np.vstack([b for _, b in edges]) if edges else np.zeros((0, 2))
        # rows for segments_clear's broadcasting: both edge ends [ea, eb], edge starts and edge vectors
        self._ends_x = np.concatenate([self.ea[:, 0], self.eb[:, 0]])[None, :]
        self._ends_y = np.concatenate([self.ea[:, 1], self.eb[:, 1]])[None, :]
        self._eax, self._eay = self.ea[:, 0][None, :], self.ea[:, 1][None, :]
        e = self.eb - self.ea
        self._ex, self._ey = e[:, 0][None, :], e[:, 1][None, :]
        # the same edges per polygon, padded with zero-length edges (never a proper crossing), for
        # segments_clear's pruned path
        m = max((len(p) for p in self.polys), default=1)
        pad_a = np.array([np.vstack([p, np.repeat(p[:1], m - len(p), axis=0)]) for p in self.polys]).reshape(-1, m, 2)
        pad_b = np.array([np.vstack([np.roll(p, -1, axis=0), np.repeat(p[:1], m - len(p), axis=0)])
                          for p in self.polys]).reshape(-1, m, 2)
        pad_e = pad_b - pad_a
        self._pad = tuple(np.ascontiguousarray(x) for x in (pad_a[..., 0], pad_a[..., 1], pad_b[..., 0], pad_b[..., 1],
                                                              pad_e[..., 0], pad_e[..., 1]))
        goal = world.goal.xy()
        # the goal centre is a proper graph node only outside every polygon; otherwise nothing "sees" it and
        # an infinite h says nothing about reachability (the goal region may still be partly free)
        self.goal_free = not any(_strictly_inside(goal, p) for p in self.polys)
        nodes = [goal] + [v for p in self.polys for v in p]
        self.nodes = np.array(nodes)
        self.goal_radius = world.goal.radius_m
        self.C = self._dijkstra()
        finite = np.isfinite(self.C)
        self._C_finite = self.C[finite]
        self._nodes_finite = self.nodes[finite]
        # small graphs: the nodes' side of every edge's line (segments_clear's c4 for segments ending on
        # the nodes), for distance's one-shot visibility test
        self._node_sides: tuple[NDArray[np.bool_], NDArray[np.bool_]] | None = None
        nf = self._nodes_finite
        if len(nf) * len(self.ea) <= 4096:
            c4 = self._ex * (nf[:, 1:2] - self._eay) - self._ey * (nf[:, 0:1] - self._eax)
            self._node_sides = (c4 > 1e-12, c4 < -1e-12)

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
        # against each edge's line (c3 for a, c4 for b)
        c12 = dx * (self._ends_y - ay) - dy * (self._ends_x - ax)
        q = np.concatenate([a, b])
        c34 = self._ex * (q[:, 1:2] - self._eay) - self._ey * (q[:, 0:1] - self._eax)
        eps = 1e-12
        pos12, neg12 = c12 > eps, c12 < -eps
        pos34, neg34 = c34 > eps, c34 < -eps
        proper = ((pos12[:, :n] & neg12[:, n:]) | (neg12[:, :n] & pos12[:, n:])) & \
                 ((pos34[:k] & neg34[k:]) | (neg34[:k] & pos34[k:]))
        return np.asarray(~proper.any(axis=1), dtype=bool)

    def _segments_clear_pruned(self, a: FloatArray, b: FloatArray) -> NDArray[np.bool_]:
        """segments_clear for many segments: the same test, only against the edges of polygons whose
        bounding box (widened by 1e-6) meets the segment's; a segment can only cross an edge inside both
        boxes."""
        tol = 1e-6
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        meets = (lo[:, None, 0] <= self.hi[None, :, 0] + tol) & (hi[:, None, 0] >= self.lo[None, :, 0] - tol) & \
                (lo[:, None, 1] <= self.hi[None, :, 1] + tol) & (hi[:, None, 1] >= self.lo[None, :, 1] - tol)
        seg, poly = np.nonzero(meets)
        ok = np.ones(len(a), dtype=bool)
        if len(seg) == 0:
            return ok
        ax, ay = a[seg, 0:1], a[seg, 1:2]
        bx, by = b[seg, 0:1], b[seg, 1:2]
        dx, dy = bx - ax, by - ay
        eax, eay, ebx, eby, ex, ey = (x[poly] for x in self._pad)
        c1 = dx * (eay - ay) - dy * (eax - ax)
        c2 = dx * (eby - ay) - dy * (ebx - ax)
        c3 = ex * (ay - eay) - ey * (ax - eax)
        c4 = ex * (by - eay) - ey * (bx - eax)
        eps = 1e-12
        proper = (((c1 > eps) & (c2 < -eps)) | ((c1 < -eps) & (c2 > eps))) & \
                 (((c3 > eps) & (c4 < -eps)) | ((c3 < -eps) & (c4 > eps)))
        ok[seg[proper.any(axis=1)]] = False
        return ok

    def _visibility_matrix(self) -> NDArray[np.bool_]:
        """vis[i, j]: graph nodes i and j see each other (vectorised proper-crossing test; pairs on one
        polygon are edges of it, or, for non-convex polygons, checked by interior sample points)."""
        n = len(self.nodes)
        owner = np.full(n, -1)
        k = 1
        for j, p in enumerate(self.polys):
            owner[k:k + len(p)] = j
            k += len(p)
        vis = np.zeros((n, n), dtype=bool)
        iu, ju = np.triu_indices(n, 1)
        for lo in range(0, len(iu), 4096):
            a_idx, b_idx = iu[lo:lo + 4096], ju[lo:lo + 4096]
            vis[a_idx, b_idx] = self.segments_clear(self.nodes[a_idx], self.nodes[b_idx])
        same = (owner[iu] == owner[ju]) & (owner[iu] >= 0)
        for i, j in zip(iu[same], ju[same], strict=True):
            if vis[i, j]:
                vis[i, j] = self.visible(self.nodes[i], self.nodes[j])
        return vis | vis.T

    def _dijkstra(self) -> FloatArray:
        n = len(self.nodes)
        vis = self._visibility_matrix()
        diff = self.nodes[:, None, :] - self.nodes[None, :, :]
        W = np.where(vis, np.hypot(diff[..., 0], diff[..., 1]), np.inf)
        C = np.full(n, math.inf)
        C[0] = 0.0
        done = np.zeros(n, dtype=bool)
        for _ in range(n):
            cand = np.where(done, np.inf, C)
            i = int(np.argmin(cand))
            if not math.isfinite(cand[i]):
                break
            done[i] = True
            C = np.minimum(C, C[i] + W[i])
        return C

    def distance(self, x: FloatArray) -> float:
        """Shortest distance from x to the goal region around the inner C-space polygons (eq 11).

        Candidates are taken in order of C(n) + |x - n| and tested for visibility in small batches
        (one vectorised crossing test each); the first visible one is the minimum.  x is a free point,
        not a polygon vertex, so a proper-crossing test decides visibility (a segment from outside
        can only enter a polygon by crossing its boundary)."""
        total = self._C_finite + np.hypot(self._nodes_finite[:, 0] - x[0], self._nodes_finite[:, 1] - x[1])
        if self._node_sides is not None:
            # small graph: every node at once (the minimum over the visible ones is the same)
            ok = self._visible_nodes(float(x[0]), float(x[1]))
            return max(0.0, float(total[ok].min()) - self.goal_radius) if ok.any() else math.inf
        order = np.argsort(total, kind="stable")
        start = 0
        batch = 8
        while start < len(order):
            idx = order[start:start + batch]
            ok = self.segments_clear(np.broadcast_to(x, (len(idx), 2)), self._nodes_finite[idx])
            hit = np.flatnonzero(ok)
            if hit.size:
                return max(0.0, float(total[idx[hit[0]]]) - self.goal_radius)
            start += batch
            batch *= 4
        return math.inf

    def _visible_nodes(self, x0: float, y0: float) -> NDArray[np.bool_]:
        """segments_clear from (x0, y0) to every finite graph node, with the nodes' sides precomputed."""
        assert self._node_sides is not None
        nf = self._nodes_finite
        if len(self.ea) == 0:
            return np.ones(len(nf), dtype=bool)
        n = len(self.ea)
        c12 = (nf[:, 0:1] - x0) * (self._ends_y - y0) - (nf[:, 1:2] - y0) * (self._ends_x - x0)
        c3 = self._ex * (y0 - self._eay) - self._ey * (x0 - self._eax)
        eps = 1e-12
        pos12, neg12 = c12 > eps, c12 < -eps
        pos4, neg4 = self._node_sides
        proper = ((pos12[:, :n] & neg12[:, n:]) | (neg12[:, :n] & pos12[:, n:])) & \
                 (((c3 > eps) & neg4) | ((c3 < -eps) & pos4))
        return np.asarray(~proper.any(axis=1), dtype=bool)

    def __call__(self, x: FloatArray) -> float:
        return self.distance(x) / self.u_max


def _strictly_inside(p: FloatArray, poly: FloatArray) -> bool:
    """Point strictly inside (not on the boundary of) a polygon."""
    x, y = float(p[0]), float(p[1])
    n = len(poly)
    inside = False
    for i in range(n):
        x0, y0 = poly[i]
        x1, y1 = poly[(i + 1) % n]
        # on the boundary?
        cross = (x1 - x0) * (y - y0) - (y1 - y0) * (x - x0)
        if abs(cross) < 1e-12 and min(x0, x1) - 1e-12 <= x <= max(x0, x1) + 1e-12 \
                and min(y0, y1) - 1e-12 <= y <= max(y0, y1) + 1e-12:
            return False
        if (y0 > y) != (y1 > y) and x < x0 + (y - y0) * (x1 - x0) / (y1 - y0):
            inside = not inside
    return inside
