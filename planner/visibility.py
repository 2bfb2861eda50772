"""Visibility graph over the inner C-space obstacles (paper IV-C): the polygons, their edges and which
node pairs see each other; the base of planner.heuristic.Heuristic (which adds the Dijkstra distances). Pure.

The graph lives on *inner* approximations of the C-space obstacles: each polygon offset by the
footprint radius with its convex corners bevelled (chords of the rounded corners), which lies inside
the true C-space obstacle, so every path the vessel can fly goes around these polygons.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from planner.geometry import odd_along, stack_rings
from planner.world import World

FloatArray = NDArray[np.float64]

_EPS = 1e-12        # segments_clear's sign threshold
_PAIR_CHUNK = 4096  # _visibility_matrix's pairs per segments_clear call


def inner_cspace_polygon(poly: FloatArray, radius: float) -> FloatArray:
    """Polygon offset by `radius` with convex corners bevelled; contained in poly (+) disc(radius).

    Scalar arithmetic (the same IEEE operations as on the 2-vectors: p + radius * n, n the edge's
    outward normal over math.hypot of the edge)."""
    if radius <= 0.0:
        return poly.copy()
    pts = poly.tolist()
    n = len(pts)
    hypot = math.hypot
    out: list[tuple[float, float]] = []
    for i in range(n):
        (x0, y0), (x, y), (x1, y1) = pts[i - 1], pts[i], pts[(i + 1) % n]
        e1x, e1y = x - x0, y - y0
        e2x, e2y = x1 - x, y1 - y
        if e1x * e2y - e1y * e2x > 1e-12:  # convex corner: the two offset edge ends (a chord of the rounded corner)
            h1, h2 = hypot(e1x, e1y), hypot(e2x, e2y)  # outward normals of a CCW polygon: (e_y, -e_x) / |e|
            out.append((x + radius * (e1y / h1), y + radius * (-e1x / h1)))
            out.append((x + radius * (e2y / h2), y + radius * (-e2x / h2)))
        else:               # reflex or flat corner: the vertex itself is inside the C-space obstacle
            out.append((x, y))
    return np.array(out)


class _PairTables(NamedTuple):
    """Heuristic._pair_tables: per polygon and per (node, polygon), for the node pairs' crossing tests."""

    vx: FloatArray               # (polygons, m + 1): padded vertices, the first once more at the end
    vy: FloatArray
    side: NDArray[np.int8]       # (nodes, polygons, m): the node's side of each padded edge's line
    centre: FloatArray           # (polygons, 2)
    rad: FloatArray              # (polygons,)
    x: FloatArray                # (nodes,): the nodes' coordinates
    y: FloatArray
    lo: FloatArray               # (polygons, 2): the boxes widened by 1e-6
    hi: FloatArray


