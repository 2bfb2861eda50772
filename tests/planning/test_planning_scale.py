"""The planner in larger open water (tests/planning/_scale_worlds.py, bench/bench_planner_scale.py): plans close
to the lower bound, found by the search at weight 1 within a stated budget, and the weighted search's plans
without full circles."""

from __future__ import annotations

import pytest
from _scale_worlds import scale_worlds

from planner.search import Budget, Planner, Status
from planner.trims import TrimLibrary
from planner.vessel import VesselConfig


@pytest.fixture(scope="module")
def weighted_trims(cfg: VesselConfig) -> TrimLibrary:
    """The fallback's search on its own: weighted A* at w = 3, no fallback."""
    return TrimLibrary(cfg.with_planner(heuristic_weight=3.0, fallback_share=1.0))


def test_the_weighted_search_plans_round_the_island_not_in_circles(weighted_trims: TrimLibrary) -> None:
    """open-20-wide: a 4 m island on the straight line.  At w = 3 the plan is (cw0)(aw1)(aw) (or its mirror),
    138.2 s, 1.05x the geometric heuristic at the start, in a few expansions.  Before, the weighted key was
    pathmaxed as a whole: T + 3 h falls along any plan that closes on the goal, so every plan was queued at the
    start's 3 h(start), the tie-break took the longest first and the plan was (cw0)(cw1)(cw), 218 s, two
    aligning turns of 38 s (full circles)."""
    world = scale_worlds()["open-20-wide"]
    planner = Planner(weighted_trims)
    res = planner.plan(world, budget=Budget(200))
    assert res.status is Status.EXACT and res.plan is not None and res.heuristic_weight == 3.0
    h0 = planner.map_tables(world)[0](world.start.xy())
    assert res.duration_s <= 1.06 * h0, (res.plan.code(), res.duration_s, h0)
    assert max(m.duration_s for m in res.plan.maneuvers if m.kind == "turn") < 10.0, res.plan.code()
    assert res.iterations <= 10


# (world, expansions budget: the first search at weight 1 gets half of it, fallback_share 0.5)
EXACT_WITHIN = [("open-20", 800), ("open-20-wide", 1400), ("open-50", 2400)]


@pytest.mark.parametrize(("name", "budget"), EXACT_WITHIN)
def test_open_water_is_planned_exactly_within_the_budget(trims: TrimLibrary, name: str, budget: int) -> None:
    """The search at weight 1 (the optimum within the framework, not the fallback) plans round the islands
    within half the budget, and the plan lasts at most 1.03x the geometric heuristic at the start (the visibility
    and two-chord bounds), 1.007x at 50 m.  Before the framework bound (planner.frontier.FrameworkBound) the
    search needed 1743 expansions on open-20, 4042 on open-20-wide and more than 2500 on open-50: the trims after
    the last waypoint, which may stop at the goal circle's edge where a leg runs on to its centre, were queued
    as if they could arrive 1.7 s sooner than any plan can."""
    world = scale_worlds()[name]
    planner = Planner(trims)
    res = planner.plan(world, budget=Budget(budget))
    assert res.status is Status.EXACT and res.plan is not None
    assert res.heuristic_weight == 1.0 and res.iterations <= budget // 2, (res.iterations, res.heuristic_weight)
    h_geo = planner.map_tables(world)[0](world.start.xy())
    assert res.duration_s <= (1.007 if name == "open-50" else 1.03) * h_geo, (res.plan.code(), res.duration_s, h_geo)
    assert h_geo <= planner.start_bound(world) <= res.cost_s
