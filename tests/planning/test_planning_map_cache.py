"""The static clearance grid is built once per map: a replan arrives as a new World (new start) of the
same map and reuses the Planner's grid; worlds derived with with_start / static share it; another map
gets its own."""

from __future__ import annotations

import numpy as np

from autopilot.scenario import load_scenario
from planner.risk import initial_state
from planner.search import Planner
from planner.trims import TrimLibrary
from planner.world import Pose, World


def test_a_replan_on_a_new_world_of_the_same_map_reuses_the_grid() -> None:
    sc = load_scenario("two-islands")
    planner = Planner(TrimLibrary(sc.vessel))
    w1 = sc.world.with_start(Pose(0.0, 0.0, 0.0))
    assert w1.built_clearance_field() is None
    r1 = planner.plan(w1, initial_state(np.array(sc.start_nu)))
    grid = w1.built_clearance_field()
    assert grid is not None
    w2 = World(sc.world.name, Pose(0.3, 0.05, 0.1), sc.world.goal, sc.world.obstacles, sc.world.bounds,
               footprint_radius_m=sc.world.footprint_radius_m)           # as the replanning worker receives it
    r2 = planner.plan(w2, initial_state(np.array(sc.start_nu)))
    assert w2.built_clearance_field() is grid
    assert r1.plan is not None and r2.plan is not None
    # the same answer as a planner that builds its own grid
    fresh = Planner(TrimLibrary(sc.vessel)).plan(World(w2.name, w2.start, w2.goal, w2.obstacles, w2.bounds,
                                                       footprint_radius_m=w2.footprint_radius_m),
                                                 initial_state(np.array(sc.start_nu)))
    assert fresh.plan is not None and fresh.plan.code() == r2.plan.code()
    assert float(fresh.cost_s).hex() == float(r2.cost_s).hex()


def test_derived_worlds_share_the_grid_and_another_map_does_not() -> None:
    sc = load_scenario("two-islands")
    w = sc.world.with_start(sc.world.start)
    grid = w.clearance_field()
    assert w.with_start(Pose(1.0, 0.0, 0.0)).built_clearance_field() is grid
    assert w.static().built_clearance_field() is grid
    planner = Planner(TrimLibrary(sc.vessel))
    planner.plan(w, initial_state())
    other = World("moved", w.start, w.goal, tuple(o + np.array([0.0, 0.3]) for o in w.obstacles), w.bounds,
                  footprint_radius_m=w.footprint_radius_m)
    planner.plan(other, initial_state())
    assert other.built_clearance_field() is not None and other.built_clearance_field() is not grid


def test_the_grid_is_the_clearance_capped_exact_outside_the_obstacles_and_a_lower_bound_everywhere() -> None:
    from planner.world import FIELD_CAP_M, ClearanceField

    sc = load_scenario("harbour")
    f = ClearanceField.build(sc.world)
    gx = f.x0 + f.step * np.arange(f.nx)
    gy = f.y0 + f.step * np.arange(f.ny)
    X, Y = np.meshgrid(gx, gy, indexing="ij")
    pts = np.stack([X.ravel(), Y.ravel()], axis=1)
    true = np.concatenate([sc.world.clearance(pts[k:k + 4096]) for k in range(0, len(pts), 4096)]).reshape(f.nx, f.ny)
    free = true > 0.0
    np.testing.assert_allclose(f.values[free], np.minimum(true, FIELD_CAP_M)[free], rtol=0, atol=2e-12)
    assert np.all(f.values <= true)
    assert (f.values == FIELD_CAP_M).any() and (true > FIELD_CAP_M).any()   # the cap is in use on this map
