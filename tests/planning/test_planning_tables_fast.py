"""The per-(map, goal) tables' fast code against the code it replaced, kept here as a reference copy:
the heuristic's inner polygons and edge arrays, visibility matrix and Dijkstra distances, and the
waypoint library, bit for bit, on the built-in scenarios and on seeded random worlds (convex,
non-convex, axis-aligned touching and overlapping polygons, with and without bounds, several
footprint radii, far from the origin)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.scenario import Scenario
from planner.geometry import point_in_polygon
from planner.heuristic import Heuristic, inner_cspace_polygon
from planner.maneuvers import TurnCircle, WaypointFan, displacement, waypoint_fan
from planner.search import Planner
from planner.trims import TrimLibrary
from planner.waypoints import convex_corners, waypoint_library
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


def _ref_distance(h: Heuristic, ref: _RefHeuristic, x: np.ndarray) -> float:
    """The former Heuristic.distance: every node at once on small graphs, else candidates in order of
    C + |x - n| in batches of 8, 32, ... through segments_clear."""
    finite = np.isfinite(h.C)
    C, nf = h.C[finite], h.nodes[finite]
    total = C + np.hypot(nf[:, 0] - x[0], nf[:, 1] - x[1])
    if len(nf) * len(ref.ea) <= 4096:
        x0, y0 = float(x[0]), float(x[1])
        if len(ref.ea) == 0:
            ok = np.ones(len(nf), dtype=bool)
        else:
            c4 = ref._ex * (nf[:, 1:2] - ref._eay) - ref._ey * (nf[:, 0:1] - ref._eax)
            pos4, neg4 = c4 > 1e-12, c4 < -1e-12
            n = len(ref.ea)
            c12 = (nf[:, 0:1] - x0) * (ref._ends_y - y0) - (nf[:, 1:2] - y0) * (ref._ends_x - x0)
            c3 = ref._ex * (y0 - ref._eay) - ref._ey * (x0 - ref._eax)
            eps = 1e-12
            pos12, neg12 = c12 > eps, c12 < -eps
            proper = ((pos12[:, :n] & neg12[:, n:]) | (neg12[:, :n] & pos12[:, n:])) & \
                     (((c3 > eps) & neg4) | ((c3 < -eps) & pos4))
            ok = ~proper.any(axis=1)
        return max(0.0, float(total[ok].min()) - h.goal_radius) if ok.any() else math.inf
    order = np.argsort(total, kind="stable")
    start, batch = 0, 8
    while start < len(order):
        idx = order[start:start + batch]
        ok = ref.segments_clear(np.broadcast_to(x, (len(idx), 2)), nf[idx])
        hit = np.flatnonzero(ok)
        if hit.size:
            return max(0.0, float(total[idx[hit[0]]]) - h.goal_radius)
        start += batch
        batch *= 4
    return math.inf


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


# --- reference copy of the former inner_cspace_polygon and Heuristic edge arrays ------------------------------


def _ref_inner_cspace_polygon(poly: np.ndarray, radius: float) -> np.ndarray:
    if radius <= 0.0:
        return poly.copy()
    n = len(poly)
    out = []
    for i in range(n):
        p_prev, p, p_next = poly[i - 1], poly[i], poly[(i + 1) % n]
        e1 = p - p_prev
        e2 = p_next - p
        with np.errstate(divide="ignore", invalid="ignore"):
            n1 = np.array([e1[1], -e1[0]]) / math.hypot(*e1)
            n2 = np.array([e2[1], -e2[0]]) / math.hypot(*e2)
        cross = e1[0] * e2[1] - e1[1] * e2[0]
        if cross > 1e-12:
            out.append(p + radius * n1)
            out.append(p + radius * n2)
        else:
            out.append(p.copy())
    return np.array(out)


def _ref_edge_arrays(polys: list[np.ndarray]) -> dict[str, object]:
    edges = [(p, np.roll(p, -1, axis=0)) for p in polys]
    m = max((len(p) for p in polys), default=1)
    pad_a = np.array([np.vstack([p, np.repeat(p[:1], m - len(p), axis=0)]) for p in polys]).reshape(-1, m, 2)
    pad_b = np.array([np.vstack([np.roll(p, -1, axis=0), np.repeat(p[:1], m - len(p), axis=0)])
                      for p in polys]).reshape(-1, m, 2)
    pad_e = pad_b - pad_a
    return {"lo": np.array([p.min(axis=0) for p in polys]).reshape(-1, 2),
            "hi": np.array([p.max(axis=0) for p in polys]).reshape(-1, 2),
            "ea": np.vstack([a for a, _ in edges]) if edges else np.zeros((0, 2)),
            "eb": np.vstack([b for _, b in edges]) if edges else np.zeros((0, 2)),
            "_pad": tuple(np.ascontiguousarray(x) for x in (pad_a[..., 0], pad_a[..., 1], pad_b[..., 0], pad_b[..., 1],
                                                              pad_e[..., 0], pad_e[..., 1])),
            "_pad_real": np.arange(m)[None, :] < np.array([len(p) for p in polys], dtype=np.int64).reshape(-1)[:, None]}


def _assert_edge_arrays_match(world: World, h: Heuristic) -> None:
    polys = [_ref_inner_cspace_polygon(p, world.footprint_radius_m) for p in world.obstacles]
    assert len(h.polys) == len(polys) and all(a.shape == b.shape and np.array_equal(a, b)
                                              for a, b in zip(h.polys, polys, strict=True))
    for name, want in _ref_edge_arrays(polys).items():
        got = getattr(h, name)
        for g, w in zip(got, want, strict=True) if name == "_pad" else [(got, want)]:
            assert g.shape == w.shape and g.dtype == w.dtype and np.array_equal(g, w), name
    goal = world.goal.xy()
    assert h.goal_free == (not any(_ref_strictly_inside(goal, p) for p in polys))
    assert np.array_equal(h.nodes, np.array([goal] + [v for p in polys for v in p]))


# --- reference copy of the former waypoint_library (and convex_corners) -----------------------------------


def _ref_convex_corners(poly: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    out = []
    n = len(poly)
    for i in range(n):
        p_prev, p, p_next = poly[i - 1], poly[i], poly[(i + 1) % n]
        e1 = p - p_prev
        e2 = p_next - p
        cross = e1[0] * e2[1] - e1[1] * e2[0]
        if cross <= 1e-12:
            continue
        d1 = e1 / np.hypot(*e1)
        d2 = e2 / np.hypot(*e2)
        bis = d1 - d2
        norm = np.hypot(*bis)
        if norm < 1e-12:
            continue
        out.append((p, bis / norm))
    return out


def _ref_waypoint_library(world: World, buffer_m: float) -> np.ndarray:
    world = world.static()
    dist = world.footprint_radius_m + buffer_m
    r = world.footprint_radius_m
    keep = []
    for j, poly in enumerate(world.obstacles):
        others = [o for k, o in enumerate(world.obstacles) if k != j]
        for p, bis in _ref_convex_corners(poly):
            w = p + dist * bis
            pts = w[None, :]
            ok = True
            for o in others:
                d = float(np.min(_ref_edge_distances(w, o)))
                if point_in_polygon(w, o) or d - r < buffer_m - 1e-9:
                    ok = False
                    break
            if ok and world.bound_edges.n_poly:
                assert world.bounds is not None
                bc = float(np.min(_ref_edge_distances(w, world.bounds))) - world.footprint_radius_m
                ok = bool(world.clearance(pts)[0] > 0.0) and bc >= buffer_m - 1e-9
            if ok:
                ok = bool(world.clearance(pts)[0] > 0.0)
            if ok:
                keep.append(w)
    cand = np.array(keep).reshape(-1, 2)
    return np.vstack([cand, world.goal.xy()[None, :]])


def _ref_edge_distances(p: np.ndarray, poly: np.ndarray) -> np.ndarray:
    a = poly
    b = np.roll(poly, -1, axis=0)
    d = b - a
    t = np.clip(np.einsum("ij,ij->i", p - a, d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-300), 0.0, 1.0)
    foot = a + t[:, None] * d
    return np.asarray(np.hypot(*(foot - p).T), dtype=float)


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


def _assert_tables_match(world: World, buffers: tuple[float, ...] = (0.3,), queries: int = 40) -> None:
    h = Heuristic(world, 1.0)
    _assert_edge_arrays_match(world, h)
    ref = _RefHeuristic(h)
    np.testing.assert_array_equal(h._visibility_matrix(), ref.visibility_matrix())
    C = ref.dijkstra()
    assert h.C.shape == C.shape and np.array_equal(h.C, C)
    for x in _query_points(h, np.random.default_rng(len(h.nodes)), queries):
        assert float(h.distance(x)).hex() == float(_ref_distance(h, ref, x)).hex(), x.tolist()
    for buf in buffers:
        got, want = waypoint_library(world, buf), _ref_waypoint_library(world, buf)
        assert got.shape == want.shape and np.array_equal(got, want), buf
    for poly in world.obstacles:
        corners, ref_corners = convex_corners(poly), _ref_convex_corners(poly)
        assert len(corners) == len(ref_corners)
        for (v, b), (rv, rb) in zip(corners, ref_corners, strict=True):
            assert np.array_equal(v, rv) and np.array_equal(b, rb)


@pytest.mark.parametrize("which", ["two_islands", "harbour"])
def test_scenario_tables_match_the_reference(which: str, request: pytest.FixtureRequest) -> None:
    sc: Scenario = request.getfixturevalue(which)
    _assert_tables_match(sc.world, (0.0, 0.1, 0.3, 1.0), queries=400)


@pytest.mark.parametrize("seed", range(40))
def test_random_small_world_tables_match_the_reference(seed: int) -> None:
    _assert_tables_match(_random_world(seed, 1 + seed % 7), (0.0, 0.3))


@pytest.mark.parametrize("seed", range(100, 106))
def test_random_large_world_tables_match_the_reference(seed: int) -> None:
    _assert_tables_match(_random_world(seed, 30))


def test_last_chunk_of_all_edges_matches_the_reference() -> None:
    """240 nodes: 28680 pairs, the last reference chunk of 8 pairs is tested against every edge."""
    rng = np.random.default_rng(7)
    obstacles = []
    for k in range(60):
        c = np.array([k % 10 * 2.2, k // 10 * 2.2]) + rng.uniform(0.0, 0.5, 2)
        s = rng.uniform(0.5, 1.5)
        obstacles.append(c + s * (np.array([[0.0, 0.0], [1.0, 0.0], [0.5, 0.9]]) if k == 0 else
                                  np.array([[0.0, 0.0], [1.0, 0.1], [0.9, 1.0], [-0.1, 0.8]])))
    world = World("chunks", Pose(-1.0, -1.0, 0.0), Goal(25.0, 5.0, 0.0), tuple(obstacles))
    h = Heuristic(world, 1.0)
    assert len(h.nodes) == 240
    _assert_tables_match(world)


def test_inner_polygons_of_flat_and_doubled_vertices_match_the_reference() -> None:
    """Zero-length edges (a doubled vertex) and flat vertices keep the vertex, as before (and give no
    waypoint); goal inside, on an edge and outside; no obstacles."""
    sq = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [2.0, 0.0], [2.0, 1.0], [0.0, 1.0]])
    for r in (0.0, 0.1, 0.5):
        got, want = inner_cspace_polygon(sq, r), _ref_inner_cspace_polygon(sq, r)
        assert got.shape == want.shape and np.array_equal(got, want)
    for goal in (Goal(1.0, 0.5, 0.0), Goal(1.0, 1.1, 0.0), Goal(3.5, 0.5, 0.2), Goal(-0.1, 0.5, 0.0)):
        for obstacles in ((sq,), (), (sq, sq + 3.0)):
            world = World("flat", Pose(-1.0, -1.0, 0.0), goal, obstacles, footprint_radius_m=0.1)
            _assert_tables_match(world, (0.0, 0.3))


@pytest.mark.parametrize("seed", [0, 3, 100, 101])
def test_any_subset_of_pairs_gets_its_matrix_entries(seed: int) -> None:
    """Heuristic._pairs_visible (what the Dijkstra distances test, a few pairs at a time) gives the reference
    matrix's entries for any subset of the node pairs in any order (each pair's chunk of the reference's
    4096 decides its edge pruning)."""
    world = _random_world(seed, 30 if seed >= 100 else 5)
    h = Heuristic(world, 1.0)
    vis = _RefHeuristic(h).visibility_matrix()
    iu, ju = np.triu_indices(len(h.nodes), 1)
    rng = np.random.default_rng(seed)
    for size in (1, 7, 300, len(iu)):
        k = rng.permutation(len(iu))[:size]
        np.testing.assert_array_equal(h._pairs_visible(iu[k], ju[k]), vis[iu[k], ju[k]])


@pytest.mark.parametrize("seed", range(200, 212))
def test_large_coordinate_worlds_match_the_reference(seed: int) -> None:
    """Far from the origin (and scaled) the crossing products carry rounding near eps: the pruning,
    chunking and margin filters still give the reference's matrix and distances."""
    w0 = _random_world(seed, 30 if seed % 3 == 0 else 1 + seed % 7)
    off, scale = [(1e4, 1.0), (1e6, 1.0), (3e7, 1.0), (0.0, 1e-3), (1e5, 10.0), (0.0, 50.0)][seed % 6]
    g = w0.goal
    world = World(w0.name, Pose(off, off, 0.0), Goal(g.x_m * scale + off, g.y_m * scale + off, g.radius_m * scale),
                  tuple(o * scale + off for o in w0.obstacles), None if w0.bounds is None else w0.bounds * scale + off,
                  footprint_radius_m=w0.footprint_radius_m * scale)
    _assert_tables_match(world, (0.3 * scale,))


