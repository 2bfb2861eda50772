"""Planar polygon geometry, vectorised: nearest points, containment, segment tests. Pure.

Obstacles live in configuration space as the set of points within `radius` of a polygon (the
polygon inflated by the vessel's disc footprint); distances to it are distances to the polygon
minus the radius, which is exact for a disc footprint.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def polygon_area(v: FloatArray) -> float:
    """Signed area (positive counter-clockwise in the x-y axes)."""
    x, y = v[:, 0], v[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


@dataclass(frozen=True)
class EdgeSet:
    """All edges of several polygons, flattened for vectorised queries.

    `start[k]`, `vec[k]` is edge k of polygon `owner[k]`; `first[j]` is the index of polygon j's
    first edge (for np.minimum.reduceat).
    """

    start: FloatArray
    vec: FloatArray
    len2: FloatArray
    owner: NDArray[np.int64]
    first: NDArray[np.int64]
    n_poly: int

    @staticmethod
    def from_polygons(polys: list[FloatArray]) -> EdgeSet:
        starts, vecs, owners, first = [], [], [], []
        k = 0
        for j, v in enumerate(polys):
            v = np.asarray(v, dtype=float)
            first.append(k)
            starts.append(v)
            vecs.append(np.roll(v, -1, axis=0) - v)
            owners.append(np.full(len(v), j))
            k += len(v)
        if not polys:
            z = np.zeros((0, 2))
            return EdgeSet(z, z, np.zeros(0), np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), 0)
        start = np.vstack(starts)
        vec = np.vstack(vecs)
        return EdgeSet(start, vec, np.maximum(np.einsum("ij,ij->i", vec, vec), 1e-300),
                       np.concatenate(owners).astype(np.int64), np.array(first, dtype=np.int64), len(polys))

    def nearest(self, p: FloatArray, offset: FloatArray | None = None) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
        """For one point p (2,): per polygon the nearest boundary point q (n_poly, 2), distance, inside flag.

        `offset` (n_poly, 2) translates each polygon (moving obstacles).
        """
        start = self.start if offset is None else self.start + offset[self.owner]
        rel = p - start
        t = np.clip(np.einsum("ij,ij->i", rel, self.vec) / self.len2, 0.0, 1.0)
        foot = start + t[:, None] * self.vec
        d2 = np.einsum("ij,ij->i", p - foot, p - foot)
        # per polygon argmin via reduceat on (d2, index)
        dmin = np.minimum.reduceat(d2, self.first)
        best = np.empty(self.n_poly, dtype=np.int64)
        is_min = d2 == dmin[self.owner]
        idx = np.flatnonzero(is_min)
        # first edge achieving the minimum for each owner
        own = self.owner[idx]
        _, pos = np.unique(own, return_index=True)
        best[own[pos]] = idx[pos]
        q = foot[best]
        # containment: crossing number per polygon
        y0 = start[:, 1]
        y1 = y0 + self.vec[:, 1]
        crosses = (y0 > p[1]) != (y1 > p[1])
        with np.errstate(divide="ignore", invalid="ignore"):
            xint = start[:, 0] + (p[1] - y0) * self.vec[:, 0] / np.where(self.vec[:, 1] == 0, 1e-300, self.vec[:, 1])
        hit = crosses & (p[0] < xint)
        inside = (np.add.reduceat(hit.astype(np.int64), self.first) % 2) == 1
        return q, np.sqrt(dmin), inside

    def min_distance_points(self, pts: FloatArray, offset: FloatArray | None = None) -> tuple[FloatArray, NDArray[np.bool_]]:
        """For many points (m, 2): distance to the nearest boundary of any polygon and 'inside any'."""
        if self.n_poly == 0:
            return np.full(len(pts), np.inf), np.zeros(len(pts), dtype=bool)
        start = self.start if offset is None else self.start + offset[self.owner]
        rel = pts[:, None, :] - start[None, :, :]
        t = np.clip(np.einsum("mij,ij->mi", rel, self.vec) / self.len2, 0.0, 1.0)
        diff = rel - t[..., None] * self.vec[None]
        d2 = np.einsum("mij,mij->mi", diff, diff)
        y0 = start[:, 1]
        y1 = y0 + self.vec[:, 1]
        py = pts[:, 1:2]
        crosses = (y0[None] > py) != (y1[None] > py)
        with np.errstate(divide="ignore", invalid="ignore"):
            xint = start[None, :, 0] + (py - y0[None]) * self.vec[None, :, 0] / np.where(
                self.vec[:, 1] == 0, 1e-300, self.vec[:, 1])[None]
        hit = crosses & (pts[:, 0:1] < xint)
        inside_poly = (np.add.reduceat(hit.astype(np.int64), self.first, axis=1) % 2) == 1
        return np.sqrt(d2.min(axis=1)), inside_poly.any(axis=1)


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