class VisibilityGraph:
    """The inner C-space polygons of one (map, goal), their edges in the layouts the crossing tests use,
    the graph nodes (goal centre first, then every polygon vertex) and the tests of which pairs see
    each other (Heuristic._dijkstra asks them for the pairs it needs)."""

    def __init__(self, world: World) -> None:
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
        goal = world.goal.xy()
        # the goal centre is a proper graph node only outside every polygon; otherwise nothing "sees" it and
        # an infinite h says nothing about reachability (the goal region may still be partly free)
        # (a polygon whose y-range does not hold the goal has no crossing of its ray: not inside)
        self.goal_free = not any(_strictly_inside(goal, p) for p, lo, hi in zip(self.polys, self.lo[:, 1], self.hi[:, 1],
                                                                                 strict=True) if lo <= goal[1] < hi)
        self.nodes = np.vstack([goal[None, :], verts])
        self.goal_radius = world.goal.radius_m
        self._owner_of: NDArray[np.int_] | None = None
        self._tables: _PairTables | None = None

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

    def _visibility_matrix(self) -> NDArray[np.bool_]:
        """vis[i, j]: graph nodes i and j see each other: segments_clear over the node pairs (taken in
        chunks of 4096, as the pairs of one chunk share its edge pruning), and for pairs on one polygon
        also visible() (diagonals and collinear vertices: interior sample points).

        Every pair through _pairs_visible (the Dijkstra distances need only some of them)."""
        n = len(self.nodes)
        iu, ju = np.triu_indices(n, 1)
        clear = np.ones(len(iu), dtype=bool)
        step = 4 * _PAIR_CHUNK
        for lo in range(0, len(iu), step):
            clear[lo:lo + step] = self._pairs_visible(iu[lo:lo + step], ju[lo:lo + step])
        vis = np.zeros((n, n), dtype=bool)
        vis[iu, ju] = clear
        return vis | vis.T

    def _owner(self) -> NDArray[np.int_]:
        """The polygon of each graph node (-1: the goal)."""
        if self._owner_of is None:
            owner = np.full(len(self.nodes), -1)
            k = 1
            for j, p in enumerate(self.polys):
                owner[k:k + len(p)] = j
                k += len(p)
            self._owner_of = owner
        return self._owner_of

    def _pairs_visible(self, i: NDArray[np.intp], j: NDArray[np.intp]) -> NDArray[np.bool_]:
        """_visibility_matrix()[i, j] for node pairs i < j, any subset of the pairs in any order.

        The pair's place in the upper triangle (row-major, as np.triu_indices) names its chunk of 4096
        and so whether it is tested against every edge (a chunk of c pairs with c * edges <= 4096:
        segments_clear's unpruned path) or only against polygons whose box meets its own; the fast
        test (_pairs_clear) first against the pair's own polygons, then the other polygons its line
        passes near; pairs on one polygon also visible()'s sample points (_visible_many)."""
        clear = np.ones(len(i), dtype=bool)
        if len(i) == 0 or len(self.ea) == 0:
            return clear
        n = len(self.nodes)
        total = n * (n - 1) // 2
        idx = i * (2 * n - i - 1) // 2 + (j - i - 1)
        c0 = idx - idx % _PAIR_CHUNK
        every_edge = np.minimum(_PAIR_CHUNK, total - c0) * len(self.ea) <= 4096
        owner = self._owner()
        clear = self._pairs_clear(i, j, owner, every_edge, self._table())
        same = np.flatnonzero((owner[i] == owner[j]) & (owner[i] >= 0) & clear)
        clear[same] = self._visible_many(i[same], j[same], every_edge[same])
        return clear

    def _pair_tables(self) -> _PairTables:
        """Per polygon its padded vertices with the first once more at the end (segments_clear's edge
        ends), its box centre and a radius about it, and its box widened by 1e-6; per (node, polygon)
        which side of each padded edge's line the node is on (segments_clear's c3 / c4 with the node as
        the segment end: 1 above eps, -1 below -eps, else 0)."""
        eax, eay, _, _, ex, ey = self._pad
        vx, vy = np.hstack([eax, eax[:, :1]]), np.hstack([eay, eay[:, :1]])
        x, y = np.ascontiguousarray(self.nodes[:, 0]), np.ascontiguousarray(self.nodes[:, 1])
        nx, ny = x[:, None, None], y[:, None, None]
        side = ex[None] * (ny - eay[None]) - ey[None] * (nx - eax[None])
        sign = (side > _EPS).view(np.int8) - (side < -_EPS).view(np.int8)
        centre = 0.5 * (self.lo + self.hi)
        rad = np.array([float(np.hypot(p[:, 0] - c[0], p[:, 1] - c[1]).max())
                        for p, c in zip(self.polys, centre, strict=True)])
        tol = 1e-6
        return _PairTables(vx, vy, sign, centre, rad, x, y, self.lo - tol, self.hi + tol)

    def _pairs_clear(self, iu: NDArray[np.intp], ju: NDArray[np.intp], owner: NDArray[np.int_],
                     every_edge: NDArray[np.bool_], tables: _PairTables) -> NDArray[np.bool_]:
        """segments_clear(nodes[iu], nodes[ju]) as _visibility_matrix's chunks of 4096 pairs compute it:
        no proper crossing with an edge of a polygon whose box meets the pair's box (every polygon for
        the pairs flagged `every_edge`: those of a chunk of c pairs with c * edges <= 4096).

        The same test per (pair, polygon), in an order that settles most pairs early: the pair's own
        polygons first (a segment from a vertex into its polygon crosses an edge of it; the box always
        meets), then for the pairs still clear the other polygons, leaving out those whose vertices the
        pair's line has all on one side by a margin far beyond rounding (then every c1, c2 of their
        edges has the same sign, beyond eps: no proper crossing: _near)."""
        ok = np.ones(len(iu), dtype=bool)
        # own polygons: of the first node, then of the second (for the pairs the first left clear)
        for first in (True, False):
            own = owner[iu] if first else owner[ju]
            cand = np.flatnonzero(ok & (own >= 0)) if first else np.flatnonzero(ok & (own >= 0) & (own != owner[iu]))
            ok[cand[self._crosses(iu[cand], ju[cand], own[cand], tables)]] = False
        act = np.flatnonzero(ok)
        if len(act) == 0:
            return ok
        ia, ja = iu[act], ju[act]
        meets = self._boxes_meet(ia, ja, tables)
        # the reference's chunks that test every edge (segments_clear's unpruned path)
        meets[every_edge[act]] = True
        rows = np.arange(len(act))
        for own in (owner[ia], owner[ja]):
            has = own >= 0
            meets[rows[has], own[has]] = False  # tested above
        r, p = np.nonzero(meets)
        near = self._near(ia[r], ja[r], p, tables)
        hit = self._crosses(ia[r[near]], ja[r[near]], p[near], tables)
        ok[act[r[near[hit]]]] = False
        return ok

    def _boxes_meet(self, i: NDArray[np.intp], j: NDArray[np.intp], t: _PairTables) -> NDArray[np.bool_]:
        """(pairs, polygons): the box of nodes i, j meets the polygon's box widened by 1e-6 (the
        pruning of _segments_clear_pruned)."""
        ax, ay, bx, by = t.x[i], t.y[i], t.x[j], t.y[j]
        lox, hix = np.minimum(ax, bx)[:, None], np.maximum(ax, bx)[:, None]
        loy, hiy = np.minimum(ay, by)[:, None], np.maximum(ay, by)[:, None]
        return np.asarray((lox <= t.hi[:, 0]) & (hix >= t.lo[:, 0]) & (loy <= t.hi[:, 1]) & (hiy >= t.lo[:, 1]), dtype=bool)

    def _near(self, i: NDArray[np.intp], j: NDArray[np.intp], p: NDArray[np.intp], t: _PairTables) -> NDArray[np.intp]:
        """The k for which the line through nodes i[k], j[k] may pass through polygon p[k]: all others have
        every vertex on one side of the line by a margin far beyond rounding (the line's distance from
        the polygon's box centre exceeds the radius about it), so every c1, c2 of their edges has the
        same sign, beyond eps: no proper crossing.  (|d| as sqrt(dx^2 + dy^2): within the margin.)"""
        ax, ay = t.x[i], t.y[i]
        dx, dy = t.x[j] - ax, t.y[j] - ay
        gx, gy = t.centre[p, 0] - ax, t.centre[p, 1] - ay
        g = dx * gy - dy * gx
        adx, ady = np.abs(dx), np.abs(dy)
        rad = t.rad[p]
        reach = np.sqrt(dx * dx + dy * dy) * rad * (1.0 + 1e-9) + \
            1e-9 * ((adx + ady) * (np.abs(gx) + np.abs(gy) + rad) + 1.0)
        return np.flatnonzero(np.abs(g) <= reach)

    def _crosses(self, i: NDArray[np.intp], j: NDArray[np.intp], p: NDArray[np.int_], t: _PairTables) -> NDArray[np.bool_]:
        """Segment nodes[i] -> nodes[j] properly crosses an edge of polygon p (segments_clear's test:
        c1, c2 are the pair's line at the edge's two ends, c3, c4 the edge's line at the nodes; as signs
        beyond eps, a product -1 is a strict crossing)."""
        if len(i) == 0:
            return np.zeros(0, dtype=bool)
        ax, ay = t.x[i][:, None], t.y[i][:, None]
        dx, dy = t.x[j][:, None] - ax, t.y[j][:, None] - ay
        c = dx * (t.vy[p] - ay) - dy * (t.vx[p] - ax)  # c1 of every padded edge (and c2: the next column)
        sign = (c > _EPS).view(np.int8) - (c < -_EPS).view(np.int8)
        s12 = sign[:, :-1] * sign[:, 1:]
        s34 = t.side[i, p] * t.side[j, p]
        return np.asarray((s12 + s34 == -2).any(axis=1), dtype=bool)

    def _visible_many(self, i: NDArray[np.intp], j: NDArray[np.intp], every_edge: NDArray[np.bool_]) -> NDArray[np.bool_]:
        """[visible(nodes[i[k]], nodes[j[k]]) for k] for pairs _pairs_clear found clear, vectorised with the
        same arithmetic: no sample point (a + s d, s = 0.5, 0.25, 0.75) strictly inside a polygon whose box
        holds it, and no proper crossing of any edge.  For a convex polygon's diagonal the midpoint
        settles it.  Of the crossings only those with polygons _pairs_clear left out are still open:
        polygons whose box does not meet the pair's (unless `every_edge`), and of those only the ones
        the pair's line passes near (_near)."""
        ok = np.ones(len(i), dtype=bool)
        if len(self.ea) == 0 or len(i) == 0:
            return ok
        a, b = self.nodes[i], self.nodes[j]
        d = b - a
        # a pair of neighbours on its polygon runs along the edge between them (its padded column): a sample
        # point _strictly_inside finds on that edge is not strictly inside (whatever the other edges)
        own = self._owner()[i]
        size = np.array([len(p) for p in self.polys])[own]
        first = np.array([0] + [len(p) for p in self.polys]).cumsum()[own] + 1
        ci, cj = i - first, j - first
        col = np.where((ci + 1) % size == cj, ci, np.where((cj + 1) % size == ci, cj, -1))
        eax, eay, ebx, eby, _, _ = self._pad
        lox, hix, loy, hiy = self.lo[:, 0], self.hi[:, 0], self.lo[:, 1], self.hi[:, 1]
        for s in (0.5, 0.25, 0.75):
            k = np.flatnonzero(ok)
            m = a[k] + s * d[k]
            mx, my = m[:, 0:1], m[:, 1:2]
            pt, poly = np.nonzero((lox <= mx) & (mx <= hix) & (loy <= my) & (my <= hiy))
            e = col[k[pt]]
            along = np.flatnonzero((poly == own[k[pt]]) & (e >= 0))
            if len(along):
                q, e = poly[along], e[along]
                x0, y0, x1, y1 = eax[q, e], eay[q, e], ebx[q, e], eby[q, e]
                x, y = m[pt[along], 0], m[pt[along], 1]
                cross = (x1 - x0) * (y - y0) - (y1 - y0) * (x - x0)
                on_edge = (np.abs(cross) < 1e-12) & (np.minimum(x0, x1) - 1e-12 <= x) & (x <= np.maximum(x0, x1) + 1e-12) & \
                          (np.minimum(y0, y1) - 1e-12 <= y) & (y <= np.maximum(y0, y1) + 1e-12)
                rest = np.ones(len(pt), dtype=bool)
                rest[along[on_edge]] = False
                pt, poly = pt[rest], poly[rest]
            inside = self._strictly_inside_many(m[pt], poly)
            ok[k[pt[inside]]] = False
        k = np.flatnonzero(ok & ~every_edge)
        if len(k):
            assert self._tables is not None
            r, p = np.nonzero(~self._boxes_meet(i[k], j[k], self._tables))
            near = self._near(i[k[r]], j[k[r]], p, self._tables)
            hit = self._crosses(i[k[r[near]]], j[k[r[near]]], p[near], self._tables)
            ok[k[r[near[hit]]]] = False
        return ok

    def _strictly_inside_many(self, pts: FloatArray, poly: NDArray[np.intp]) -> NDArray[np.bool_]:
        """[_strictly_inside(pts[k], polys[poly[k]]) for k], vectorised with the same arithmetic."""
        if len(pts) == 0:
            return np.zeros(0, dtype=bool)
        eax, eay, ebx, eby, _, _ = self._pad
        real = self._pad_real[poly]
        x0, y0, x1, y1 = eax[poly], eay[poly], ebx[poly], eby[poly]
        x, y = pts[:, 0:1], pts[:, 1:2]
        cross = (x1 - x0) * (y - y0) - (y1 - y0) * (x - x0)
        on_edge = (np.abs(cross) < 1e-12) & (np.minimum(x0, x1) - 1e-12 <= x) & (x <= np.maximum(x0, x1) + 1e-12) & \
                  (np.minimum(y0, y1) - 1e-12 <= y) & (y <= np.maximum(y0, y1) + 1e-12)
        with np.errstate(divide="ignore", invalid="ignore"):
            left = x < x0 + (y - y0) * (x1 - x0) / (y1 - y0)
        flips = ((y0 > y) != (y1 > y)) & left & real
        return np.asarray(~(on_edge & real).any(axis=1) & odd_along(flips, 1), dtype=bool)

    def _table(self) -> _PairTables:
        if self._tables is None:
            self._tables = self._pair_tables()
        return self._tables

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
