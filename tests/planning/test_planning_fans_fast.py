"""A node's expansion against the code it replaced, kept here as reference copies: waypoint_fan (every
turn trim, targets at the start, on and inside turning circles, at a circle's centre, already aligned
ones for the wrap) and Planner._extensions (fixed-trim heuristic bounds, waypoint legs cleared by the
reference segments_clear), bit for bit on the built-in scenarios."""

from __future__ import annotations

import math

import numpy as np
import pytest
from _planning_tables_ref import _RefHeuristic

from autopilot.scenario import Scenario
from planner.maneuvers import TurnCircle, WaypointFan, displacement, waypoint_fan
from planner.search import Planner
from planner.trims import TrimLibrary
from planner.world import Pose, World

# --- reference copies of the former waypoint_fan and Planner._extensions (fixed-trim bounds) ---------------


def _ref_waypoint_fan(turns: list[TurnCircle], start: Pose, targets: np.ndarray,
                      skip_within_m: float | None = None) -> WaypointFan:
    x0, y0, psi0 = start.x_m, start.y_m, start.psi_rad
    c0, s0 = math.cos(psi0), math.sin(psi0)
    centres = [(x0 + c0 * t.bx - s0 * t.by, y0 + s0 * t.bx + c0 * t.by) for t in turns]
    cos, atan2, asin, hypot, pi = math.cos, math.atan2, math.asin, math.hypot, math.pi
    out_k: list[int] = []
    out_j: list[int] = []
    out_tau: list[float] = []
    out_x: list[float] = []
    out_y: list[float] = []
    out_psi: list[float] = []
    for k, (wx, wy) in enumerate(targets.tolist()):
        if skip_within_m is not None and hypot(wx - x0, wy - y0) < skip_within_m:
            continue
        for j, t in enumerate(turns):
            cx, cy = centres[j]
            dx, dy = wx - cx, wy - cy
            dist = hypot(dx, dy)
            if dist < 1e-12:
                continue
            ratio = t.rho_sin / dist
            if abs(ratio) > 1.0:
                continue
            delta = atan2(dy, dx)
            a = asin(ratio)
            r = t.nu[2]
            period = t.period
            best: float | None = None
            for psi in (delta - a, delta - pi + a):
                if dist * cos(delta - psi) <= t.rho_cos + 1e-9:
                    continue
                tau = ((psi - psi0) / r) % period
                if tau > period - 1e-9:
                    tau = 0.0
                if best is None or tau < best:
                    best = tau
            if best is None:
                continue
            bx, by, dpsi = displacement(t.nu, best)
            out_k.append(k)
            out_j.append(j)
            out_tau.append(best)
            out_x.append(x0 + c0 * bx - s0 * by)
            out_y.append(y0 + s0 * bx + c0 * by)
            out_psi.append(psi0 + dpsi)
    starts = np.array([out_x, out_y]).T.reshape(-1, 2)
    ends = np.asarray(targets, dtype=float)[out_k].reshape(-1, 2)
    legs: list[float] = np.hypot(ends[:, 0] - starts[:, 0], ends[:, 1] - starts[:, 1]).tolist()
    return WaypointFan(out_k, out_j, out_tau, out_x, out_y, out_psi, starts, ends, legs)


def _fan_key(f: WaypointFan) -> tuple[object, ...]:
    return (f.target, f.turn, [v.hex() for v in f.tau], [v.hex() for v in f.x1], [v.hex() for v in f.y1],
            [v.hex() for v in f.psi1], f.starts.shape, f.starts.tobytes(), f.ends.shape, f.ends.tobytes(),
            [v.hex() for v in f.leg_m])


def _ref_fixed_bounds(p: Planner, pose: Pose, world: World, framework: bool) -> list[float]:
    x, y, psi = pose.x_m, pose.y_m, pose.psi_rad
    c, s = math.cos(psi), math.sin(psi)
    bx, by = np.asarray(p._fixed_bx), np.asarray(p._fixed_by)   # the former arrays
    goal = world.goal
    dist = np.hypot((x + c * bx - s * by) - goal.x_m, (y + s * bx + c * by) - goal.y_m)
    # the straight-line parts of the heuristic: over U_max, and the progress bound (planner.progress)
    pb = p.progress
    out: list[float] = np.maximum(np.maximum(dist - goal.radius_m, 0.0) / p.u_max,
                                  np.maximum((dist - goal.radius_m) - pb.slack_m, 0.0) / pb.speed_mps).tolist()
    if not framework:
        return out
    # raised by the framework's bound (planner.frontier.FrameworkBound), restated one trim end and waypoint at a
    # time: a plan of trims alone lasts a whole number of trims; one with a waypoint leg passes its waypoint
    tables = p._tables(world, p._map_key(world), framework=True)
    T_trim = p.cfg.planner.trim_duration_s
    ex, ey = (x + c * bx - s * by).tolist(), (y + s * bx + c * by).tolist()
    for j, h in enumerate(out):
        if not 0.0 < h < math.inf:
            continue
        trims_only = T_trim * math.ceil(h / T_trim - 1e-6)
        via = math.inf
        for (wx, wy), hw in zip(tables.wps.tolist(), tables.h_wp, strict=True):
            d = float(np.hypot(wx - ex[j], wy - ey[j]))
            if d >= 1e-6:
                via = min(via, max(d - pb.slack_m, 0.0) / pb.speed_mps + hw)
        if trims_only > h:
            out[j] = max(h, min(trims_only, via))
    return out


