"""A goal whose centre lies in a C-space obstacle (drawn on a quay or a breakwater, its circle partly
free): the goal's waypoint and the heuristic's goal node move to the freest point of the circle
(planner.waypoints.goal_waypoint), the heuristic stays finite and admissible, and the planner reaches
the circle instead of searching blind until its budget runs out (20000 expansions, 107 s, before)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from _planning_helpers import GoalDistances, outer_cspace_pieces
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from autopilot.scenario import Scenario
from planner.heuristic import Heuristic
from planner.reference_check import reference_clear
from planner.risk import initial_state
from planner.search import Budget, Planner, Status
from planner.trims import TrimLibrary
from planner.waypoints import CLEARANCE_OVER_MARGIN, GOAL_RAYS, GOAL_RINGS, goal_waypoint, waypoint_library
from planner.world import Goal, Pose, World

WALL = np.array([[2.0, -10.0], [3.0, -10.0], [3.0, -2.0], [2.0, -2.0]])   # the harbour's west breakwater


def _ring_points(goal: Goal) -> list[np.ndarray]:
    """goal_waypoint's candidates, restated: ring by ring outwards, each from north clockwise."""
    return [np.array([goal.x_m + f * goal.radius_m * math.cos(2 * math.pi * k / GOAL_RAYS),
                      goal.y_m + f * goal.radius_m * math.sin(2 * math.pi * k / GOAL_RAYS)])
            for f in GOAL_RINGS for k in range(GOAL_RAYS)]


def test_a_free_goal_centre_is_the_waypoint_bit_for_bit() -> None:
    world = World("w", Pose(0, 0, 0), Goal(5.0, 0.3, 0.3), (WALL,), footprint_radius_m=0.15)
    assert goal_waypoint(world).tolist() == [5.0, 0.3]
    assert waypoint_library(world, 0.3)[-1].tolist() == [5.0, 0.3]
    h = Heuristic(world, 0.15)
    assert h.nodes[0].tolist() == [5.0, 0.3] and h.goal_radius == 0.3 and h.goal_free


def test_a_blocked_centre_moves_the_waypoint_into_the_free_part_of_the_circle() -> None:
    goal = Goal(2.0, -6.0, 0.3)       # on the breakwater's seaward face: 0.15 m of the circle is free of the hull
    world = World("w", Pose(10, 0, 0), goal, (WALL,), footprint_radius_m=0.15)
    assert float(world.clearance(goal.xy()[None, :])[0]) < 0.0
    wp = goal_waypoint(world)
    cand = _ring_points(goal)
    clear = [float(world.clearance(p[None, :])[0]) for p in cand]
    score = [min(c, CLEARANCE_OVER_MARGIN * (0.3 - math.hypot(*(p - goal.xy())))) if c > 0 else -math.inf
             for p, c in zip(cand, clear, strict=True)]
    mine = min(float(world.clearance(wp[None, :])[0]), CLEARANCE_OVER_MARGIN * (0.3 - math.hypot(*(wp - goal.xy()))))
    assert mine >= max(score) - 1e-12 and any(np.allclose(wp, p, atol=1e-12) for p in cand)
    # straight out to sea, 24 cm from the centre: 9 cm clear of the wall (with the hull), 6 cm inside the circle
    assert np.allclose(wp, [2.0 - 0.8 * 0.3, -6.0], atol=1e-12)
    assert math.isclose(float(world.clearance(wp[None, :])[0]), 0.09, abs_tol=1e-9)
    assert waypoint_library(world, 0.3)[-1].tolist() == wp.tolist()
    h = Heuristic(world, 0.15)
    assert h.nodes[0].tolist() == wp.tolist() and h.goal_free
    assert math.isclose(h.goal_radius, 0.3 + 0.24)                      # the circle lies within this of the node
    # finite behind the breakwater (the way round is through the gap), zero at the waypoint
    assert h(wp) == 0.0 and math.isfinite(h(np.array([5.0, -6.0])))
    assert h(np.array([5.0, -6.0])) * 0.15 > 3.0 + 0.3                  # not through the wall: round its end


def test_a_circle_with_no_free_point_keeps_its_centre_and_the_goal_is_invalid(trims: TrimLibrary) -> None:
    world = World("w", Pose(10, 0, 0), Goal(2.5, -6.0, 0.3), (WALL,), footprint_radius_m=0.15)
    assert goal_waypoint(world).tolist() == [2.5, -6.0]
    res = Planner(trims).plan(world)
    assert res.status is Status.INVALID_GOAL and res.iterations == 0


def test_a_circle_free_only_on_its_rim_is_an_invalid_goal(trims: TrimLibrary) -> None:
    """The goal check is goal_waypoint's own search: a circle whose free part lies beyond 95 % of its radius
    (here 3 % of it: the rim pokes 9 mm past the wall's C-space) has no waypoint to plan to, and is refused
    at once.  Before, a separate check that also probed the rim passed it, and the search ran blind towards
    the blocked centre (h infinite everywhere) until the budget was gone."""
    r = 0.3
    goal = Goal(3.0 + 0.15 - 0.97 * r, -6.0, r)    # the circle's east edge 0.03 r past the C-space face x = 3.15
    world = World("w", Pose(10, 0, 0), goal, (WALL,), footprint_radius_m=0.15)
    rim = np.array([[goal.x_m + r, goal.y_m]])
    assert float(world.clearance(rim)[0]) > 0.0                          # a free point on the rim ...
    assert all(float(world.clearance(p[None, :])[0]) <= 0.0 for p in _ring_points(goal))   # ... none inside 95 %
    assert goal_waypoint(world).tolist() == goal.xy().tolist()
    res = Planner(trims).plan(world)
    assert res.status is Status.INVALID_GOAL and res.iterations == 0
    # 2 cm further east the 95 % ring has free points: the goal is valid and its waypoint free
    moved = World("w", Pose(10, 0, 0), replace(goal, x_m=goal.x_m + 0.02), (WALL,), footprint_radius_m=0.15)
    wp = goal_waypoint(moved)
    assert float(moved.clearance(wp[None, :])[0]) > 0.0
    assert Planner(trims).plan(moved, budget=Budget(5)).status is not Status.INVALID_GOAL


