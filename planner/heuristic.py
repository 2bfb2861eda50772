"""A* heuristic (paper IV-C, eq 11): Dijkstra from the goal over the visibility graph (planner.visibility). Pure.

h(x) = min over graph nodes n visible from x of (C(n) + |x - n|) / U_max, with C(n) the shortest
graph distance from n to the goal (the goal region's radius taken off), computed once per
(map, goal).  The graph lives on *inner* approximations of the C-space obstacles: each polygon
offset by the footprint radius with its convex corners bevelled (chords of the rounded corners),
which lies inside the true C-space obstacle, so any path the vessel can fly is a path around these
polygons and h never overestimates (admissible).  U_max is the fastest reference speed over
ground of any trim (sideslip included).  Bounds and moving obstacles are ignored (still admissible).

Given a planner.progress.ProgressBound, h is also at least the time any plan needs to close on the
goal in a straight line (T >= (d - r_g - slack) / U, obstacles ignored: U = 0.15 m/s, the forward
speed, where U_max is 0.1566 m/s), and, where a convex obstacle lies across that line, the same bound over two
chords round it (planner.detour: T >= (e* - r_g - 2 slack) / U); the largest of them (all admissible) is returned.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra as csgraph_dijkstra

from planner.detour import DetourBound
from planner.inner_cspace import _EPS, inner_cspace_polygon
from planner.progress import ProgressBound
from planner.visibility import VisibilityGraph
from planner.visibility_pairs import _PairTables
from planner.world import World

FloatArray = NDArray[np.float64]

_ALL_PAIRS = 1024   # _dijkstra tests every pair of a graph with at most this many

__all__ = ["Heuristic", "VisibilityGraph", "inner_cspace_polygon"]


class Heuristic(VisibilityGraph):
    """Visibility graph and Dijkstra distances for one (map, goal); `__call__` gives h in seconds."""

    def __init__(self, world: World, u_max: float, progress: ProgressBound | None = None,
                 goal_node: FloatArray | None = None) -> None:
        super().__init__(world, goal_node)
        self.u_max = u_max
        self.progress = progress
        self._goal_xy = (world.goal.x_m, world.goal.y_m)   # the goal circle, for the straight-line bound
        self._region_radius = world.goal.radius_m
        # the progress bound over two chords round an obstacle across the straight line (planner.detour)
        self.detour = DetourBound(self.polys, self._goal_xy, self._region_radius) if progress is not None else None
        e = self.eb - self.ea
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
        h = self.distance(x) / self.u_max
        if self.progress is None:
            return h
        x0, y0 = float(x[0]), float(x[1])
        h = max(h, self.progress.time_s(math.hypot(x0 - self._goal_xy[0], y0 - self._goal_xy[1]) - self._region_radius))
        if self.detour is not None and self.detour.n_poly and math.isfinite(h):
            # two chords, each charged the slack once: the second slack off here, the first by time_s
            d = self.detour.distance(x0, y0) - self.progress.slack_m
            if d > 0.0:
                h = max(h, self.progress.time_s(d))
        return h
