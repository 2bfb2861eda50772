"""Offline choice of the obstacle sample interval dt_obs by Monte Carlo (paper IV-B, analytic-risk.md 4.7).

A set of canonical plan/obstacle cases whose Monte Carlo P(hit) spans about 1 % to 50 % is flown
in the nonlinear simulator with continuous collision detection; the analytic P(hit) is evaluated
for a grid of dt_obs values, and the value with the smallest mean |log(P_analytic / P_MC)| wins.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from hil_sim.montecarlo import fly_plan
from planner.maneuvers import Maneuver, make_trim
from planner.risk import evaluate_plan
from planner.trims import TrimLibrary
from planner.world import Goal, Pose, World

FloatArray = NDArray[np.float64]

DT_GRID = (0.5, 0.75, 1.0, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0)


@dataclass(frozen=True)
class Case:
    name: str
    code: str
    world: World


@dataclass(frozen=True)
class CaseResult:
    name: str
    code: str
    p_mc: float
    ci95: tuple[float, float]
    p_analytic: dict[float, float]


def _plan(trims: TrimLibrary, code: str, start: Pose, T: float) -> list[Maneuver]:
    ms = []
    pose = start
    for ch in code:
        m = make_trim(trims[ch], pose, T)
        ms.append(m)
        pose = m.end
    return ms


def _wall(x0: float, x1: float, y_edge: float, side: int, thick: float = 0.3) -> FloatArray:
    """A wall along x from x0 to x1 whose near face is at y = y_edge, on side +1 (east) or -1 (west)."""
    y_far = y_edge + side * thick
    return np.array([[x0, min(y_edge, y_far)], [x1, min(y_edge, y_far)], [x1, max(y_edge, y_far)],
                     [x0, max(y_edge, y_far)]])


def wall_beside(trims: TrimLibrary, code: str, side: int, margin: float, name: str | None = None) -> Case:
    """`code` from the origin with a wall along x on `side` (+1 east, -1 west), `margin` metres beyond
    the footprint from the nominal path's extreme on that side, over the path's x-range."""
    r = trims.cfg.hull.footprint_radius_m
    start = Pose(0.0, 0.0, 0.0)
    ms = _plan(trims, code, start, trims.cfg.planner.trim_duration_s)
    pts = np.vstack([m.reference(np.linspace(0.0, m.duration_s, 41))[:, 0:2] for m in ms])
    y_edge = (pts[:, 1].max() if side > 0 else pts[:, 1].min()) + side * (r + margin)
    x0, x1 = float(pts[:, 0].min()), float(pts[:, 0].max())
    pad = 0.1 * (x1 - x0)
    world = World(name or code, start, Goal(50.0, 0.0, 0.2), (_wall(x0 + pad, x1 - pad, y_edge, side),), None, (), r)
    return Case(name or f"{code} wall {'E' if side > 0 else 'W'} {margin:.2f} m", code, world)


def canonical_cases(trims: TrimLibrary) -> list[Case]:
    """Straight, turning, reversing, turn-in-place and switching plans passing walls and islands."""
    r = trims.cfg.hull.footprint_radius_m
    start = Pose(0.0, 0.0, 0.0)
    goal = Goal(50.0, 0.0, 0.2)
    cases = [wall_beside(trims, "bbb", +1, m) for m in (0.07, 0.09, 0.12, 0.15)]
    isl = (np.array([[1.5, -0.9], [2.6, -0.9], [2.6, -0.25], [1.5, -0.25]]),
           np.array([[1.5, 0.25], [2.6, 0.25], [2.6, 0.9], [1.5, 0.9]]))
    cases.append(Case("two-island gap", "bbbbbb", World("gap", start, goal, isl, None, (), r)))
    # a starboard turn around an island inside its turning circle
    a = trims["a"]
    u, v, rr = (float(x) for x in a.nu_r)
    centre = np.array([-v / rr, u / rr])
    rho = math.hypot(u, v) / rr
    for margin in (0.05, 0.08):
        half = (rho - r - margin) / math.sqrt(2.0)
        sq = np.array([[-half, -half], [half, -half], [half, half], [-half, half]]) + centre
        cases.append(Case(f"aa island {margin:.2f} m", "aa", World("turn", start, goal, (sq,), None, (), r)))
    cases.append(wall_beside(trims, "cbb", -1, 0.08))
    cases.append(wall_beside(trims, "hh", +1, 0.06))
    cases.append(wall_beside(trims, "acb", +1, 0.06))
    cases.append(wall_beside(trims, "dbb", -1, 0.08))
    cases.append(wall_beside(trims, "bfb", +1, 0.08))
    return cases


def run_case(trims: TrimLibrary, case: Case, runs: int, seed: int, dt_grid: tuple[float, ...] = DT_GRID) -> CaseResult:
    ms = _plan(trims, case.code, case.world.start, trims.cfg.planner.trim_duration_s)
    mc = fly_plan(trims, case.world, ms, runs, seed)
    pa = {dt: evaluate_plan(trims, case.world, ms, dt, with_samples=False).p_hit for dt in dt_grid}
    return CaseResult(case.name, case.code, mc.p_hit, mc.ci95(), pa)


def case_error(p_analytic: float, p_mc: float) -> float:
    """Disagreement in units of the acceptance band max(30 % of P_MC, 1 percentage point)."""
    return abs(p_analytic - p_mc) / max(0.3 * p_mc, 0.01)


def choose_dt(results: list[CaseResult], dt_grid: tuple[float, ...] = DT_GRID) -> tuple[float, dict[float, float]]:
    """The dt_obs with the smallest worst-case disagreement (case_error) over the cases."""
    score = {dt: max((case_error(r.p_analytic[dt], r.p_mc) for r in results), default=math.inf) for dt in dt_grid}
    best = min(dt_grid, key=lambda d: (round(score[d], 6), d))
    return best, score