def test_harbour_goal_on_the_breakwater_is_reached_through_the_gap(harbour: Scenario, harbour_trims: TrimLibrary
                                                                  ) -> None:
    """Out of the basin to a goal on the seaward face of the west breakwater: before, no waypoint could be
    flown onto the goal and h was infinite everywhere, and the search ran out of its 20000 expansions."""
    world = replace(harbour.world, start=Pose(10.0, 0.0, math.radians(90.0)), goal=Goal(2.0, -6.0, 0.3))
    planner = Planner(harbour_trims)
    res = planner.plan(world, initial_state())
    assert res.status is Status.EXACT and res.plan is not None and res.iterations <= 50, (res.status, res.iterations)
    last = res.plan.maneuvers[-1]
    _, wps = planner.map_tables(world)
    assert last.waypoint == len(wps) - 1 and (last.end.x_m, last.end.y_m) == tuple(goal_waypoint(world))
    assert world.goal.encloses(last.end) and reference_clear(world, tuple(res.plan.maneuvers), 0.0)
    assert 0.0 < res.p_hit < 0.02           # 9 cm off the wall at the end (0.04 % at 13.5 cm, 5.7 % at 7.5 cm)
    # the way out is through the gap in the breakwaters (|y| < 2 m where the plan crosses x = 2.5 m)
    ref = np.array([p for m in res.plan.maneuvers for p in m.reference(np.linspace(0.0, m.duration_s, 50))])
    k = int(np.argmax(ref[:, 0] < 2.5))
    assert abs(ref[k, 1]) < 2.0


PROPS = settings(max_examples=12, deadline=None, database=None, derandomize=True,
                 suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])


@st.composite
def blocked_goal_worlds(draw: st.DrawFn) -> tuple[World, list[np.ndarray]]:
    """One to three boxes; the goal circle centred on the first one's edge, partly free."""
    boxes = []
    for _ in range(draw(st.integers(1, 3))):
        cx, cy = draw(st.floats(1.0, 4.0)), draw(st.floats(-1.5, 1.5))
        hx, hy = draw(st.floats(0.2, 0.8)), draw(st.floats(0.2, 0.8))
        boxes.append(np.array([[cx - hx, cy - hy], [cx + hx, cy - hy], [cx + hx, cy + hy], [cx - hx, cy + hy]]))
    b = boxes[0]
    side = draw(st.integers(0, 3))
    t = draw(st.floats(0.2, 0.8))
    a, c = b[side], b[(side + 1) % 4]
    centre = a + t * (c - a)
    radius = draw(st.floats(0.05, 0.15))
    w = World("blocked", Pose(-1.0, 0.0, 0.0), Goal(float(centre[0]), float(centre[1]), draw(st.floats(0.25, 0.4))),
              tuple(boxes), footprint_radius_m=radius)
    assume(float(w.clearance(centre[None, :])[0]) < 0.0)
    return w, [q for o in w.obstacles for q in outer_cspace_pieces(o, radius)]


@PROPS
@given(blocked_goal_worlds(), st.lists(st.tuples(st.floats(-1.0, 5.5), st.floats(-2.5, 2.5)), min_size=3, max_size=8))
def test_the_heuristic_to_a_blocked_goal_is_admissible(wp: tuple[World, list[np.ndarray]],
                                                      queries: list[tuple[float, float]]) -> None:
    """h(x) <= the exact shortest path (around outer 16-gon C-space approximations) to any free point of the
    circle, where the circle's free part is seen from the goal node (as a free goal circle is from its centre)."""
    world, pieces = wp
    anchor = goal_waypoint(world)
    assume(float(world.clearance(anchor[None, :])[0]) > 0.02)
    free = [p for p in _ring_points(world.goal) if float(world.clearance(p[None, :])[0]) > 0.02]
    h = Heuristic(world, 0.15)
    assume(all(h.visible(anchor, p) for p in free))
    bounds = [GoalDistances(p, pieces) for p in free]
    checked = 0
    for q in queries:
        x = np.array(q)
        if not float(world.clearance(x[None, :])[0]) > 0.02:
            continue
        ub = min(b(x) for b in bounds)
        if not math.isfinite(ub):
            continue
        assert math.isfinite(h(x)) and h(x) * 0.15 <= ub + 1e-7, (x.tolist(), h(x) * 0.15, ub)
        checked += 1
    assume(checked > 0)


def test_plan_says_where_a_blocked_goal_is_reached(capsys) -> None:
    import json

    from riskpilot.cli import main
    assert main(["plan", "harbour", "--start", "10,0,90", "--goal", "2,-6"]) == 0
    out = capsys.readouterr().out
    assert "the goal's centre is inside an obstacle (with the hull's footprint): its waypoint is (1.760, -6.000) " \
           "in the circle, 9.0 cm clear of it" in out
    assert main(["plan", "harbour", "--start", "10,0,90", "--goal", "2,-6", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert np.allclose(d["goal_waypoint"], [1.76, -6.0]) and np.allclose(d["maneuvers"][-1]["end"][:2], [1.76, -6.0])
    assert main(["plan", "two-islands", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["goal_waypoint"] == [4.5, 0.0]
    assert main(["plan", "two-islands"]) == 0 and "inside an obstacle" not in capsys.readouterr().out
