"""The heuristic's fast visibility tests against the reference copy of the former code
(_planning_tables_ref._RefHeuristic) on seeded random worlds: Heuristic._pairs_visible for any subset of
node pairs, Heuristic.segments_clear on both its paths (also far from the origin), and the scalar
nearest-candidate test Heuristic._sees against the one-shot Heuristic._visible_nodes."""

from __future__ import annotations

import numpy as np
import pytest
from _planning_tables_ref import _query_points, _random_world, _RefHeuristic

from planner.heuristic import Heuristic
from planner.world import Goal, World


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

