"""Planar geometry against brute force: nearest points, containment, half-planes, segment distances,
and the world's signed clearance (with its grid lower bound)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.geometry import EdgeSet, convex_halfplanes, point_in_polygon, polygon_area, segment_distance
from planner.world import Goal, MovingObstacle, Pose, World

SQUARE = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [0.0, 1.0]])
L_SHAPE = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 1.0], [1.0, 1.0], [1.0, 3.0], [0.0, 3.0]])   # non-convex
TRIANGLE = np.array([[4.0, 4.0], [6.0, 4.5], [4.5, 6.0]])


def point_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[float, np.ndarray]:
    v = b - a
    t = 0.0 if v @ v == 0 else min(1.0, max(0.0, float((p - a) @ v / (v @ v))))
    q = a + t * v
    return float(np.hypot(*(p - q))), q


def brute_nearest(p: np.ndarray, poly: np.ndarray) -> tuple[float, np.ndarray]:
    best = (math.inf, poly[0])
    for i in range(len(poly)):
        d, q = point_segment(p, poly[i], poly[(i + 1) % len(poly)])
        if d < best[0]:
            best = (d, q)
    return best


def test_polygon_area_is_signed() -> None:
    assert polygon_area(SQUARE) == 2.0
    assert polygon_area(SQUARE[::-1]) == -2.0
    assert polygon_area(L_SHAPE) == 5.0


def test_point_in_polygon_on_known_points() -> None:
    assert point_in_polygon(np.array([1.0, 0.5]), SQUARE)
    assert not point_in_polygon(np.array([2.5, 0.5]), SQUARE)
    assert point_in_polygon(np.array([0.5, 2.5]), L_SHAPE)
    assert not point_in_polygon(np.array([2.0, 2.0]), L_SHAPE)     # in the notch of the L
    assert point_in_polygon(np.array([1.0, 0.5]), SQUARE[::-1])      # orientation does not matter


def test_edge_set_nearest_matches_brute_force() -> None:
    polys = [SQUARE, L_SHAPE[::-1].copy(), TRIANGLE]                  # mixed orientation, padded edge rows
    es = EdgeSet.from_polygons(polys)
    assert es.n_poly == 3 and es.start.shape == (3, 6, 2)
    rng = np.random.default_rng(0)
    for p in rng.uniform(-1.0, 7.0, size=(300, 2)):
        q, dist, inside, _, _ = es.nearest(p)
        for j, poly in enumerate(polys):
            d_ref, q_ref = brute_nearest(p, poly)
            assert dist[j] == pytest.approx(d_ref, abs=1e-12)
            assert float(np.hypot(*(q[j] - p))) == pytest.approx(d_ref, abs=1e-12)
            assert bool(inside[j]) == point_in_polygon(p, poly)
        d_all, in_any = es.min_distance_points(p[None, :])
        assert d_all[0] == pytest.approx(min(brute_nearest(p, v)[0] for v in polys), abs=1e-12)
        assert bool(in_any[0]) == any(point_in_polygon(p, v) for v in polys)


def test_edge_set_rows_offsets_and_broad_phase() -> None:
    es = EdgeSet.from_polygons([SQUARE, TRIANGLE])
    p = np.array([3.0, 3.0])
    off = np.array([[1.0, 2.0], [-1.0, -1.0]])
    q, dist, _, _, _ = es.nearest(p, off)
    assert dist[0] == pytest.approx(brute_nearest(p, SQUARE + off[0])[0], abs=1e-12)
    assert dist[1] == pytest.approx(brute_nearest(p, TRIANGLE + off[1])[0], abs=1e-12)
    q1, d1, _, _, _ = es.nearest(p, off, np.array([1]))
    assert d1.shape == (1,) and d1[0] == dist[1]
    # the bounding-box broad phase keeps every polygon within reach (and may keep more)
    for reach in (0.5, 1.5, 3.0, 10.0):
        rows = set(es.candidates(p, reach).tolist())
        for j, poly in enumerate((SQUARE, TRIANGLE)):
            if brute_nearest(p, poly)[0] <= reach:
                assert j in rows


def test_convex_halfplanes() -> None:
    N, c = convex_halfplanes(SQUARE)
    np.testing.assert_allclose(np.hypot(N[:, 0], N[:, 1]), 1.0)
    rng = np.random.default_rng(1)
    for p in rng.uniform([0, 0], [2, 1], size=(100, 2)):
        sd = N @ p - c
        assert np.all(sd >= -1e-12)
        assert sd.min() == pytest.approx(brute_nearest(p, SQUARE)[0], abs=1e-12)
    assert np.any(N @ np.array([3.0, 0.5]) - c < 0)
    assert convex_halfplanes(L_SHAPE) is None
    assert convex_halfplanes(TRIANGLE) is not None


@settings(max_examples=150, deadline=None, database=None)
@given(pts=st.lists(st.floats(-3.0, 3.0), min_size=8, max_size=8))
def test_segment_distance_matches_dense_sampling(pts: list[float]) -> None:
    a, b, c, d = (np.array(pts[i:i + 2]) for i in range(0, 8, 2))
    got = segment_distance(a, b, c, d)
    t = np.linspace(0.0, 1.0, 401)[:, None]
    P = a + t * (b - a)
    # exact distance from each sample of ab to the segment cd, then the minimum
    v = d - c
    L2 = float(v @ v)
    s = np.clip(((P - c) @ v) / L2, 0.0, 1.0) if L2 > 0 else np.zeros(len(P))
    ref = float(np.min(np.hypot(*(P - (c + s[:, None] * v)).T)))
    assert got >= -1e-15
    assert got <= ref + 1e-12                     # never more than an attained distance
    assert got >= ref - float(np.hypot(*(b - a))) / 400 - 1e-12   # and within one sample spacing of it


def test_segment_distance_known_cases() -> None:
    o = np.zeros(2)
    assert segment_distance(o, np.array([2.0, 2.0]), np.array([0.0, 2.0]), np.array([2.0, 0.0])) == 0.0   # crossing
    assert segment_distance(o, np.array([1.0, 0.0]), np.array([0.0, 1.0]), np.array([1.0, 1.0])) == 1.0   # parallel
    assert segment_distance(o, np.array([1.0, 0.0]), np.array([2.0, 0.0]), np.array([3.0, 0.0])) == 1.0   # collinear
    assert segment_distance(o, np.array([1.0, 0.0]), np.array([1.0, 0.0]), np.array([1.0, 5.0])) == 0.0   # touching
    assert segment_distance(o, o, np.array([3.0, 4.0]), np.array([3.0, 4.0])) == 5.0                     # two points


def test_world_clearance_is_signed_and_inflated() -> None:
    bounds = np.array([[-1.0, -1.0], [5.0, -1.0], [5.0, 4.0], [-1.0, 4.0]])
    mov = MovingObstacle(np.array([[3.0, 3.0], [3.5, 3.0], [3.5, 3.5], [3.0, 3.5]]), (0.0, -0.5))
    w = World("w", Pose(0, 0, 0), Goal(4, 0, 0.2), (SQUARE,), bounds, (mov,), 0.1)
    pts = np.array([[1.0, 0.5], [1.0, 1.5], [2.5, 0.5], [4.9, 2.0], [6.0, 0.0], [3.25, 2.25]])
    c0 = w.clearance(pts, 0.0)
    assert c0[0] == pytest.approx(-0.5 - 0.1)        # inside the square: minus the depth, minus the radius
    assert c0[1] == pytest.approx(0.5 - 0.1)
    assert c0[2] == pytest.approx(0.5 - 0.1)
    assert c0[3] == pytest.approx(0.1 - 0.1, abs=1e-12)   # 0.1 m from the bounds: the footprint touches
    assert c0[4] < 0.0                                # outside the bounds
    assert c0[5] == pytest.approx(0.75 - 0.1)         # west of the moving box at t = 0 ...
    c2 = w.clearance(pts, 2.0)
    assert c2[5] == pytest.approx(-0.25 - 0.1)        # ... which moved 1 m west (-y) by t = 2 s
    per_point = w.clearance(pts, np.array([0.0, 0.0, 0.0, 0.0, 0.0, 2.0]))
    np.testing.assert_allclose(per_point, np.r_[c0[:5], c2[5]])


def test_the_clearance_grid_is_a_lower_bound() -> None:
    bounds = np.array([[-1.0, -1.0], [5.0, -1.0], [5.0, 4.0], [-1.0, 4.0]])
    w = World("w", Pose(0, 0, 0), Goal(4, 0, 0.2), (SQUARE, L_SHAPE + 2.0), bounds, (), 0.15)
    field = w.clearance_field()
    rng = np.random.default_rng(4)
    pts = rng.uniform([-1.0, -1.0], [5.0, 4.0], size=(2000, 2))
    true = w.clearance(pts)
    lower = np.array([field.lower_bound(float(x), float(y)) for x, y in pts])
    assert np.all(lower <= true + 1e-12)
    assert np.median(true - lower) < 0.1              # and it is a useful bound, not -inf
    assert field.lower_bound(50.0, 50.0) == -math.inf


def test_polygon_distance_grid_is_each_polygons_own_min_distance_points_bit_for_bit() -> None:
    rng = np.random.default_rng(5)
    polys = [SQUARE, L_SHAPE, TRIANGLE]
    for _ in range(6):   # star-shaped, 3 to 8 vertices: padded edges in the shared layout
        n = int(rng.integers(3, 9))
        ang = np.sort(rng.uniform(0.0, 2 * np.pi, n))
        rad = rng.uniform(0.2, 2.0, n)
        polys.append(rng.uniform(-1.0, 6.0, 2) + np.stack([rad * np.cos(ang), rad * np.sin(ang)], axis=1))
    es = EdgeSet.from_polygons(polys)
    xs = np.linspace(-2.0, 7.0, 37)
    ys = -1.5 + 0.05 * np.arange(23) * 7.0
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    nodes = np.stack([X.ravel(), Y.ravel()], axis=1)
    for rows in (np.arange(len(polys)), np.array([7, 2, 4]), np.array([1]), np.array([0, 0])):
        d, inside = es.polygon_distance_grid(xs, ys, rows)
        assert d.shape == inside.shape == (len(rows), len(xs), len(ys))
        for c, k in enumerate(rows.tolist()):
            d1, in1 = EdgeSet.from_polygons([polys[k]]).min_distance_points(nodes)
            assert d[c].ravel().tobytes() == d1.tobytes()
            assert np.array_equal(inside[c].ravel(), in1)
    assert inside.any() and not inside.all()