@pytest.mark.parametrize("framework", [False, True])
@pytest.mark.parametrize("which", ["two_islands", "harbour"])
def test_waypoint_fans_and_extensions_match_the_reference(which: str, framework: bool,
                                                          request: pytest.FixtureRequest) -> None:
    """waypoint_fan (every turn trim of the library, targets at the start, on and inside turning circles,
    at a circle's centre) and a node's extensions (fixed-trim bounds, legs) against the former code, on the
    tables of weighted searches and (framework) on those of searches at weight 1."""
    sc: Scenario = request.getfixturevalue(which)
    lib = TrimLibrary(sc.vessel)
    planner = Planner(lib)
    world = sc.world
    tables = planner._tables(world, planner._map_key(world), framework=framework)
    circles = [c for c in (TurnCircle.of(lib[ch]) for ch in "abcdefghi") if c is not None]
    rng = np.random.default_rng(11)
    lo, hi = tables.wps.min(axis=0) - 1.0, tables.wps.max(axis=0) + 1.0
    wraps = 0
    for trial in range(150):
        start = Pose(*(float(v) for v in rng.uniform(lo, hi)), float(rng.uniform(-7.0, 7.0)))
        c0, s0 = math.cos(start.psi_rad), math.sin(start.psi_rad)
        t = circles[trial % len(circles)]
        centre = [start.x_m + c0 * t.bx - s0 * t.by, start.y_m + s0 * t.bx + c0 * t.by]
        near = centre + rng.normal(0.0, 0.5 * abs(t.rho_sin) + 1e-3, (3, 2))
        targets = np.vstack([tables.wps, [[start.x_m, start.y_m]], [centre], near, rng.uniform(lo, hi, (5, 2))])
        for turns, skip in ((circles, 1e-6), (planner._circles, 1e-6), (circles[:1], None)):
            got, want = waypoint_fan(turns, start, targets, skip), _ref_waypoint_fan(turns, start, targets, skip)
            assert _fan_key(got) == _fan_key(want)
        # from a turn's end, already aligned with its target: tau near 0 or a whole period (the wrap)
        i = trial % len(want.target)
        aligned = Pose(want.x1[i], want.y1[i], want.psi1[i])
        turn = [circles[want.turn[i]]]
        got, want = waypoint_fan(turn, aligned, targets, 1e-6), _ref_waypoint_fan(turn, aligned, targets, 1e-6)
        assert _fan_key(got) == _fan_key(want)
        wraps += sum(tau == 0.0 or tau > 0.99 * turn[0].period for tau in want.tau)
        tables.children.clear()
        ext = planner._extensions(start, tables, lib.cfg.planner.trim_duration_s, world)
        n_fixed = len(lib.cfg.planner.trims)
        want_h = _ref_fixed_bounds(planner, start, world, framework)
        assert [h0.hex() for _, h0, _ in ext[:n_fixed]] == [v.hex() for v in want_h]
        fan = _ref_waypoint_fan(planner._circles, start, tables.wps, skip_within_m=1e-6)
        ok = _RefHeuristic(tables.heur).segments_clear(fan.starts, fan.ends) if fan.target else np.zeros(0, dtype=bool)
        legs = [(fan.tau[i] + fan.leg_m[i] / lib["b"].u_r, tables.h_wp[fan.target[i]], fan.target[i], fan.turn[i])
                for i in range(len(fan.target)) if ok[i] and fan.leg_m[i] >= 1e-6]
        assert [(T, h0, c.wp, planner._turns.index(c.turn)) for T, h0, c in ext[n_fixed:]] == legs
        assert all(_fan_key(c.fan) == _fan_key(fan) for _, _, c in ext[n_fixed:] if c.fan is not None)
    assert wraps > 50

