"""Which node pairs of a visibility graph see each other, in batches: VisibilityGraph's pair tests. Pure.

PairVisibility is the half of planner.visibility.VisibilityGraph that the Dijkstra distances
(planner.heuristic) ask: the visibility matrix, any subset of its pairs (_pairs_visible), and the
per-(pair, polygon) tables, box pruning, crossing tests and interior sample points behind them, each
with the arithmetic of VisibilityGraph.segments_clear and .visible, so the answers are theirs bit for
bit.  It builds no graph: the polygons, nodes and edge layouts it reads are VisibilityGraph.__init__'s;
it adds two caches (the node owners and the pair tables).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from planner.geometry import odd_along
from planner.inner_cspace import _EPS

FloatArray = NDArray[np.float64]

_PAIR_CHUNK = 4096  # _visibility_matrix's pairs per segments_clear call


class _PairTables(NamedTuple):
    """PairVisibility._pair_tables: per polygon and per (node, polygon), for the node pairs' crossing tests."""

    vx: FloatArray               # (polygons, m + 1): padded vertices, the first once more at the end
    vy: FloatArray
    side: NDArray[np.int8]       # (nodes, polygons, m): the node's side of each padded edge's line
    centre: FloatArray           # (polygons, 2)
    rad: FloatArray              # (polygons,)
    x: FloatArray                # (nodes,): the nodes' coordinates
    y: FloatArray
    lo: FloatArray               # (polygons, 2): the boxes widened by 1e-6
    hi: FloatArray


class PairVisibility:
    """The batched node-pair visibility tests of planner.visibility.VisibilityGraph (its base class)."""

    # the graph's layouts, set by VisibilityGraph.__init__
    polys: list[FloatArray]      # the inner C-space polygons
    nodes: FloatArray            # (nodes, 2): goal centre first, then every polygon vertex
    ea: FloatArray               # (edges, 2): edge starts (len 0: no polygons)
    lo: FloatArray               # (polygons, 2): bounding boxes
    hi: FloatArray
    _pad: tuple[FloatArray, ...]     # per polygon padded edges: start x, y, end x, y, vector x, y
    _pad_real: NDArray[np.bool_]     # (polygons, m): the padded column is a real edge
    _owner_of: NDArray[np.int_] | None
    _tables: _PairTables | None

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
