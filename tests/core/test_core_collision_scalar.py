"""The scalar per-sample queries of planner.collision (used where a sample touches a handful of edges)
give exactly what the vectorised EdgeSet queries give: nearest point, distance, inside flag, edge,
edge parameter and convex-corner normals, with and without a moving-obstacle offset."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from autopilot.scenario import load_scenario
from planner.collision import _corner_at, _edge_tables, _nearest_one
from planner.geometry import EdgeSet

SQUARE = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [0.0, 1.0]])
L_SHAPE = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 1.0], [1.0, 1.0], [1.0, 3.0], [0.0, 3.0]])   # non-convex
TRIANGLE = np.array([[4.0, 4.0], [6.0, 4.5], [4.5, 6.0]])
ES = EdgeSet.from_polygons([SQUARE, L_SHAPE + 3.0, TRIANGLE])


@settings(max_examples=300, deadline=None)
@given(st.floats(-2.0, 8.0), st.floats(-2.0, 8.0), st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), st.booleans())
def test_scalar_nearest_equals_the_vectorised_query_bit_for_bit(px, py, ox, oy, moving) -> None:
    tab, corners = _edge_tables(ES)
    p = np.array([px, py])
    offset = np.tile([ox, oy], (ES.n_poly, 1)) if moving else None
    q, dist, inside, edge, tpar = ES.nearest(p, offset)
    for row in range(ES.n_poly):
        o = (ox, oy) if moving else (0.0, 0.0)
        qx, qy, d, ins, e, t = _nearest_one(tab[row], px, py, *o)
        assert (qx, qy, d, ins, e) == (q[row, 0], q[row, 1], dist[row], bool(inside[row]), int(edge[row]))
        assert abs(t - tpar[row]) == 0.0
        want = ES.corner_normals(row, int(edge[row]), float(tpar[row]))
        got = _corner_at(corners[row], len(tab[row]), e, t)
        if want is None:
            assert got is None
        else:
            assert got == (*want[0].tolist(), *want[1].tolist(), *want[2].tolist())


def test_the_tables_know_convex_and_reflex_vertices() -> None:
    _, corners = _edge_tables(ES)
    assert all(c is not None for c in corners[0])            # a square: four convex corners
    assert [c is None for c in corners[1]] == [False, False, False, True, False, False]  # the L's notch
    assert _edge_tables(ES)[0] is _edge_tables(ES)[0]         # built once


@settings(max_examples=300, deadline=None)
@given(st.floats(-60.0, 60.0), st.floats(-60.0, 60.0), st.floats(0.0, 30.0))
def test_the_scalar_bounds_broad_phase_implies_the_numpy_distances(px, py, reach) -> None:
    """World.inside_bounds_by says True only where every numpy half-plane distance (hp[0] @ p - hp[1], as
    condition_on_obstacles and far_from_everything compute it) is > reach, so they may skip that test."""
    world = load_scenario("harbour").world
    hp = world.bound_halfplanes
    assert hp is not None
    sd = hp[0] @ np.array([px, py]) - hp[1]
    if world.inside_bounds_by(px, py, reach):
        assert float(sd.min()) > reach
    else:
        assert float(sd.min()) <= reach + 1e-6 * (1.0 + abs(px) + abs(py) + float(np.abs(hp[1]).max()))
