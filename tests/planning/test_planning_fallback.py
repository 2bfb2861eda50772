"""The weighted-A* fallback ([planner] fallback_weight, fallback_share): when the search at heuristic_weight
runs out of its share of the budget, a search at fallback_weight takes the rest; its plan costs at most
fallback_weight times the optimum.  A request the first search solves is planned bit for bit as without
the fallback (the same search, its own budget share permitting)."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest
from _planning_helpers import exhaustive, plan_depth
from test_planning_optimality import WORLDS

from autopilot.scenario import Scenario
from planner.search import Budget, Planner, Status
from planner.trims import TrimLibrary
from planner.world import Goal, Pose

POCKET = (Pose(5.3, -8.6, math.radians(310.0)), Goal(-0.6, -4.8, 0.3))   # harbour: in the west corner, facing it


def test_budget_share_and_rest() -> None:
    now = [1_000]
    b = Budget(2000, 9_000, lambda: now[0])
    first = b.share(0.25)
    assert (first.max_expansions, first.deadline_ns, first.clock_ns) == (500, 3_000, b.clock_ns)
    now[0] = 3_000
    assert first.expired(0) and not b.expired(0)
    assert b.rest(500) == Budget(1500, 9_000, b.clock_ns)
    assert Budget(3).share(0.25) == Budget(1) and Budget(10).rest(12).max_expansions == 0


def test_a_start_in_a_pocket_is_planned_by_the_fallback(harbour: Scenario, harbour_trims: TrimLibrary) -> None:
    """Facing the corner between the west breakwater and the bound, bound for the sea: the geometric heuristic
    says 60 s where the framework needs 100 s, and the search at w = 1.5 fills the corner (it was still at it
    after 8 s); at w = 3 it is planned in a few expansions."""
    world = replace(harbour.world, start=POCKET[0], goal=POCKET[1])
    cfg = harbour.vessel.planner
    assert (cfg.heuristic_weight, cfg.fallback_weight, cfg.fallback_share) == (1.5, 3.0, 0.5)
    res = Planner(harbour_trims).plan(world, budget=Budget(200))
    assert res.status is Status.EXACT and res.plan is not None and res.heuristic_weight == 3.0
    assert 100 < res.iterations <= 120         # the first search's 100 expansions, then the fallback's few
    assert world.goal.encloses(res.plan.maneuvers[-1].end) and res.p_hit < 0.01
    off = Planner(TrimLibrary(harbour.vessel.with_planner(fallback_share=1.0))).plan(world, budget=Budget(200))
    assert off.status is Status.TIMEOUT and off.iterations == 200 and off.heuristic_weight == 1.5


def test_a_budget_subclass_carries_over_to_the_fallback(harbour: Scenario, harbour_trims: TrimLibrary) -> None:
    """share() and rest() keep the caller's Budget class (riskpilot plan's progress line sees both searches)."""
    from dataclasses import dataclass, field

    @dataclass(frozen=True)
    class Counting(Budget):
        seen: list[tuple[int, int]] = field(default_factory=list)

        def expired(self, expansions: int) -> bool:
            self.seen.append((self.max_expansions, expansions))
            return super().expired(expansions)

    b = Counting(301)
    assert type(b.share(0.5)) is Counting and type(b.rest(10)) is Counting and b.rest(10).seen is b.seen
    res = Planner(harbour_trims).plan(replace(harbour.world, start=POCKET[0], goal=POCKET[1]), budget=b)
    assert res.heuristic_weight == 3.0
    # the first search's half (150 expansions, all used), then the fallback's rest (151)
    assert list(dict.fromkeys(m for m, _ in b.seen)) == [150, 151]
    assert max(n for m, n in b.seen if m == 150) == 150 and max(n for m, n in b.seen if m == 151) >= 1


def test_plan_shows_its_progress_on_stderr_when_asked(capsys: pytest.CaptureFixture[str]) -> None:
    from riskpilot.cli import main

    where = ["--start", "5.3,-8.6,310", "--goal", "-0.6,-4.8", "--deadline", "1"]
    assert main(["plan", "harbour", *where, "--progress"]) == 0
    cap = capsys.readouterr()
    assert "planning:" in cap.err and "expansions" in cap.err and cap.err.endswith("\n")
    assert "plan " in cap.out
    assert main(["plan", "harbour", *where]) == 0     # stderr is not a terminal here: no progress line
    assert capsys.readouterr().err == ""


def test_a_request_the_first_search_solves_is_planned_as_without_the_fallback(two_islands: Scenario,
                                                                           two_islands_trims: TrimLibrary) -> None:
    with_fb = Planner(two_islands_trims).plan(two_islands.world)
    off = Planner(TrimLibrary(two_islands.vessel.with_planner(fallback_share=1.0))).plan(two_islands.world)
    assert with_fb.plan is not None and off.plan is not None and with_fb.heuristic_weight == 1.0
    assert (with_fb.plan.code(), with_fb.cost_s, with_fb.p_hit, with_fb.iterations) == \
        (off.plan.code(), off.cost_s, off.p_hit, off.iterations)


@pytest.mark.parametrize(("name", "no_risk"), [("gap", True), ("wall-left", True), ("offset-goal", True)])
def test_the_fallback_plan_costs_at_most_its_weight_times_the_optimum(small_trims: TrimLibrary, name: str,
                                                                      no_risk: bool) -> None:
    """Forced: the first search gets 1 expansion (fallback_share 0.01 of 100), the fallback at w = 3 the rest;
    against the exhaustive optimum to the fallback plan's depth (the optimum is no deeper: A* at w = 1 finds
    it at that depth or less, test_planning_optimality)."""
    world = WORLDS[name]
    exact = Planner(small_trims).plan(world, no_risk=no_risk)
    assert exact.plan is not None and exact.heuristic_weight == 1.0
    forced = TrimLibrary(small_trims.cfg.with_planner(fallback_share=0.01, fallback_weight=3.0))
    planner = Planner(forced)
    res = planner.plan(world, no_risk=no_risk, budget=Budget(100))
    assert res.status is Status.EXACT and res.plan is not None and res.heuristic_weight == 3.0
    best = exhaustive(planner, world, max(plan_depth(res.plan.maneuvers), plan_depth(exact.plan.maneuvers)),
                      no_risk=no_risk)
    assert math.isclose(best.cost, exact.cost_s, rel_tol=1e-9)
    assert best.cost - 1e-9 <= res.cost_s <= 3.0 * best.cost + 1e-9
