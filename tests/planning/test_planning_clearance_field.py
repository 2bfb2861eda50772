"""The clearance grid is filled lazily, tile by tile, as queries reach it: every node must hold, bit for bit,
what the eager build computed (below, a copy of it as the reference), whatever the order of the queries that
filled it; the queries must answer as they did on the eager grid."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.scenario import load_scenario
from planner.geometry import EdgeSet
from planner.world import FIELD_CAP_M, ClearanceField, Goal, Pose, World


def eager_values(world: World, step: float = 0.05) -> tuple[float, float, np.ndarray]:
    """(x0, y0, values): the eager ClearanceField.build this module replaced, unchanged but for the return."""
    pts = [o for o in world.obstacles]
    if world.bounds is not None:
        pts.append(world.bounds)
    if not pts:
        return 0.0, 0.0, np.full((1, 1), np.inf)
    allv = np.vstack(pts)
    pad = 2.0
    lo = allv.min(axis=0) - (0.0 if world.bounds is not None else pad)
    hi = allv.max(axis=0) + (0.0 if world.bounds is not None else pad)
    nx = int(np.ceil((hi[0] - lo[0]) / step)) + 1
    ny = int(np.ceil((hi[1] - lo[1]) / step)) + 1
    gx = lo[0] + step * np.arange(nx)
    gy = lo[1] + step * np.arange(ny)
    r = world.footprint_radius_m
    vals = np.full((nx, ny), FIELD_CAP_M)
    reach = FIELD_CAP_M + r + step
    for poly in world.obstacles:
        i0 = max(0, int(math.floor((float(poly[:, 0].min()) - reach - lo[0]) / step)))
        i1 = min(nx, int(math.ceil((float(poly[:, 0].max()) + reach - lo[0]) / step)) + 1)
        j0 = max(0, int(math.floor((float(poly[:, 1].min()) - reach - lo[1]) / step)))
        j1 = min(ny, int(math.ceil((float(poly[:, 1].max()) + reach - lo[1]) / step)) + 1)
        if i0 >= i1 or j0 >= j1:
            continue
        X, Y = np.meshgrid(gx[i0:i1], gy[j0:j1], indexing="ij")
        nodes = np.stack([X.ravel(), Y.ravel()], axis=1)
        d, inside = EdgeSet.from_polygons([poly]).min_distance_points(nodes)
        c = (np.where(inside, -d, d) - r).reshape(i1 - i0, j1 - j0)
        np.minimum(vals[i0:i1, j0:j1], c, out=vals[i0:i1, j0:j1])
    if world.bounds is not None:
        hp = world.bound_halfplanes
        if hp is not None:
            (nrm, off) = hp
            dist_in = np.min(gx[:, None, None] * nrm[None, None, :, 0] + gy[None, :, None] * nrm[None, None, :, 1]
                             - off[None, None, :], axis=2)
            c = dist_in - r - 1e-12
            out = dist_in <= 0.0
            if out.any():
                io, jo = np.nonzero(out)
                d, inside = world.bound_edges.min_distance_points(np.stack([gx[io], gy[jo]], axis=1))
                c[io, jo] = np.where(inside, d, -d) - r
        else:
            X, Y = np.meshgrid(gx, gy, indexing="ij")
            nodes = np.stack([X.ravel(), Y.ravel()], axis=1)
            d, inside = world.bound_edges.min_distance_points(nodes)
            c = (np.where(inside, d, -d) - r).reshape(nx, ny)
        np.minimum(vals, c, out=vals)
    return float(lo[0]), float(lo[1]), vals


def _star(rng: np.random.Generator, centre: np.ndarray, r_lo: float, r_hi: float, n: int) -> np.ndarray:
    """A simple polygon, star-shaped around `centre` (often not convex)."""
    ang = np.sort(rng.uniform(0.0, 2 * np.pi, n))
    rad = rng.uniform(r_lo, r_hi, n)
    return centre + np.stack([rad * np.cos(ang), rad * np.sin(ang)], axis=1)


def random_world(seed: int) -> World:
    """Obstacles of 3 to 7 vertices (some crossing the bounds) inside non-convex (L-shaped) bounds."""
    rng = np.random.default_rng(seed)
    bounds = np.array([[0.0, 0.0], [9.0, 0.0], [9.0, 3.0], [4.0, 3.0], [4.0, 7.0], [0.0, 7.0]])
    obs = tuple(_star(rng, rng.uniform([-0.5, -0.5], [9.5, 7.5]), 0.1, 1.2, int(rng.integers(3, 8))) for _ in range(9))
    return World("random", Pose(0.5, 0.5, 0.0), Goal(8.0, 1.5, 0.3), obs, bounds, (), 0.15)


def worlds() -> list[World]:
    no_bounds = World("no-bounds", Pose(0, 0, 0), Goal(5, 0, 0.3),
                      (np.array([[1.0, -0.5], [2.0, -0.5], [2.0, 0.5], [1.0, 0.5]]),
                       np.array([[3.0, 1.0], [4.0, 0.2], [4.5, 1.5]])), None, (), 0.1)
    return [load_scenario("harbour").world, load_scenario("two-islands").world, random_world(3), random_world(8),
            no_bounds, World("empty", Pose(0, 0, 0), Goal(5, 0, 0.3), (), None, (), 0.1)]


def _bit_equal(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and a.dtype == b.dtype and bool(np.all(a == b)) and a.tobytes() == b.tobytes()


def test_the_random_worlds_take_the_non_convex_bounds_path() -> None:
    w = random_world(3)
    assert w.bounds is not None and w.bound_halfplanes is None
    assert load_scenario("harbour").world.bound_halfplanes is not None


@pytest.mark.parametrize("world", worlds(), ids=lambda w: w.name)
def test_a_lazily_filled_grid_is_the_eager_grid_node_for_node_whatever_the_query_order(world: World) -> None:
    x0, y0, want = eager_values(world)
    f = ClearanceField.build(world)
    assert (f.x0, f.y0, f.nx, f.ny, f.step) == (x0, y0, want.shape[0], want.shape[1], 0.05)
    rng = np.random.default_rng(11)
    span_lo = np.array([f.x0, f.y0]) - 1.0
    span_hi = np.array([f.x0 + f.step * f.nx, f.y0 + f.step * f.ny]) + 1.0
    half_diag = 0.7072 * f.step
    # fill part of the grid by scalar and vectorised queries in a random order, each answered as on the eager grid
    for _ in range(40):
        pts = rng.uniform(span_lo, span_hi, size=(int(rng.integers(1, 30)), 2))
        i = np.rint((pts[:, 0] - f.x0) / f.step).astype(np.int64)
        j = np.rint((pts[:, 1] - f.y0) / f.step).astype(np.int64)
        ok = (i >= 0) & (j >= 0) & (i < f.nx) & (j < f.ny)
        v = np.where(ok, want[np.clip(i, 0, f.nx - 1), np.clip(j, 0, f.ny - 1)], np.nan)
        lo, hi = f.value_bounds(pts)
        assert _bit_equal(lo, np.where(ok, v - half_diag, -math.inf))
        assert _bit_equal(hi, np.where(ok & (v < FIELD_CAP_M), v + half_diag, math.inf))
        assert _bit_equal(f.lower_bounds(pts), lo)
        lo_l, hi_l = f.value_bounds_lists(pts[:, 0].tolist(), pts[:, 1].tolist())
        assert _bit_equal(np.array(lo_l), lo) and _bit_equal(np.array(hi_l), hi)
        for (x, y), ik, jk, okk in zip(pts.tolist(), i.tolist(), j.tolist(), ok.tolist(), strict=True):
            expect = (want[ik, jk] - math.hypot(x - (f.x0 + ik * f.step), y - (f.y0 + jk * f.step)) - 1e-12
                      if okk else -math.inf)
            assert f.lower_bound(x, y) == expect
    assert _bit_equal(np.asarray(f.values), want)
    # another field of the map, filled in another order (the whole grid at once): the same bits
    assert _bit_equal(np.asarray(ClearanceField.build(world).values), want)


def test_the_scalar_bounds_are_value_bounds_at_cell_edges_and_off_the_grid() -> None:
    """value_bounds_lists: value_bounds' numbers at points half-way between nodes (round half to even, as
    np.rint), just off each side of the grid, far off, at +/-inf and NaN (all off the grid: -inf, inf)."""
    f = ClearanceField.build(load_scenario("two-islands").world)
    xs = [f.x0 + (k + 0.5) * f.step for k in range(-2, 6)] + [f.x0 - 0.6 * f.step, f.x0 + (f.nx - 0.4) * f.step,
                                                              -1e300, 1e300, math.inf, -math.inf, math.nan]
    ys = [f.y0 + (f.ny // 2 + k * 0.5) * f.step for k in range(8)] + [f.y0 + f.step] * 7
    pts = np.array([xs, ys]).T
    with np.errstate(invalid="ignore"):
        lo, hi = f.value_bounds(pts)
    lo_l, hi_l = f.value_bounds_lists(xs, ys)
    assert _bit_equal(np.array(lo_l), lo) and _bit_equal(np.array(hi_l), hi)
    assert np.isfinite(lo[:8]).sum() >= 4 and np.isneginf(lo[8:]).all()


def test_the_grid_is_read_only_and_shared_with_the_tiles_computed_so_far() -> None:
    w = load_scenario("two-islands").world.with_start(Pose(0.0, 0.0, 0.0))
    f = w.clearance_field()
    before = f.lower_bound(1.0, 0.5)
    assert w.with_start(Pose(0.5, 0.0, 0.0)).clearance_field() is f
    v = f.values
    with pytest.raises(ValueError):
        v[0, 0] = 0.0
    assert f.lower_bound(1.0, 0.5) == before
