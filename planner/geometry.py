"""Planar polygon geometry, vectorised: nearest points, containment, segment tests. Pure.

Obstacles live in configuration space as the set of points within `radius` of a polygon (the
polygon inflated by the vessel's disc footprint); distances to it are distances to the polygon
minus the radius, which is exact for a disc footprint.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

SCALAR_BOXES = 12   # up to this many polygons the bounding-box broad phase (candidate_list) runs in scalar code

FloatArray = NDArray[np.float64]


def wrap_pi(a: float) -> float:
    """An angle wrapped to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def polygon_area(v: FloatArray) -> float:
    """Signed area (positive counter-clockwise in the x-y axes)."""
    x, y = v[:, 0], v[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def stack_rings(polys: list[FloatArray] | tuple[FloatArray, ...]
                ) -> tuple[FloatArray, NDArray[np.int64], NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]]:
    """Polygons' vertices in one array (n, 2), with per polygon its size and first row, and per vertex the
    rows of its predecessor and successor on its own polygon (np.roll by +1 / -1 of each polygon)."""
    sizes = np.array([len(p) for p in polys], dtype=np.int64)
    starts = np.cumsum(sizes) - sizes
    verts = np.concatenate(polys) if len(polys) else np.zeros((0, 2))
    idx = np.arange(len(verts))
    prv, nxt = idx - 1, idx + 1
    if len(sizes):
        prv[starts] = starts + sizes - 1
        nxt[starts + sizes - 1] = starts
    return verts, sizes, starts, prv, nxt


def vertex_at(n_edges: int, edge: int, t: float) -> int | None:
    """The vertex a boundary point (edge, parameter t in [0, 1]) of an n-edge polygon sits on, if any."""
    if t <= 1e-9:
        return edge
    if t >= 1.0 - 1e-9:
        return (edge + 1) % n_edges
    return None


