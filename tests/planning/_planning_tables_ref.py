"""Shared by the fast-table tests (test_planning_tables_fast, test_planning_visibility_fast,
test_planning_fans_fast): the reference copy of the former Heuristic visibility code (_RefHeuristic:
edge arrays, segments_clear, visibility matrix, Dijkstra distances, and the _ref_strictly_inside it
calls), query points for it, and seeded random worlds (convex, non-convex, axis-aligned touching and
overlapping polygons, with and without bounds, several footprint radii).  A uniquely named module,
importable from tests/planning; the names keep their leading underscore from the test file they came from."""

from __future__ import annotations

import math

import numpy as np

from planner.heuristic import Heuristic
from planner.world import Goal, Pose, World

# --- reference copy of the former Heuristic._visibility_matrix / _dijkstra (and what they called) -------


class _RefHeuristic:
    def __init__(self, h: Heuristic) -> None:
        self.polys, self.nodes = h.polys, h.nodes
        edges = [(p, np.roll(p, -1, axis=0)) for p in self.polys]
        self.lo = np.array([p.min(axis=0) for p in self.polys]).reshape(-1, 2)
        self.hi = np.array([p.max(axis=0) for p in self.polys]).reshape(-1, 2)
        self.ea = np.vstack([a for a, _ in edges]) if edges else np.zeros((0, 2))
        self.eb = np.vstack([b for _, b in edges]) if edges else np.zeros((0, 2))
        self._ends_x = np.concatenate([self.ea[:, 0], self.eb[:, 0]])[None, :]
        self._ends_y = np.concatenate([self.ea[:, 1], self.eb[:, 1]])[None, :]
        self._eax, self._eay = self.ea[:, 0][None, :], self.ea[:, 1][None, :]
        e = self.eb - self.ea
        self._ex, self._ey = e[:, 0][None, :], e[:, 1][None, :]
        m = max((len(p) for p in self.polys), default=1)
        pad_a = np.array([np.vstack([p, np.repeat(p[:1], m - len(p), axis=0)]) for p in self.polys]).reshape(-1, m, 2)
        pad_b = np.array([np.vstack([np.roll(p, -1, axis=0), np.repeat(p[:1], m - len(p), axis=0)])
                          for p in self.polys]).reshape(-1, m, 2)
        pad_e = pad_b - pad_a
        self._pad = tuple(np.ascontiguousarray(x) for x in (pad_a[..., 0], pad_a[..., 1], pad_b[..., 0], pad_b[..., 1],
                                                              pad_e[..., 0], pad_e[..., 1]))

    def visible(self, a: np.ndarray, b: np.ndarray) -> bool:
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
        for s in (0.5, 0.25, 0.75):
            m = a + s * d
            cand = np.flatnonzero(np.all((self.lo <= m) & (m <= self.hi), axis=1))
            for j in cand:
                if _ref_strictly_inside(m, self.polys[j]):
                    return False
        return True

    def segments_clear(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        if len(self.ea) == 0 or len(a) == 0:
            return np.ones(len(a), dtype=bool)
        k, n = len(a), len(self.ea)
        if k * n > 4096:
            return self._segments_clear_pruned(a, b)
        ax, ay = a[:, 0:1], a[:, 1:2]
        dx, dy = b[:, 0:1] - ax, b[:, 1:2] - ay
        c12 = dx * (self._ends_y - ay) - dy * (self._ends_x - ax)
        q = np.concatenate([a, b])
        c34 = self._ex * (q[:, 1:2] - self._eay) - self._ey * (q[:, 0:1] - self._eax)
        eps = 1e-12
        pos12, neg12 = c12 > eps, c12 < -eps
        pos34, neg34 = c34 > eps, c34 < -eps
        proper = ((pos12[:, :n] & neg12[:, n:]) | (neg12[:, :n] & pos12[:, n:])) & \
                 ((pos34[:k] & neg34[k:]) | (neg34[:k] & pos34[k:]))
        return np.asarray(~proper.any(axis=1), dtype=bool)

    def _segments_clear_pruned(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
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

    def visibility_matrix(self) -> np.ndarray:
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

    def dijkstra(self) -> np.ndarray:
        n = len(self.nodes)
        vis = self.visibility_matrix()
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


def _query_points(h: Heuristic, rng: np.random.Generator, k: int) -> list[np.ndarray]:
    """Free and blocked points: uniform over the map, next to graph nodes, on polygon edges, at nodes."""
    lo, hi = h.nodes.min(axis=0) - 1.0, h.nodes.max(axis=0) + 1.0
    span = float(np.max(hi - lo))
    pts = [rng.uniform(lo, hi, 2) for _ in range(k)]
    pts += [n + rng.normal(0.0, 1e-3 * span, 2) for n in h.nodes[rng.integers(0, len(h.nodes), k)]]
    if len(h.ea):
        e = rng.integers(0, len(h.ea), k // 4 + 1)
        s = rng.uniform(0.0, 1.0, len(e))[:, None]
        pts += list(h.ea[e] + s * (h.eb[e] - h.ea[e]))
    pts += list(h.nodes[: k // 4 + 1])
    return pts


def _ref_strictly_inside(p: np.ndarray, poly: np.ndarray) -> bool:
    x, y = float(p[0]), float(p[1])
    n = len(poly)
    inside = False
    for i in range(n):
        x0, y0 = poly[i]
        x1, y1 = poly[(i + 1) % n]
        cross = (x1 - x0) * (y - y0) - (y1 - y0) * (x - x0)
        if abs(cross) < 1e-12 and min(x0, x1) - 1e-12 <= x <= max(x0, x1) + 1e-12 \
                and min(y0, y1) - 1e-12 <= y <= max(y0, y1) + 1e-12:
            return False
        if (y0 > y) != (y1 > y) and x < x0 + (y - y0) * (x1 - x0) / (y1 - y0):
            inside = not inside
    return inside


# --- random worlds -------------------------------------------------------------------------------------------


def _random_polygon(rng: np.random.Generator, kind: str) -> np.ndarray:
    c = rng.uniform(0.0, 20.0, 2)
    if kind == "box":  # on a 0.5-m grid: shared edges, collinear vertices across polygons, exact zeros
        c = np.round(c * 2.0) / 2.0
        w, h = rng.integers(1, 6, 2) / 2.0
        box = c + np.array([[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]])
        if rng.random() < 0.5:  # a flat vertex in the middle of an edge
            box = np.insert(box, 1, [c[0] + w / 2.0, c[1]], axis=0)
        return np.asarray(box, dtype=float)
    n = int(rng.integers(3, 13))
    ang = np.sort(rng.uniform(0.0, 2.0 * math.pi, n))
    if np.min(np.diff(np.append(ang, ang[0] + 2.0 * math.pi))) < 0.05:
        ang = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False) + rng.uniform(0.0, 1.0)
    # convex, or star-shaped (usually non-convex)
    rad = np.full(n, rng.uniform(0.4, 3.0)) if kind == "convex" else rng.uniform(0.3, 3.0, n)
    return np.asarray(c + rad[:, None] * np.stack([np.cos(ang), np.sin(ang)], axis=1), dtype=float)


def _random_world(seed: int, n_poly: int) -> World:
    rng = np.random.default_rng(seed)
    kinds = rng.choice(["convex", "star", "box"], n_poly)
    obstacles = tuple(_random_polygon(rng, str(k)) for k in kinds)
    radius = float(rng.choice([0.0, 0.15, 0.4]))
    gx, gy = rng.uniform(-1.0, 21.0, 2)
    goal = Goal(float(gx), float(gy), float(rng.choice([0.0, 0.5])))
    bounds = None
    if rng.random() < 0.6:
        bounds = np.array([[-2.0, -2.0], [22.0, -2.0], [22.0, 22.0], [-2.0, 22.0]])
    return World(f"random-{seed}", Pose(0.0, 0.0, 0.0), goal, obstacles, bounds, footprint_radius_m=radius)

