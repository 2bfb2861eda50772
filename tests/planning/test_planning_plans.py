"""Determinism (bit-identical repeats), plan strings that parse back to the same plan, reference
continuity, and the per-(map, goal) cache of the heuristic and waypoints."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from _planning_helpers import in_goal

from autopilot.scenario import Scenario
from planner.plan import Plan, parse_plan
from planner.risk import initial_state
from planner.search import Planner, PlanResult, Status
from planner.trims import TrimLibrary
from planner.waypoints import waypoint_library
from planner.world import Goal, World


def _fingerprint(r: PlanResult) -> tuple[object, ...]:
    assert r.plan is not None
    ms = tuple((m.kind, m.letter, m.waypoint, m.duration_s.hex(), m.end.x_m.hex(), m.end.y_m.hex(), m.end.psi_rad.hex())
               for m in r.plan.maneuvers)
    return (r.status, r.plan.code(), r.duration_s.hex(), float(r.cost_s).hex(), float(r.p_hit).hex(),
            r.iterations, r.evaluations, r.generated, ms)


@pytest.mark.parametrize("name", ["two-islands", "harbour"])
def test_same_inputs_same_plan_bit_for_bit(name: str, request: pytest.FixtureRequest) -> None:
    sc: Scenario = request.getfixturevalue(name.replace("-", "_"))
    shared: TrimLibrary = request.getfixturevalue(name.replace("-", "_") + "_trims")
    st0 = initial_state(sc.start_nu)
    fresh = Planner(TrimLibrary(sc.vessel)).plan(sc.world, st0)       # fresh library: cold caches
    p = Planner(shared)
    first = p.plan(sc.world, st0)
    again = p.plan(sc.world, st0)                                     # same planner, warm caches
    assert fresh.status is Status.EXACT
    assert _fingerprint(fresh) == _fingerprint(first) == _fingerprint(again)
    nr1 = Planner(shared).plan(sc.world, st0, no_risk=True)
    nr2 = p.plan(sc.world, st0, no_risk=True)
    assert _fingerprint(nr1) == _fingerprint(nr2)


def _plans(sc: Scenario, lib: TrimLibrary) -> list[tuple[World, Plan]]:
    p = Planner(lib)
    out = []
    for no_risk in (False, True):
        r = p.plan(sc.world, initial_state(sc.start_nu), no_risk=no_risk)
        assert r.plan is not None
        out.append((sc.world, r.plan))
    return out


def _check_plan(world: World, plan: Plan, lib: TrimLibrary) -> None:
    wps = waypoint_library(world, lib.cfg.planner.waypoint_buffer_m)
    back = parse_plan(plan.code(), lib, world.start, wps)
    assert back.code() == plan.code()
    assert len(back.maneuvers) == len(plan.maneuvers)
    for a, b in zip(plan.maneuvers, back.maneuvers, strict=True):
        assert (a.kind, a.letter, a.waypoint, a.termination) == (b.kind, b.letter, b.waypoint, b.termination)
        assert abs(a.duration_s - b.duration_s) <= 1e-12
        for pa, pb in ((a.start, b.start), (a.end, b.end)):
            assert abs(pa.x_m - pb.x_m) <= 1e-12 and abs(pa.y_m - pb.y_m) <= 1e-12
            assert abs(pa.psi_rad - pb.psi_rad) <= 1e-12
    # the paper form drops waypoint indices but keeps the letters and brackets
    assert plan.paper_code().replace("w)", "") == "".join(ch for ch in plan.code() if not ch.isdigit()).replace("w)", "")
    # continuity: each maneuver starts where the previous one ended, from the world's start
    ms = plan.maneuvers
    assert (ms[0].start.x_m, ms[0].start.y_m, ms[0].start.psi_rad) == (world.start.x_m, world.start.y_m, world.start.psi_rad)
    for m0, m1 in zip(ms, ms[1:], strict=False):
        assert math.hypot(m0.end.x_m - m1.start.x_m, m0.end.y_m - m1.start.y_m) <= 1e-9
        assert abs(m0.end.psi_rad - m1.start.psi_rad) <= 1e-9
    # each maneuver's own reference reaches its end pose
    for m in ms:
        ref = m.reference(np.array([0.0, m.duration_s]))
        assert np.allclose(ref[0], [m.start.x_m, m.start.y_m, m.start.psi_rad], atol=1e-9)
        assert np.allclose(ref[1], [m.end.x_m, m.end.y_m, m.end.psi_rad], atol=1e-9)
    assert in_goal(ms[-1].end, world)
    # the sampled reference trajectory: increasing time, total = duration, no position jumps
    ref = plan.reference(0.5)
    assert ref[0, 0] == 0.0 and math.isclose(ref[-1, 0], plan.duration_s, rel_tol=1e-12)
    assert np.all(np.diff(ref[:, 0]) >= 0)   # strictly increasing fails on zero-length turns: see the xfail below
    u_max = max(math.hypot(*lib[m.letter if m.kind != "leg" else "b"].nu_r[:2]) for m in ms)
    steps = np.hypot(np.diff(ref[:, 1]), np.diff(ref[:, 2]))
    assert np.all(steps <= u_max * np.diff(ref[:, 0]) + 1e-9)


def test_plan_strings_parse_back_two_islands(two_islands: Scenario, two_islands_trims: TrimLibrary) -> None:
    for world, plan in _plans(two_islands, two_islands_trims):
        _check_plan(world, plan, two_islands_trims)


def test_plan_strings_parse_back_harbour(harbour: Scenario, harbour_trims: TrimLibrary) -> None:
    for world, plan in _plans(harbour, harbour_trims):
        assert any(m.waypoint is not None and m.waypoint != len(waypoint_library(world, 0.3)) - 1
                   for m in plan.maneuvers) or "(" in plan.code()
        _check_plan(world, plan, harbour_trims)


def test_plan_strings_parse_back_from_other_starts(two_islands: Scenario, trims: TrimLibrary) -> None:
    """Plans that begin with fixed trims and turns, from shifted and rotated starts."""
    for pose in (dataclasses.replace(two_islands.world.start, psi_rad=1.2),
                 dataclasses.replace(two_islands.world.start, x_m=0.5, y_m=-0.8, psi_rad=-0.7)):
        world = two_islands.world.with_start(pose)
        r = Planner(trims).plan(world, no_risk=True)
        assert r.status is Status.EXACT and r.plan is not None
        _check_plan(world, r.plan, trims)


def test_heuristic_cache_reused_and_rebuilt(two_islands: Scenario, two_islands_trims: TrimLibrary) -> None:
    world = two_islands.world
    p = Planner(two_islands_trims)
    r1 = p.plan(world)
    h1, w1 = p.map_tables(world)
    r2 = p.plan(world.with_start(world.start))   # an equal map and goal: same cache entry
    h2, w2 = p.map_tables(world)
    assert h2 is h1 and w2 is w1
    assert r2.iterations <= r1.iterations and r2.evaluations <= r1.evaluations
    assert r2.plan is not None and r1.plan is not None and r2.plan.code() == r1.plan.code()
    # a different goal builds new tables whose heuristic is zero at the new goal
    moved = dataclasses.replace(world, goal=Goal(4.0, 1.0, 0.2))
    r3 = p.plan(moved, no_risk=True)
    h3, w3 = p.map_tables(moved)
    assert h3 is not h1
    assert h3(np.array([4.0, 1.0])) == 0.0 and h1(np.array([4.0, 1.0])) > 0.0
    assert np.allclose(w3[-1], [4.0, 1.0])
    assert r3.plan is not None and in_goal(r3.plan.maneuvers[-1].end, moved)
    # and the original map's entry is still there
    assert p.map_tables(world)[0] is h1


def test_reference_times_strictly_increase(two_islands: Scenario, two_islands_trims: TrimLibrary) -> None:
    r = Planner(two_islands_trims).plan(two_islands.world, no_risk=True)
    assert r.plan is not None and r.plan.maneuvers[0].duration_s == 0.0  # the aligning turn has nothing to do
    ref = r.plan.reference(0.5)
    assert np.all(np.diff(ref[:, 0]) > 0), ref[:3].tolist()
