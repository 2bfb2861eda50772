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
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra as csgraph_dijkstra

from planner.world import World

FloatArray = NDArray[np.float64]

_EPS = 1e-12        # segments_clear's sign threshold
_PAIR_CHUNK = 4096  # _visibility_matrix's pairs per segments_clear call
_ALL_PAIRS = 1024   # _dijkstra tests every pair of a graph with at most this many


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


class Heuristic:
    """Visibility graph and Dijkstra distances for one (map, goal); `__call__` gives h in seconds."""

    def __init__(self, world: World, u_max: float) -> None:
        self.u_max = u_max
        r = world.footprint_radius_m
        self.polys = [inner_cspace_polygon(p, r) for p in world.obstacles]
        sizes = np.array([len(p) for p in self.polys], dtype=np.int64)
        starts = np.cumsum(sizes) - sizes
        verts = np.concatenate(self.polys) if self.polys else np.zeros((0, 2))
        # each vertex's successor on its polygon (np.roll(p, -1) of each polygon)
        nxt = np.arange(len(verts)) + 1
        if len(sizes):
            nxt[starts + sizes - 1] = starts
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
        self.C = self._dijkstra()
        finite = np.isfinite(self.C)
        self._C_finite = self.C[finite]
        self._nodes_finite = self.nodes[finite]
        self._finite_index = np.flatnonzero(finite)
        # small graphs: the nodes' side of every edge's line (segments_clear's c4 for segments ending on
        # the nodes), for distance's one-shot visibility test
        self._node_sides: NDArray[np.int8] | None = None  # 1 above eps, -1 below -eps, else 0
        nf = self._nodes_finite
        if len(nf) * len(self.ea) <= 4096:
            c4 = self._ex * (nf[:, 1:2] - self._eay) - self._ey * (nf[:, 0:1] - self._eax)
            self._node_sides = (c4 > _EPS).view(np.int8) - (c4 < -_EPS).view(np.int8)
            # _sees' tables as lists: per polygon its vertices, edge vectors and first edge; the node sides
            rings: list[tuple[list[float], list[float], list[float], list[float], int]] = []
            k = 0
            for poly in self.polys:
                m = len(poly)
                rings.append((poly[:, 0].tolist(), poly[:, 1].tolist(), e[k:k + m, 0].tolist(), e[k:k + m, 1].tolist(), k))
                k += m
            self._small = (rings, self._node_sides.tolist(), nf[:, 0].tolist(), nf[:, 1].tolist())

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
        return np.asarray(~(on_edge & real).any(axis=1) & (np.count_nonzero(flips, axis=1) % 2 == 1), dtype=bool)

    def _dijkstra(self) -> FloatArray:
        """C(n): shortest graph distance from the goal (node 0) to every node, as Dijkstra over the full
        visibility matrix computes it (C[j] = min over visible i of C[i] + |n_i - n_j|, in floating point:
        the least left-to-right sum over graph paths from the goal), testing only the pairs it needs.

        On larger graphs the pairs tangent at both ends (neither end's polygon neighbours on opposite
        sides of the pair's line: the edges of shortest paths) are tested first (on small graphs every
        pair) and Dijkstra runs on the visible ones.  Then every untested pair that would lower a
        distance, C[i] + |n_i - n_j| < C[j] either way round, is tested and Dijkstra runs again, until
        there is none.  Then no untested pair can lower any distance, so the distances are those of the
        full matrix (along a shortest full-matrix path each step's distance is at most its value there,
        whether the step was tested or not: by induction, as sums round monotonically)."""
        n = len(self.nodes)
        if n == 1:
            return np.zeros(1)
        iu, ju = np.triu_indices(n, 1)
        x, y = np.ascontiguousarray(self.nodes[:, 0]), np.ascontiguousarray(self.nodes[:, 1])
        dx, dy = x[iu] - x[ju], y[iu] - y[ju]
        if len(iu) <= _ALL_PAIRS:
            sel = np.arange(len(iu))
        else:
            # each node's polygon neighbours relative to it (the goal: none, tangent to every pair); only a
            # choice of pairs to start with, so in single precision
            sizes = np.array([len(p) for p in self.polys])
            first = 1 + np.cumsum(sizes) - sizes
            prv, nxt = np.arange(n) - 1, np.arange(n) + 1
            prv[0] = nxt[0] = 0
            prv[first] = first + sizes - 1
            nxt[first + sizes - 1] = first
            x32, y32 = x.astype(np.float32), y.astype(np.float32)
            px, py = (x32[prv] - x32)[:, None], (y32[prv] - y32)[:, None]
            qx, qy = (x32[nxt] - x32)[:, None], (y32[nxt] - y32)[:, None]
            ex, ey = x32[None, :] - x32[:, None], y32[None, :] - y32[:, None]
            at_row = (ex * py - ey * px) * (ex * qy - ey * qx) >= 0.0  # tangent at the row's node
            sel = np.flatnonzero((at_row & at_row.T).ravel()[iu * n + ju])
        # the full matrix's weights |n_i - n_j| (np.hypot, even in the difference) where needed; a
        # lower bound elsewhere
        approx = np.sqrt(dx * dx + dy * dy)
        tested = np.zeros(len(iu), dtype=bool)
        seen: list[NDArray[np.intp]] = []   # the visible pairs found so far, and their lengths
        lengths: list[FloatArray] = []
        C = np.zeros(0)
        while True:
            vis = sel[self._pairs_visible(iu[sel], ju[sel])]
            tested[sel] = True
            if len(vis) or len(C) == 0:  # else the distances stay, and every pair that could lower one is tested
                seen.append(vis)
                lengths.append(np.hypot(dx[vis], dy[vis]))
                found = np.concatenate(seen)
                C = self._graph_distances(iu[found], ju[found], np.concatenate(lengths), n)
            sel = self._lowering(C[iu], C[ju], approx, tested)
            if len(sel):
                w = np.hypot(dx[sel], dy[sel])
                ci, cj = C[iu[sel]], C[ju[sel]]
                sel = sel[(ci + w < cj) | (cj + w < ci)]
            if len(sel) == 0:
                return C

    @staticmethod
    def _lowering(ci: FloatArray, cj: FloatArray, approx: FloatArray, tested: NDArray[np.bool_]) -> NDArray[np.intp]:
        """The untested pairs k for which ci + w < cj or cj + w < ci may hold, w = np.hypot of the pair's
        difference: approx = sqrt(dx^2 + dy^2) is within 3 ulp of w (or below it, on underflow), so
        (ci + approx) (1 - 1e-9) >= cj proves ci + w >= cj in floating point (all terms >= 0)."""
        keep = 1.0 - 1e-9
        return np.flatnonzero((((ci + approx) * keep < cj) | ((cj + approx) * keep < ci) | ~np.isfinite(approx)) & ~tested)

    @staticmethod
    def _graph_distances(i: NDArray[np.intp], j: NDArray[np.intp], w: FloatArray, n: int) -> FloatArray:
        """Dijkstra from node 0 over the undirected edges (i, j) of length w (zero lengths kept)."""
        rows, cols, data = np.concatenate([i, j]), np.concatenate([j, i]), np.concatenate([w, w])
        order = np.argsort(rows * n + cols)
        indptr = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(np.bincount(rows, minlength=n), out=indptr[1:])
        graph = csr_matrix((data[order], cols[order], indptr), shape=(n, n))
        return np.asarray(csgraph_dijkstra(graph, directed=True, indices=0), dtype=float)

    def distance(self, x: FloatArray) -> float:
        """Shortest distance from x to the goal region around the inner C-space polygons (eq 11).

        Candidates are taken in order of C(n) + |x - n| and tested for visibility in small batches
        (one vectorised crossing test each); the first visible one is the minimum.  x is a free point,
        not a polygon vertex, so a proper-crossing test decides visibility (a segment from outside
        can only enter a polygon by crossing its boundary)."""
        total = self._C_finite + np.hypot(self._nodes_finite[:, 0] - x[0], self._nodes_finite[:, 1] - x[1])
        if self._node_sides is not None:
            if len(total) == 0:
                return math.inf
            # small graph: the nearest candidate alone (usually visible: then it is the minimum), else every
            # node at once (the minimum over the visible ones is the same)
            x0, y0 = float(x[0]), float(x[1])
            q = int(np.argmin(total))
            if self._sees(x0, y0, q):
                return max(0.0, float(total[q]) - self.goal_radius)
            ok = self._visible_nodes(x0, y0)
            return max(0.0, float(total[ok].min()) - self.goal_radius) if ok.any() else math.inf
        order = np.argsort(total, kind="stable")
        if len(order) == 0:
            return math.inf
        if len(self.ea) == 0:
            return max(0.0, float(total[order[0]]) - self.goal_radius)
        # the batches of 8, 32, 128, ... of segments_clear(x, nodes), each with its pruning (every edge for
        # a batch of c with c * edges <= 4096): _clear_from, the same answers
        x0, y0 = float(x[0]), float(x[1])
        t = self._table()
        eax, eay, _, _, ex, ey = self._pad
        c3 = ex * (y0 - eay) - ey * (x0 - eax)  # x's side of every padded edge's line (segments_clear's c3)
        side = (c3 > _EPS).view(np.int8) - (c3 < -_EPS).view(np.int8)
        gx, gy = t.centre[:, 0] - x0, t.centre[:, 1] - y0
        query = (x0, y0, side, gx, gy, np.abs(gx) + np.abs(gy) + t.rad)
        n_edges = len(self.ea)
        start = 0
        batch = 8
        while start < len(order):
            idx = order[start:start + batch]
            ok = self._clear_from(query, self._finite_index[idx], len(idx) * n_edges <= 4096, t)
            hit = np.flatnonzero(ok)
            if hit.size:
                return max(0.0, float(total[idx[hit[0]]]) - self.goal_radius)
            start += batch
            batch *= 4
        return math.inf

    def _clear_from(self, query: tuple[float, float, NDArray[np.int8], FloatArray, FloatArray, FloatArray],
                    nodes: NDArray[np.intp], every_edge: bool, t: _PairTables) -> NDArray[np.bool_]:
        """segments_clear from the query point (x0, y0) to self.nodes[nodes], each segment as its call
        tests it: no proper crossing with an edge of any polygon (every_edge: the unpruned path) or of a
        polygon whose box meets the segment's (the pruned path); polygons the segment's line passes far
        from are left out (_near's margin), the others tested per padded edge (_crosses' arithmetic).
        `query`: (x0, y0), its sides of the padded edges' lines, the box centres relative to it (gx, gy)
        and |gx| + |gy| + radius."""
        x0, y0, side, gx, gy, spread = query
        bx, by = t.x[nodes], t.y[nodes]
        dx, dy = bx - x0, by - y0
        dxc, dyc = dx[:, None], dy[:, None]
        reach = np.sqrt(dxc * dxc + dyc * dyc) * t.rad * (1.0 + 1e-9) + 1e-9 * ((np.abs(dxc) + np.abs(dyc)) * spread + 1.0)
        near = np.abs(dxc * gy - dyc * gx) <= reach
        if not every_edge:
            lox, hix = np.minimum(x0, bx)[:, None], np.maximum(x0, bx)[:, None]
            loy, hiy = np.minimum(y0, by)[:, None], np.maximum(y0, by)[:, None]
            near &= (lox <= t.hi[:, 0]) & (hix >= t.lo[:, 0]) & (loy <= t.hi[:, 1]) & (hiy >= t.lo[:, 1])
        k, p = np.nonzero(near)
        dxk, dyk = dxc[k], dyc[k]
        c = dxk * (t.vy[p] - y0) - dyk * (t.vx[p] - x0)
        sign = (c > _EPS).view(np.int8) - (c < -_EPS).view(np.int8)
        s12 = sign[:, :-1] * sign[:, 1:]
        s34 = side[p] * t.side[nodes[k], p]
        ok = np.ones(len(nodes), dtype=bool)
        ok[k[(s12 + s34 == -2).any(axis=1)]] = False
        return ok

    def _table(self) -> _PairTables:
        if self._tables is None:
            self._tables = self._pair_tables()
        return self._tables

    def _sees(self, x0: float, y0: float, q: int) -> bool:
        """_visible_nodes(x0, y0)[q] in scalar arithmetic (the same operations): the pair's line at each
        polygon vertex (c1 / c2 of the edges from and to it), and for an edge whose ends it separates the
        edge's line at (x0, y0) (c3) against the node's side (c4)."""
        rings, sides, nx, ny = self._small
        bx, by = nx[q], ny[q]
        dx, dy = bx - x0, by - y0
        side = sides[q]
        eps = _EPS
        for vx, vy, ex, ey, first in rings:
            sg = []
            for px, py in zip(vx, vy, strict=True):
                c = dx * (py - y0) - dy * (px - x0)
                sg.append(1 if c > eps else (-1 if c < -eps else 0))
            sg.append(sg[0])
            for e in range(len(vx)):
                if sg[e] * sg[e + 1] == -1:
                    c3 = ex[e] * (y0 - vy[e]) - ey[e] * (x0 - vx[e])
                    s3 = 1 if c3 > eps else (-1 if c3 < -eps else 0)
                    if s3 * side[first + e] == -1:
                        return False
        return True

    def _visible_nodes(self, x0: float, y0: float) -> NDArray[np.bool_]:
        """segments_clear from (x0, y0) to every finite graph node, with the nodes' sides precomputed."""
        assert self._node_sides is not None
        nf = self._nodes_finite
        if len(self.ea) == 0:
            return np.ones(len(nf), dtype=bool)
        n = len(self.ea)
        c12 = (nf[:, 0:1] - x0) * (self._ends_y - y0) - (nf[:, 1:2] - y0) * (self._ends_x - x0)
        c3 = self._ex * (y0 - self._eay) - self._ey * (x0 - self._eax)
        s12 = (c12 > _EPS).view(np.int8) - (c12 < -_EPS).view(np.int8)
        s3 = (c3 > _EPS).view(np.int8) - (c3 < -_EPS).view(np.int8)
        proper = s12[:, :n] * s12[:, n:] + s3 * self._node_sides == -2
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
