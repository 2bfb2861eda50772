"""An arrival heading for the goal (Goal.heading_rad): the goal test needs it within its tolerance, the
arrival alignments [d] / [f] turn onto it in the goal circle, plans with them parse back, A* stays optimal
against the exhaustive enumeration, and a goal without a heading plans exactly as before."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from _planning_helpers import exhaustive, in_goal, plan_depth

from autopilot.scenario import Scenario
from planner.errors import PlanParseError
from planner.geometry import wrap_pi
from planner.maneuvers import HEADING, alignment_duration, make_alignment
from planner.plan import parse_plan
from planner.search import Planner, PlanResult, Status, plan_scenario
from planner.trims import TrimLibrary
from planner.waypoints import waypoint_library
from planner.world import Goal, Pose, World

R = 0.15


def _box(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])


def _with_heading(world: World, heading_deg: float, tol_deg: float = 10.0) -> World:
    return replace(world, goal=replace(world.goal, heading_rad=math.radians(heading_deg),
                                       heading_tol_rad=math.radians(tol_deg)))


@pytest.fixture(scope="module")
def base_plan(two_islands: Scenario, trims: TrimLibrary) -> PlanResult:
    return plan_scenario(two_islands.world, trims, nu0=two_islands.start_nu)


def _parse_back(res: PlanResult, world: World, trims: TrimLibrary) -> None:
    assert res.plan is not None
    wps = waypoint_library(world, trims.cfg.planner.waypoint_buffer_m)
    again = parse_plan(res.plan.code(), trims, world.start, wps, goal_heading_rad=world.goal.heading_rad)
    assert again.maneuvers == res.plan.maneuvers
    assert again.code() == res.plan.code()


@pytest.mark.parametrize(("heading_deg", "tol_deg", "align"), [(315.0, 2.0, "[f]"), (45.0, 2.0, "[d]"), (90.0, 10.0, None)])
def test_two_islands_plan_ends_on_the_goal_heading(two_islands: Scenario, trims: TrimLibrary, base_plan: PlanResult,
                                                   heading_deg: float, tol_deg: float, align: str | None) -> None:
    world = _with_heading(two_islands.world, heading_deg, tol_deg)
    res = plan_scenario(world, trims, nu0=two_islands.start_nu)
    assert res.status is Status.EXACT and res.plan is not None
    end = res.plan.maneuvers[-1].end
    assert in_goal(end, world)
    assert abs(wrap_pi(end.psi_rad - math.radians(heading_deg))) <= math.radians(tol_deg)
    code = res.plan.code()
    if align is not None:
        assert code.endswith(align) and align in res.plan.paper_code()
        last = res.plan.maneuvers[-1]
        assert last.kind == "align" and last.termination == HEADING and last.nu_r[0] == 0.0
        assert abs(wrap_pi(end.psi_rad - math.radians(heading_deg))) < 1e-9
    _parse_back(res, world, trims)
    assert res.cost_s >= base_plan.cost_s


def test_a_goal_without_heading_plans_exactly_as_before(two_islands: Scenario, trims: TrimLibrary,
                                                        base_plan: PlanResult) -> None:
    """Goal(x, y, r) (the API before headings), an explicit NaN of another object, and the figures that
    bench_planner --only determinism printed before headings existed: the plan, its cost and P(hit) (the
    iterations were 54 until the framework's bound, planner.frontier.FrameworkBound, raised h; now 23)."""
    g = two_islands.world.goal
    explicit = replace(two_islands.world, goal=Goal(g.x_m, g.y_m, g.radius_m, float(np.float64("nan"))))
    res = plan_scenario(explicit, trims, nu0=two_islands.start_nu, record_tree=True)
    ref = plan_scenario(two_islands.world, trims, nu0=two_islands.start_nu, record_tree=True)
    assert res.plan is not None and ref.plan is not None
    for r in (res, ref, base_plan):
        assert r.plan is not None
        assert (r.plan.code(), r.cost_s, r.p_hit, r.iterations) == \
            ("a(cw2)(cw)", 33.005080025565604, 0.025975724367812925, 23)
    assert (res.evaluations, res.generated) == (ref.evaluations, ref.generated)
    assert res.tree == ref.tree and res.plan.maneuvers == ref.plan.maneuvers
    assert "[" not in res.plan.code()


GAP = World("gap", Pose(0, 0, 0), Goal(2.8, 0.0, 0.2), (_box(1.2, -0.45, 1.6, -0.2), _box(1.2, 0.2, 1.6, 0.45)),
            footprint_radius_m=R)


@pytest.mark.parametrize(("heading_deg", "no_risk"), [(30.0, True), (30.0, False), (-40.0, False)])
def test_astar_with_a_heading_equals_exhaustive_search(small_trims: TrimLibrary, heading_deg: float,
                                                       no_risk: bool) -> None:
    world = _with_heading(GAP, heading_deg, 3.0)
    planner = Planner(small_trims)
    res = planner.plan(world, no_risk=no_risk)
    assert res.status is Status.EXACT and res.plan is not None
    assert res.plan.code()[-3:] in ("[d]", "[f]")
    assert in_goal(res.plan.maneuvers[-1].end, world)
    depth = plan_depth(res.plan.maneuvers)
    best = exhaustive(planner, world, depth, no_risk=no_risk)
    assert math.isclose(res.cost_s, best.cost, rel_tol=1e-9), (res.plan.code(), res.cost_s, best.cost)
    if no_risk:
        deeper = exhaustive(planner, world, depth + 1, no_risk=no_risk)
        assert deeper.cost >= best.cost - 1e-9 * best.cost


def test_a_start_in_the_goal_off_heading_only_turns(trims: TrimLibrary) -> None:
    world = World("in-goal", Pose(0.0, 0.0, 0.0), Goal(0.0, 0.0, 0.3, math.radians(-30.0), math.radians(5.0)), ())
    res = Planner(trims).plan(world)
    assert res.status is Status.EXACT and res.plan is not None
    assert res.plan.code() == "[f]"
    assert math.isclose(res.duration_s, math.radians(30.0) / abs(float(trims["f"].nu_r[2])), rel_tol=1e-12)


def test_alignment_is_the_turn_in_place_onto_the_heading(trims: TrimLibrary) -> None:
    start = Pose(1.0, 2.0, 0.2)
    for ch, target in (("d", 1.0), ("f", 1.0), ("d", -3.0), ("f", 0.2 + 2 * math.pi)):
        m = make_alignment(trims[ch], start, target)
        if ch == "f" and target == 0.2 + 2 * math.pi:
            assert m is None      # already on the heading: nothing to turn
            continue
        assert m is not None and m.kind == "align" and m.letter == ch and m.termination == HEADING
        assert abs(wrap_pi(m.end.psi_rad - target)) < 1e-12
        assert m.duration_s == alignment_duration(trims[ch], start.psi_rad, target)
        # the reference is continuous: the maneuver's own reference at its end is its end pose
        ref = m.reference(np.array([0.0, m.duration_s]))
        assert np.allclose(ref[0], [start.x_m, start.y_m, start.psi_rad], atol=1e-12)
        assert np.allclose(ref[1], [m.end.x_m, m.end.y_m, m.end.psi_rad], atol=1e-12)


def test_parse_errors_of_alignments(trims: TrimLibrary) -> None:
    start = Pose(0.0, 0.0, 0.0)
    with pytest.raises(PlanParseError, match=r"'\[d\]' turns onto the goal heading, and this goal has no heading"):
        parse_plan("b[d]", trims, start)
    with pytest.raises(PlanParseError, match="is not an arrival alignment"):
        parse_plan("b[b]", trims, start, goal_heading_rad=1.0)
    with pytest.raises(PlanParseError, match="must end the plan"):
        parse_plan("[d]b", trims, start, goal_heading_rad=1.0)
    with pytest.raises(PlanParseError, match="nothing to turn"):
        parse_plan("[f]", trims, start, goal_heading_rad=0.0)
    for msg in ("b[d]", "b[b]", "[d]b", "[f]"):
        try:
            parse_plan(msg, trims, start, goal_heading_rad=math.nan if msg == "b[d]" else 0.0)
        except PlanParseError as exc:
            assert "\n" not in str(exc) and str(exc).count(". ") == 0
    plan = parse_plan("b[d]", trims, start, goal_heading_rad=1.0)
    assert plan.code() == "b[d]" and plan.paper_code() == "b[d]"