@pytest.mark.parametrize("seed", [1, 2, 5, 100, 201, 204])
def test_segments_clear_matches_the_reference(seed: int) -> None:
    """Heuristic.segments_clear (both paths: every edge for a few segments, the pruned test for many)
    against the reference copy, on segments between free points, graph nodes and edge points."""
    world = _random_world(seed, 30 if seed in (100, 204) else 1 + seed % 7)
    if seed > 200:  # far from the origin
        world = World(world.name, world.start, Goal(world.goal.x_m + 1e5, world.goal.y_m, world.goal.radius_m),
                      tuple(o + np.array([1e5, 0.0]) for o in world.obstacles), None,
                      footprint_radius_m=world.footprint_radius_m)
    h = Heuristic(world, 1.0)
    ref = _RefHeuristic(h)
    rng = np.random.default_rng(seed)
    pts = np.array(_query_points(h, rng, 120))
    for k in (1, 3, 8, 40, len(pts)):
        i, j = rng.integers(0, len(pts), (2, k))
        np.testing.assert_array_equal(h.segments_clear(pts[i], pts[j]), ref.segments_clear(pts[i], pts[j]))


@pytest.mark.parametrize("seed", range(8))
def test_nearest_candidate_test_is_the_one_shot_test(seed: int) -> None:
    """On small graphs Heuristic._sees(x, q) (scalar) is _visible_nodes(x)[q] for every node."""
    world = _random_world(seed, 1 + seed % 4)
    h = Heuristic(world, 1.0)
    assert h._node_sides is not None
    for x in _query_points(h, np.random.default_rng(seed), 30):
        x0, y0 = float(x[0]), float(x[1])
        assert [h._sees(x0, y0, q) for q in range(len(h._C_finite))] == h._visible_nodes(x0, y0).tolist()


