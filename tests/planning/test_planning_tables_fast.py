"""The per-(map, goal) tables' fast code against the code it replaced, kept here or in
_planning_tables_ref.py as a reference copy: the heuristic's inner polygons and edge arrays, visibility
matrix and Dijkstra distances, its distance queries, and the waypoint library (and convex corners), bit
for bit, on the built-in scenarios and on seeded random worlds (convex, non-convex, axis-aligned touching
and overlapping polygons, with and without bounds, several footprint radii, far from the origin and scaled)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from _planning_tables_ref import _query_points, _random_world, _ref_strictly_inside, _RefHeuristic

from autopilot.scenario import Scenario
from planner.geometry import point_in_polygon
from planner.heuristic import Heuristic, inner_cspace_polygon
from planner.waypoints import convex_corners, goal_waypoint, waypoint_library
from planner.world import Goal, Pose, World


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
    goal = goal_waypoint(world)   # the goal centre unless it lies in a C-space obstacle (test_planning_goal_blocked)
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
    return np.vstack([cand, goal_waypoint(world)[None, :]])


def _ref_edge_distances(p: np.ndarray, poly: np.ndarray) -> np.ndarray:
    a = poly
    b = np.roll(poly, -1, axis=0)
    d = b - a
    t = np.clip(np.einsum("ij,ij->i", p - a, d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-300), 0.0, 1.0)
    foot = a + t[:, None] * d
    return np.asarray(np.hypot(*(foot - p).T), dtype=float)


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

