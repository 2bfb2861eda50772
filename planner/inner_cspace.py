"""Inner approximations of the C-space obstacles (paper IV-C): the polygons the visibility graph lives on,
and the scalar test of a point strictly inside one. Pure.

Each obstacle polygon offset by the footprint radius with its convex corners bevelled (chords of the
rounded corners) lies inside the true C-space obstacle, so every path the vessel can fly goes around
these polygons.  Not the graph or its visibility tests (planner.visibility, planner.visibility_pairs).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

_EPS = 1e-12        # the sign threshold of segments_clear and of the crossing tests that reproduce it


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