# --- reference copies of the former waypoint_fan and Planner._extensions (fixed-trim bounds) ---------------


def _ref_waypoint_fan(turns: list[TurnCircle], start: Pose, targets: np.ndarray,
                      skip_within_m: float | None = None) -> WaypointFan:
    x0, y0, psi0 = start.x_m, start.y_m, start.psi_rad
    c0, s0 = math.cos(psi0), math.sin(psi0)
    centres = [(x0 + c0 * t.bx - s0 * t.by, y0 + s0 * t.bx + c0 * t.by) for t in turns]
    cos, atan2, asin, hypot, pi = math.cos, math.atan2, math.asin, math.hypot, math.pi
    out_k: list[int] = []
    out_j: list[int] = []
    out_tau: list[float] = []
    out_x: list[float] = []
    out_y: list[float] = []
    out_psi: list[float] = []
    for k, (wx, wy) in enumerate(targets.tolist()):
        if skip_within_m is not None and hypot(wx - x0, wy - y0) < skip_within_m:
            continue
        for j, t in enumerate(turns):
            cx, cy = centres[j]
            dx, dy = wx - cx, wy - cy
            dist = hypot(dx, dy)
            if dist < 1e-12:
                continue
            ratio = t.rho_sin / dist
            if abs(ratio) > 1.0:
                continue
            delta = atan2(dy, dx)
            a = asin(ratio)
            r = t.nu[2]
            period = t.period
            best: float | None = None
            for psi in (delta - a, delta - pi + a):
                if dist * cos(delta - psi) <= t.rho_cos + 1e-9:
                    continue
                tau = ((psi - psi0) / r) % period
                if tau > period - 1e-9:
                    tau = 0.0
                if best is None or tau < best:
                    best = tau
            if best is None:
                continue
            bx, by, dpsi = displacement(t.nu, best)
            out_k.append(k)
            out_j.append(j)
            out_tau.append(best)
            out_x.append(x0 + c0 * bx - s0 * by)
            out_y.append(y0 + s0 * bx + c0 * by)
            out_psi.append(psi0 + dpsi)
    starts = np.array([out_x, out_y]).T.reshape(-1, 2)
    ends = np.asarray(targets, dtype=float)[out_k].reshape(-1, 2)
    legs: list[float] = np.hypot(ends[:, 0] - starts[:, 0], ends[:, 1] - starts[:, 1]).tolist()
    return WaypointFan(out_k, out_j, out_tau, out_x, out_y, out_psi, starts, ends, legs)


