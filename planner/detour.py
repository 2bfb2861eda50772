"""A lower bound on the time to the goal for a point whose straight line to it is blocked by an obstacle:
the progress bound (planner.progress) over two chords instead of one. Pure.

Lemma (planner.progress): over any stretch of any plan, the reference's progress along a fixed direction is
at most U dt + S (U = 0.15003 m/s, S = 0.020 m for the built-in trims).  Take a plan from x reaching the goal
circle (centre g, radius r) at time T and any point q of its reference path, reached at t1.  The chord x -> q
is progress along its own direction, and so is q -> p(T), so

    |x - q| + |q - p(T)| <= U T + 2 S,   and |q - p(T)| >= |q - g| - r,   so   T >= (E(q) - r - 2 S) / U

with E(q) = |x - q| + |q - g|.  Hence T >= (e - r - 2 S) / U for e = max of E over the path, and
over all paths: e* = the least e such that the ellipse K_e = {E <= e} (foci x and g) holds a free path from
x to g.

A convex obstacle P (an inner C-space polygon: every reference path stays out of its interior) that the open
segment (x, g) crosses, and that is clear of the goal circle, blocks K_e for every e below
min(max E over P's vertices left of the line x g, max E over those right of it): take z in P's interior on
(x, g) and vertices vL, vR with E > e on either side.  The segments z vL and z vR lie in P's interior
(but for their ends, outside K_e), so their part in K_e is a cut of the convex K_e from boundary to
boundary that the segment x g crosses once, at z: x and g are on different sides of it.  A path from x
into the goal circle, followed by the straight segment to g inside the circle (no higher E: on that
segment E is at most E at its start, by the triangle inequality; clear of P, as the circle is), would have
to cross the cut, inside P.  So e* >= that minimum for each such P, and the bound is the largest over them
(a subset of the obstacles gives a lower bound: more obstacles only remove paths).

Moving obstacles, the bounds, non-convex obstacles and obstacles that reach into the goal circle are left
out, which keeps the bound admissible.  It is a lower bound like the heuristic's others and is combined with
them by max (planner.heuristic).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

__all__ = ["DetourBound"]


def _convex(poly: FloatArray) -> bool:
    e = np.roll(poly, -1, axis=0) - poly
    cross = e[:, 0] * np.roll(e[:, 1], -1) - e[:, 1] * np.roll(e[:, 0], -1)
    tol = 1e-12 * float(np.max(np.abs(poly))) ** 2 + 1e-15
    return bool(np.all(cross >= -tol) or np.all(cross <= tol))


def _clear_of_circle(poly: FloatArray, cx: float, cy: float, r: float) -> bool:
    """The closed circle (cx, cy, r) is strictly outside the convex polygon: no vertex inside the circle, no edge
    within r of the centre and the centre outside the polygon."""
    a = poly
    b = np.roll(poly, -1, axis=0)
    d = b - a
    p = np.array([cx, cy])
    t = np.clip(np.einsum("ij,ij->i", p - a, d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-300), 0.0, 1.0)
    foot = a + t[:, None] * d
    if float(np.min(np.hypot(foot[:, 0] - cx, foot[:, 1] - cy))) <= r + 1e-9:
        return False
    cross = d[:, 0] * (cy - a[:, 1]) - d[:, 1] * (cx - a[:, 0])
    return not (bool(np.all(cross > 0.0)) or bool(np.all(cross < 0.0)))   # inside a convex polygon: one side of all


class DetourBound:
    """The two-chord bound of the module docstring for one (map, goal): the convex inner C-space polygons clear of
    the goal circle, stacked; `distance(x)` gives e* - r (m), or -inf when no such polygon crosses (x, g)."""

    def __init__(self, polys: list[FloatArray], goal_xy: tuple[float, float], goal_radius_m: float) -> None:
        gx, gy = goal_xy
        arrays = [np.asarray(p, dtype=float) for p in polys]
        keep = [p for p in arrays if len(p) >= 3 and _convex(p) and _clear_of_circle(p, gx, gy, goal_radius_m)]
        self.goal_xy = (float(gx), float(gy))
        self.radius = float(goal_radius_m)
        self.n_poly = len(keep)
        if not keep:
            return
        sizes = np.array([len(p) for p in keep])
        self.starts = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.intp)
        self.v = np.vstack(keep)
        nxt = np.arange(len(self.v)) + 1
        nxt[self.starts + sizes - 1] = self.starts
        self.vn = self.v[nxt]
        self.lo = np.minimum.reduceat(self.v, self.starts, axis=0)
        self.hi = np.maximum.reduceat(self.v, self.starts, axis=0)
        # |v - g| of every vertex, fixed per map
        self.to_goal = np.hypot(self.v[:, 0] - gx, self.v[:, 1] - gy)
        self.scale = 1.0 + float(np.max(np.abs(self.v))) + abs(gx) + abs(gy)

    def distance(self, x0: float, y0: float) -> float:
        """e* - r (m) for the point (x0, y0): a lower bound on the path length the progress lemma charges to
        reach the goal circle, over two chords; -inf when no kept polygon crosses the segment to the goal."""
        if self.n_poly == 0:
            return -math.inf
        gx, gy = self.goal_xy
        dx, dy = gx - x0, gy - y0
        # the segment's box against the polygons' boxes: only those can cross it
        if not bool(np.any((self.lo[:, 0] <= max(x0, gx)) & (self.hi[:, 0] >= min(x0, gx)) &
                           (self.lo[:, 1] <= max(y0, gy)) & (self.hi[:, 1] >= min(y0, gy)))):
            return -math.inf
        v, vn = self.v, self.vn
        s = dx * (v[:, 1] - y0) - dy * (v[:, 0] - x0)          # > 0: left of the line x -> g
        sn = dx * (vn[:, 1] - y0) - dy * (vn[:, 0] - x0)
        tol = 1e-9 * (abs(dx) + abs(dy)) * (self.scale + abs(x0) + abs(y0))
        left, right = s > tol, s < -tol
        on_line = ~(left | right)
        crosses = (left & (sn < -tol)) | (right & (sn > tol))
        # where an edge crosses the line: its parameter along x -> g (0 at x, 1 at g)
        with np.errstate(divide="ignore", invalid="ignore"):
            a = np.where(crosses, s / (s - sn), 0.0)
        px = v[:, 0] + a * (vn[:, 0] - v[:, 0]) - x0
        py = v[:, 1] + a * (vn[:, 1] - v[:, 1]) - y0
        t = (px * dx + py * dy) / (dx * dx + dy * dy)
        inside = crosses & (t > 1e-9) & (t < 1.0 - 1e-9)
        starts = self.starts
        n_cross = np.add.reduceat(crosses.view(np.int8), starts, dtype=np.int64)
        n_inside = np.add.reduceat(inside.view(np.int8), starts, dtype=np.int64)
        n_on = np.add.reduceat(on_line.view(np.int8), starts, dtype=np.int64)
        # a convex polygon crossed properly: two edges cross the line, both between x and g, no vertex on it
        active = (n_cross == 2) & (n_inside == 2) & (n_on == 0)
        if not bool(active.any()):
            return -math.inf
        E = np.hypot(v[:, 0] - x0, v[:, 1] - y0) + self.to_goal
        max_left = np.maximum.reduceat(np.where(left, E, -np.inf), starts)
        max_right = np.maximum.reduceat(np.where(right, E, -np.inf), starts)
        e = float(np.max(np.minimum(max_left, max_right)[active]))
        # a relative 1e-12 and 1e-9 m off for rounding, then the goal radius
        return e * (1.0 - 1e-12) - 1e-9 - self.radius