@dataclass(frozen=True)
class EdgeSet:
    """All edges of several polygons in a padded (n_poly, max_edges) layout for vectorised queries.

    Padding edges have zero length at a polygon's first vertex: they never cross a ray and are
    never nearer than the real edges.
    """

    start: FloatArray     # (n_poly, E, 2)
    vec: FloatArray       # (n_poly, E, 2)
    len2: FloatArray      # (n_poly, E)
    inv_len2: FloatArray  # (n_poly, E)
    n_poly: int
    lo: FloatArray        # (n_poly, 2) bounding boxes
    hi: FloatArray
    n_edges: NDArray[np.int64]  # real (unpadded) edges per polygon

    @staticmethod
    def from_polygons(polys: list[FloatArray]) -> EdgeSet:
        n = len(polys)
        E = max((len(v) for v in polys), default=1)
        start = np.zeros((n, E, 2))
        vec = np.zeros((n, E, 2))
        lo = np.zeros((n, 2))
        hi = np.zeros((n, 2))
        for j, v in enumerate(polys):
            v = np.asarray(v, dtype=float)
            k = len(v)
            start[j, :k] = v
            vec[j, :k] = np.roll(v, -1, axis=0) - v
            start[j, k:] = v[0]
            lo[j] = v.min(axis=0)
            hi[j] = v.max(axis=0)
        len2 = np.maximum(np.einsum("nek,nek->ne", vec, vec), 1e-300)
        return EdgeSet(start, vec, len2, 1.0 / len2, n, lo, hi, np.array([len(v) for v in polys], dtype=np.int64))

    def box_list(self) -> list[tuple[float, float, float, float]]:
        """The bounding boxes as (lo_x, lo_y, hi_x, hi_y) Python floats, for scalar broad phases (cached)."""
        boxes = self.__dict__.get("_box_list")
        if boxes is None:
            boxes = [(a[0], a[1], b[0], b[1]) for a, b in zip(self.lo.tolist(), self.hi.tolist(), strict=True)]
            object.__setattr__(self, "_box_list", boxes)
        return boxes

    def candidate_list(self, px: float, py: float, reach: float, offset: FloatArray | None = None) -> list[int]:
        """candidates for the point (px, py), as a list: in scalar arithmetic (the same operations) for up to
        SCALAR_BOXES polygons, numpy for more."""
        if self.n_poly > SCALAR_BOXES:
            return self.candidates(np.array([px, py]), reach, offset).tolist()  # type: ignore[no-any-return]
        r2 = reach * reach
        out: list[int] = []
        for row, (lx, ly, ux, uy) in enumerate(self.box_list()):
            if offset is not None:
                ox, oy = float(offset[row, 0]), float(offset[row, 1])
                lx, ly, ux, uy = lx + ox, ly + oy, ux + ox, uy + oy
            gx = max(max(lx - px, px - ux), 0.0)
            gy = max(max(ly - py, py - uy), 0.0)
            if gx * gx + gy * gy <= r2:
                out.append(row)
        return out

    def candidates(self, p: FloatArray, reach: float, offset: FloatArray | None = None) -> NDArray[np.int64]:
        """Polygons whose bounding box lies within `reach` of p (broad phase)."""
        lo = self.lo if offset is None else self.lo + offset
        hi = self.hi if offset is None else self.hi + offset
        gap = np.maximum(np.maximum(lo - p, p - hi), 0.0)
        return np.flatnonzero(np.einsum("ij,ij->i", gap, gap) <= reach * reach)

    def nearest(self, p: FloatArray, offset: FloatArray | None = None,
                rows: NDArray[np.int64] | None = None
                ) -> tuple[FloatArray, FloatArray, NDArray[np.bool_], NDArray[np.int64], FloatArray]:
        """For one point p (2,): per polygon the nearest boundary point q (n, 2), its distance, an inside
        flag, and the edge index and edge parameter t in [0, 1] of q (t at 0 or 1: q is a vertex).

        `offset` (n_poly, 2) translates each polygon (moving obstacles); `rows` restricts the query.
        """
        sx, sy = self.start[..., 0], self.start[..., 1]
        vx, vy, inv = self.vec[..., 0], self.vec[..., 1], self.inv_len2
        if rows is not None:
            sx, sy, vx, vy, inv = sx[rows], sy[rows], vx[rows], vy[rows], inv[rows]
        if offset is not None:
            off = offset if rows is None else offset[rows]
            sx = sx + off[:, 0:1]
            sy = sy + off[:, 1:2]
        px, py = float(p[0]), float(p[1])
        rx = px - sx
        ry = py - sy
        t = np.clip((rx * vx + ry * vy) * inv, 0.0, 1.0)
        dx = rx - t * vx
        dy = ry - t * vy
        d2 = dx * dx + dy * dy
        best = np.argmin(d2, axis=1)
        idx = np.arange(len(sx))
        tb = t[idx, best]
        q = np.stack([sx[idx, best] + tb * vx[idx, best], sy[idx, best] + tb * vy[idx, best]], axis=1)
        above0 = sy > py
        crosses = above0 != (sy + vy > py)
        with np.errstate(divide="ignore", invalid="ignore"):
            xint = sx + (py - sy) * vx / np.where(vy == 0, 1e-300, vy)
        inside = odd_along(crosses & (px < xint), 1)
        return q, np.sqrt(d2[idx, best]), inside, best, tb

    def corner_normals(self, row: int, edge: int, t: float) -> tuple[FloatArray, FloatArray, FloatArray] | None:
        """If the nearest point (edge, t) of polygon `row` is a convex vertex: (vertex, outward normals of
        the two incident edges); else None.  Polygons are counter-clockwise."""
        n = int(self.n_edges[row])
        k = vertex_at(n, edge, t)
        if k is None:
            return None
        e_in = self.vec[row, (k - 1) % n]
        e_out = self.vec[row, k]
        if e_in[0] * e_out[1] - e_in[1] * e_out[0] <= 1e-12:
            return None  # reflex or flat vertex: the half-plane test stands
        n1 = np.array([e_in[1], -e_in[0]]) / math.hypot(float(e_in[0]), float(e_in[1]))
        n2 = np.array([e_out[1], -e_out[0]]) / math.hypot(float(e_out[0]), float(e_out[1]))
        return self.start[row, k], n1, n2

    def min_distance_points(self, pts: FloatArray, offset: FloatArray | None = None) -> tuple[FloatArray, NDArray[np.bool_]]:
        """For many points (m, 2): distance to the nearest boundary of any polygon and 'inside any'."""
        if self.n_poly == 0:
            return np.full(len(pts), np.inf), np.zeros(len(pts), dtype=bool)
        start = (self.start if offset is None else self.start + offset[:, None, :]).reshape(-1, 2)
        vec = self.vec.reshape(-1, 2)
        d2, hit = _edge_tests(pts[:, 0:1], pts[:, 1:2], start[:, 0], start[:, 1], vec[:, 0], vec[:, 1],
                              self.len2.reshape(-1))
        inside_poly = odd_along(hit.reshape(len(pts), self.n_poly, -1), 2)
        return np.sqrt(d2.min(axis=1)), np.logical_or.reduce(inside_poly, axis=1)

    def polygon_distance_grid(self, xs: FloatArray, ys: FloatArray, rows: NDArray[np.int64]
                              ) -> tuple[FloatArray, NDArray[np.bool_]]:
        """At the nodes (xs[i], ys[j]) of a grid, for each polygon in `rows` (k,): the distance to that
        polygon's boundary and 'inside it', (k, len(xs), len(ys)) each.  Bit for bit what min_distance_points
        of an EdgeSet of that polygon alone gives at the node (the same arithmetic per point and edge,
        padding edges left out), at a fraction of the cost of listing the nodes as points."""
        ne = self.n_edges[rows]
        k = len(rows)
        E = int(ne.max()) if k else 1
        sx, sy = self.start[rows, :E, 0].reshape(-1, 1, 1), self.start[rows, :E, 1].reshape(-1, 1, 1)
        vx, vy = self.vec[rows, :E, 0].reshape(-1, 1, 1), self.vec[rows, :E, 1].reshape(-1, 1, 1)
        d2, hit = _edge_tests(xs[None, :, None], ys[None, None, :], sx, sy, vx, vy,
                              self.len2[rows, :E].reshape(-1, 1, 1))
        shape = (k, E, len(xs), len(ys))
        d2 = d2.reshape(shape)
        pad = np.arange(E)[None, :] >= ne[:, None]
        if pad.any():
            d2 = np.where(pad[:, :, None, None], np.inf, d2)   # (a padding edge never crosses a ray: hit is False)
        inside = odd_along(hit.reshape(shape), 1)
        return np.sqrt(d2.min(axis=1)), inside