def _fan_key(f: WaypointFan) -> tuple[object, ...]:
    return (f.target, f.turn, [v.hex() for v in f.tau], [v.hex() for v in f.x1], [v.hex() for v in f.y1],
            [v.hex() for v in f.psi1], f.starts.shape, f.starts.tobytes(), f.ends.shape, f.ends.tobytes(),
            [v.hex() for v in f.leg_m])


def _ref_fixed_bounds(p: Planner, pose: Pose, world: World) -> list[float]:
    x, y, psi = pose.x_m, pose.y_m, pose.psi_rad
    c, s = math.cos(psi), math.sin(psi)
    bx, by = np.asarray(p._fixed_bx), np.asarray(p._fixed_by)   # the former arrays
    goal = world.goal
    dist = np.hypot((x + c * bx - s * by) - goal.x_m, (y + s * bx + c * by) - goal.y_m)
    # the straight-line parts of the heuristic: over U_max, and the progress bound (planner.progress)
    pb = p.progress
    out: list[float] = np.maximum(np.maximum(dist - goal.radius_m, 0.0) / p.u_max,
                                  np.maximum((dist - goal.radius_m) - pb.slack_m, 0.0) / pb.speed_mps).tolist()
    return out


@pytest.mark.parametrize("which", ["two_islands", "harbour"])
def test_waypoint_fans_and_extensions_match_the_reference(which: str, request: pytest.FixtureRequest) -> None:
    """waypoint_fan (every turn trim of the library, targets at the start, on and inside turning circles,
    at a circle's centre) and a node's extensions (fixed-trim bounds, legs) against the former code."""
    sc: Scenario = request.getfixturevalue(which)
    lib = TrimLibrary(sc.vessel)
    planner = Planner(lib)
    world = sc.world
    tables = planner._tables(world, planner._map_key(world))
    circles = [c for c in (TurnCircle.of(lib[ch]) for ch in "abcdefghi") if c is not None]
    rng = np.random.default_rng(11)
    lo, hi = tables.wps.min(axis=0) - 1.0, tables.wps.max(axis=0) + 1.0
    wraps = 0
    for trial in range(150):
        start = Pose(*(float(v) for v in rng.uniform(lo, hi)), float(rng.uniform(-7.0, 7.0)))
        c0, s0 = math.cos(start.psi_rad), math.sin(start.psi_rad)
        t = circles[trial % len(circles)]
        centre = [start.x_m + c0 * t.bx - s0 * t.by, start.y_m + s0 * t.bx + c0 * t.by]
        near = centre + rng.normal(0.0, 0.5 * abs(t.rho_sin) + 1e-3, (3, 2))
        targets = np.vstack([tables.wps, [[start.x_m, start.y_m]], [centre], near, rng.uniform(lo, hi, (5, 2))])
        for turns, skip in ((circles, 1e-6), (planner._circles, 1e-6), (circles[:1], None)):
            got, want = waypoint_fan(turns, start, targets, skip), _ref_waypoint_fan(turns, start, targets, skip)
            assert _fan_key(got) == _fan_key(want)
        # from a turn's end, already aligned with its target: tau near 0 or a whole period (the wrap)
        i = trial % len(want.target)
        aligned = Pose(want.x1[i], want.y1[i], want.psi1[i])
        turn = [circles[want.turn[i]]]
        got, want = waypoint_fan(turn, aligned, targets, 1e-6), _ref_waypoint_fan(turn, aligned, targets, 1e-6)
        assert _fan_key(got) == _fan_key(want)
        wraps += sum(tau == 0.0 or tau > 0.99 * turn[0].period for tau in want.tau)
        tables.children.clear()
        ext = planner._extensions(start, tables, lib.cfg.planner.trim_duration_s, world)
        n_fixed = len(lib.cfg.planner.trims)
        assert [h0.hex() for _, h0, _ in ext[:n_fixed]] == [v.hex() for v in _ref_fixed_bounds(planner, start, world)]
        fan = _ref_waypoint_fan(planner._circles, start, tables.wps, skip_within_m=1e-6)
        ok = _RefHeuristic(tables.heur).segments_clear(fan.starts, fan.ends) if fan.target else np.zeros(0, dtype=bool)
        legs = [(fan.tau[i] + fan.leg_m[i] / lib["b"].u_r, tables.h_wp[fan.target[i]], fan.target[i], fan.turn[i])
                for i in range(len(fan.target)) if ok[i] and fan.leg_m[i] >= 1e-6]
        assert [(T, h0, c.wp, planner._turns.index(c.turn)) for T, h0, c in ext[n_fixed:]] == legs
        assert all(_fan_key(c.fan) == _fan_key(fan) for _, _, c in ext[n_fixed:] if c.fan is not None)
    assert wraps > 50
