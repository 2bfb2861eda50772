"""Visibility-graph heuristic (paper IV-C, eq 11): admissible against an independent upper bound on
the true shortest collision-free path, zero on the goal region, and 1/U_max-Lipschitz."""

from __future__ import annotations

import math

import numpy as np
import pytest
from _planning_helpers import GoalDistances, outer_cspace_pieces, shortest_path_length
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from planner.detour import DetourBound
from planner.heuristic import Heuristic
from planner.inner_cspace import inner_cspace_polygon
from planner.world import Goal, Pose, World

PROPS = settings(max_examples=12, deadline=None, database=None, derandomize=True,
                 suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
U_MAX = 0.15664113886477424  # the built-in vessel's fastest trim over ground; any positive value works

coord = st.floats(-2.5, 2.5, allow_nan=False)


@st.composite
def polygon(draw: st.DrawFn) -> np.ndarray:
    cx = draw(st.floats(0.8, 4.2))
    cy = draw(st.floats(-1.8, 1.8))
    n = draw(st.integers(3, 7))
    # star-shaped polygon around (cx, cy): sorted angles, random radii (non-convex in general);
    # 'convex' draws keep one radius (a regular-ish polygon)
    convex = draw(st.booleans())
    gaps = draw(st.lists(st.floats(0.3, 1.0), min_size=n, max_size=n))
    ang = np.cumsum(gaps) / sum(gaps) * 2 * math.pi + draw(st.floats(0, 2 * math.pi))
    if convex:
        rad = np.full(n, draw(st.floats(0.15, 0.8)))
    else:
        rad = np.array(draw(st.lists(st.floats(0.1, 0.9), min_size=n, max_size=n)))
    pts = np.stack([cx + rad * np.cos(ang), cy + rad * np.sin(ang)], axis=1)
    area = 0.5 * float(np.dot(pts[:, 0], np.roll(pts[:, 1], -1)) - np.dot(pts[:, 1], np.roll(pts[:, 0], -1)))
    assume(abs(area) > 1e-3)
    return pts


@st.composite
def worlds(draw: st.DrawFn) -> tuple[World, list[np.ndarray]]:
    polys = draw(st.lists(polygon(), min_size=2, max_size=5))
    radius = draw(st.floats(0.02, 0.3))
    goal_r = draw(st.sampled_from([0.0, 0.2]))
    gx, gy = draw(st.floats(4.5, 5.5)), draw(st.floats(-2.0, 2.0))
    w = World("random", Pose(0.0, 0.0, 0.0), Goal(gx, gy, goal_r), tuple(polys), footprint_radius_m=radius)
    pieces = [q for o in w.obstacles for q in outer_cspace_pieces(o, radius)]
    return w, pieces


def _free(p: np.ndarray, world: World, margin: float = 0.02) -> bool:
    """Outside the true C-space obstacles by a margin larger than the 16-gon's excess (r (1/cos(pi/16) - 1))."""
    return bool(world.clearance(p[None, :])[0] > margin)


def _free_queries(world: World, pieces: list[np.ndarray],
                  queries: list[tuple[float, float]]) -> list[tuple[np.ndarray, float]]:
    """(x, the exact shortest path from x to the goal's centre round the outer (16-gon) C-space pieces) for each
    query in free space with a finite one (one enclosed in the outer approximation has no bound to compare with);
    hypothesis rejects the example when the goal is not free or no query is left."""
    assume(_free(world.goal.xy(), world))
    ub_of = GoalDistances(world.goal.xy(), pieces)
    out = []
    for q in queries:
        x = np.array(q)
        if _free(x, world) and math.isfinite(ub := ub_of(x)):
            out.append((x, ub))
    assume(out)
    return out


def _check_admissible(world: World, pieces: list[np.ndarray], queries: list[tuple[float, float]]) -> None:
    h = Heuristic(world, U_MAX)
    for x, ub in _free_queries(world, pieces, queries):
        ub = max(0.0, ub - world.goal.radius_m)  # a path to the centre enters the region a radius earlier
        hx = h(x)
        assert hx * U_MAX <= ub + 1e-7, (x.tolist(), hx * U_MAX, ub)
        assert math.isclose(h.distance(x), hx * U_MAX, rel_tol=1e-12, abs_tol=1e-12)


QUERIES = st.lists(st.tuples(st.floats(-0.5, 5.5), coord), min_size=3, max_size=8)


@PROPS
@given(worlds(), QUERIES)
def test_heuristic_never_exceeds_an_upper_bound_on_the_shortest_path(wp: tuple[World, list[np.ndarray]],
                                                                    queries: list[tuple[float, float]]) -> None:
    """h(x) <= exact shortest path around outer (16-gon) C-space approximations >= true shortest path."""
    _check_admissible(*wp, queries)


def _check_detour(world: World, pieces: list[np.ndarray], queries: list[tuple[float, float]]) -> None:
    """planner.detour: e* - r <= (the length of any free path from x to the goal's centre) - r, since every point q
    of a path of length l has |x - q| + |q - g| <= l: against the exact shortest path round the outer pieces."""
    g = world.goal
    bound = DetourBound([inner_cspace_polygon(o, world.footprint_radius_m) for o in world.obstacles],
                        (g.x_m, g.y_m), g.radius_m)
    for x, ub in _free_queries(world, pieces, queries):
        d = bound.distance(float(x[0]), float(x[1]))
        assert d <= ub - g.radius_m + 1e-7, (x.tolist(), d, ub - g.radius_m)


@PROPS
@given(worlds(), QUERIES)
def test_detour_bound_never_exceeds_the_shortest_path(wp: tuple[World, list[np.ndarray]],
                                                      queries: list[tuple[float, float]]) -> None:
    _check_detour(*wp, queries)


@pytest.mark.slow
@settings(PROPS, max_examples=150)
@given(worlds(), QUERIES)
def test_detour_bound_never_exceeds_the_shortest_path_many_worlds(wp: tuple[World, list[np.ndarray]],
                                                                  queries: list[tuple[float, float]]) -> None:
    _check_detour(*wp, queries)


def test_detour_bound_on_an_island_across_the_line() -> None:
    """A 2 m island on the straight line 10 m ahead: the two chords round its west side, e* = the largest
    |x - v| + |v - g| over its west corners, 0.53 m more than the straight line (3.5 s at U); the island to one
    side of the line, or one reaching into the goal circle, gives nothing (-inf)."""
    box = np.array([[9.0, -1.0], [11.0, -1.0], [11.0, 1.0], [9.0, 1.0]])
    goal = Goal(20.0, 0.0, 0.25)
    bound = DetourBound([inner_cspace_polygon(box, 0.15)], (goal.x_m, goal.y_m), goal.radius_m)
    d = bound.distance(8.0, 0.0)
    corners = inner_cspace_polygon(box, 0.15)
    west = corners[corners[:, 1] < 0.0]
    expect = float(np.max(np.hypot(west[:, 0] - 8.0, west[:, 1]) + np.hypot(west[:, 0] - 20.0, west[:, 1]))) - 0.25
    assert math.isclose(d, expect, rel_tol=1e-9) and d > 12.0 - 0.25 + 0.5
    assert bound.distance(8.0, 3.0) == -math.inf            # the line to the goal passes east of the island
    near = DetourBound([inner_cspace_polygon(box + [9.0, 0.0], 0.15)], (goal.x_m, goal.y_m), goal.radius_m)
    assert near.n_poly == 0                                 # within the goal circle's reach: left out


@pytest.mark.slow
@settings(PROPS, max_examples=150)
@given(worlds(), QUERIES)
def test_heuristic_admissible_many_worlds(wp: tuple[World, list[np.ndarray]], queries: list[tuple[float, float]]) -> None:
    _check_admissible(*wp, queries)


@PROPS
@given(worlds(), st.floats(0.0, 1.0), st.floats(0.0, 2 * math.pi))
def test_heuristic_is_zero_on_the_goal_region(wp: tuple[World, list[np.ndarray]], frac: float, ang: float) -> None:
    world, _ = wp
    g = world.goal
    assume(_free(g.xy(), world))
    h = Heuristic(world, U_MAX)
    assert h(g.xy()) == 0.0
    p = g.xy() + frac * g.radius_m * np.array([math.cos(ang), math.sin(ang)])
    if h.visible(p, g.xy()):
        assert h(p) <= 1e-12


@PROPS
@given(worlds(), st.lists(st.tuples(st.floats(-0.5, 5.5), coord), min_size=4, max_size=8))
def test_heuristic_is_lipschitz_along_free_segments(wp: tuple[World, list[np.ndarray]],
                                                   pts: list[tuple[float, float]]) -> None:
    """Consistency: h(x) <= |x - y| / U_max + h(y) for every pair that sees each other."""
    world, _ = wp
    h = Heuristic(world, U_MAX)
    P = [np.array(p) for p in pts if _free(np.array(p), world)]
    vals = [h(p) for p in P]
    pairs = 0
    for i in range(len(P)):
        for j in range(len(P)):
            if i != j and math.isfinite(vals[j]) and h.visible(P[i], P[j]):
                step = float(np.hypot(*(P[i] - P[j]))) / U_MAX
                assert vals[i] <= vals[j] + step + 1e-9, (P[i].tolist(), P[j].tolist(), vals[i], vals[j], step)
                pairs += 1
    assume(pairs > 0)


def test_upper_bound_helper_is_exact_on_a_known_case() -> None:
    """Self-check of the reference: zero radius, one square between start and goal."""
    sq = np.array([[1.0, -0.5], [2.0, -0.5], [2.0, 0.5], [1.0, 0.5]])
    L = shortest_path_length(np.array([0.0, 0.0]), np.array([3.0, 0.0]), [sq])
    assert math.isclose(L, 2 * math.hypot(1.0, 0.5) + 1.0, rel_tol=1e-12)
    assert math.isclose(shortest_path_length(np.array([0.0, 2.0]), np.array([3.0, 2.0]), [sq]), 3.0)
    G = GoalDistances(np.array([3.0, 0.0]), [sq])
    assert math.isclose(G(np.array([0.0, 0.0])), L, rel_tol=1e-12)
    # a disc-footprint bound: the 16-gon pieces exceed the exact rounded path by under 2 %
    w = World("sq", Pose(0.0, 0.0, 0.0), Goal(3.0, 0.0, 0.0), (sq,), footprint_radius_m=0.2)
    G = GoalDistances(np.array([3.0, 0.0]), outer_cspace_pieces(sq, 0.2))
    exact_lb = Heuristic(w, 1.0).distance(np.array([0.0, 0.0]))
    assert exact_lb <= G(np.array([0.0, 0.0])) <= 1.02 * exact_lb