def odd_along(hit: NDArray[np.bool_], axis: int) -> NDArray[np.bool_]:
    """An odd number of True along `axis` (crossing-number parity): np.count_nonzero(hit, axis) % 2 == 1, as
    an exclusive-or reduction (the same booleans; count_nonzero with an axis sums a copy, several times slower)."""
    return np.logical_xor.reduce(hit, axis=axis)  # type: ignore[no-any-return]


def _edge_tests(px: FloatArray, py: FloatArray, sx: FloatArray, sy: FloatArray, vx: FloatArray, vy: FloatArray,
                len2: FloatArray) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Points (px, py) against edges (start sx, sy; vector vx, vy; squared length), all broadcast together:
    the squared distance from each point to each edge, and whether the point's ray towards +x crosses it.

    Per coordinate, not on (..., 2) arrays (numpy is slow on a last axis of length 2); each dot product is
    the x product plus the y product, each rounded, as the einsum calls this replaced formed it (the same
    numbers bit for bit)."""
    rx = px - sx
    ry = py - sy
    t = np.clip((rx * vx + ry * vy) / len2, 0.0, 1.0)
    dx = rx - t * vx
    dy = ry - t * vy
    d2 = dx * dx + dy * dy
    crosses = (sy > py) != ((sy + vy) > py)
    with np.errstate(divide="ignore", invalid="ignore"):
        xint = sx + (py - sy) * vx / np.where(vy == 0, 1e-300, vy)
    return d2, crosses & (px < xint)


def point_in_polygon(p: FloatArray, v: FloatArray) -> bool:
    """Crossing-number test for one point and one polygon."""
    x, y = float(p[0]), float(p[1])
    inside = False
    n = len(v)
    for i in range(n):
        x0, y0 = v[i]
        x1, y1 = v[(i + 1) % n]
        if (y0 > y) != (y1 > y) and x < x0 + (y - y0) * (x1 - x0) / (y1 - y0):
            inside = not inside
    return inside


def segment_distance(a: FloatArray, b: FloatArray, c: FloatArray, d: FloatArray) -> float:
    """Shortest distance between segments ab and cd (0 if they intersect)."""
    def cross(o: FloatArray, p: FloatArray, q: FloatArray) -> float:
        return float((p[0] - o[0]) * (q[1] - o[1]) - (p[1] - o[1]) * (q[0] - o[0]))

    d1, d2 = cross(c, d, a), cross(c, d, b)
    d3, d4 = cross(a, b, c), cross(a, b, d)
    if ((d1 > 0) != (d2 > 0)) and ((d3 > 0) != (d4 > 0)) and d1 != 0 and d2 != 0 and d3 != 0 and d4 != 0:
        return 0.0

    def pt_seg(p: FloatArray, s0: FloatArray, s1: FloatArray) -> float:
        v = s1 - s0
        L2 = float(v @ v)
        t = 0.0 if L2 == 0 else min(1.0, max(0.0, float((p - s0) @ v) / L2))
        return float(np.hypot(*(s0 + t * v - p)))

    return min(pt_seg(a, c, d), pt_seg(b, c, d), pt_seg(c, a, b), pt_seg(d, a, b))


def convex_halfplanes(v: FloatArray) -> tuple[FloatArray, FloatArray] | None:
    """Inward unit normals N (k, 2) and offsets c (k,) with N p - c >= 0 inside, for a convex CCW polygon.

    None if the polygon is not convex.  For an interior point the distance to the boundary is
    min(N p - c), attained at the foot on that edge.
    """
    e = np.roll(v, -1, axis=0) - v
    cross = e[:, 0] * np.roll(e[:, 1], -1) - e[:, 1] * np.roll(e[:, 0], -1)
    if np.any(cross < -1e-12):
        return None
    L = np.hypot(e[:, 0], e[:, 1])
    N = np.stack([-e[:, 1], e[:, 0]], axis=1) / L[:, None]  # left normal: inward for CCW
    c = np.einsum("ij,ij->i", N, v)
    return N, c
