"""The planner on random worlds, not two hand-picked maps: how often it finds a plan, how long it takes, and what
the risk cost buys against the shortest plan, over many seeded worlds.

Each world (seed k): a 12 m x 8 m bounded area, the start near its west end heading east, a goal 7-10 m away
in its east part (radius 0.25 m), and 4-9 random obstacles (boxes and triangles, 0.3-1.6 m) kept clear of the
start and goal.  The built-in vessel plans risk-aware and shortest (--no-risk), each with `--budget`
expansions (default 3000; the vessel's own default is 20000).

    python bench/bench_planner_random.py [--worlds 60] [--seed 1] [--budget 3000]      (~1-2 min for 60)

Prints the statuses, planning time and iterations (median, p90, max) of the risk-aware plans, and, where both
found a plan, the duration ratio and the P(hit) of the two (the paper's trade, here as a distribution).
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from autopilot.blas_threads import limit_blas_threads  # noqa: E402
from autopilot.config import load_vessel  # noqa: E402
from planner.risk import initial_state  # noqa: E402
from planner.search import Budget, Planner, PlanResult  # noqa: E402
from planner.trims import TrimLibrary  # noqa: E402
from planner.world import Goal, Pose, World  # noqa: E402

BOUNDS = np.array([[-1.0, -4.0], [11.0, -4.0], [11.0, 4.0], [-1.0, 4.0]])   # x north, y east (m)


def _obstacle(rng: np.random.Generator) -> np.ndarray:
    cx, cy = rng.uniform(1.5, 8.5), rng.uniform(-3.2, 3.2)
    w, h = rng.uniform(0.3, 1.6, size=2)
    if rng.random() < 0.6:
        return np.array([[cx - w / 2, cy - h / 2], [cx + w / 2, cy - h / 2], [cx + w / 2, cy + h / 2],
                         [cx - w / 2, cy + h / 2]])
    ang = rng.uniform(0.0, 2.0 * math.pi) + np.array([0.0, 2.1, 4.2]) + rng.uniform(-0.4, 0.4, size=3)
    r = 0.5 * max(w, h)
    return np.column_stack([cx + r * np.cos(ang), cy + r * np.sin(ang)])


def random_world(seed: int, footprint_m: float) -> World:
    rng = np.random.default_rng(seed)
    start = Pose(0.0, float(rng.uniform(-1.5, 1.5)), 0.0)
    goal = Goal(float(rng.uniform(7.0, 10.0)), float(rng.uniform(-2.5, 2.5)), 0.25)
    obstacles: list[np.ndarray] = []
    while len(obstacles) < int(rng.integers(4, 10)):
        poly = _obstacle(rng)
        c = poly.mean(axis=0)
        reach = float(np.max(np.hypot(*(poly - c).T))) + footprint_m + 0.4
        if math.hypot(c[0] - start.x_m, c[1] - start.y_m) > reach + 0.5 and \
                math.hypot(c[0] - goal.x_m, c[1] - goal.y_m) > reach + goal.radius_m:
            obstacles.append(poly)
    return World(f"random-{seed}", start, goal, tuple(obstacles), BOUNDS, footprint_radius_m=footprint_m)


def _pct(xs: list[float], q: float) -> float:
    s = sorted(xs)
    return s[min(len(s) - 1, int(math.ceil(q * len(s))) - 1)]


def _plan(trims: TrimLibrary, world: World, no_risk: bool, budget: int) -> tuple[PlanResult, float]:
    t0 = time.perf_counter()
    res = Planner(trims).plan(world, initial_state(), no_risk=no_risk, budget=Budget(budget))
    return res, time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--worlds", type=int, default=60, help="number of random worlds (seeds seed..seed+N-1)")
    ap.add_argument("--seed", type=int, default=1, help="first world seed")
    ap.add_argument("--budget", type=int, default=3000, help="node expansions per plan")
    args = ap.parse_args()
    if args.worlds < 1 or args.budget < 1 or args.seed < 0:
        print("bench_planner_random: --worlds and --budget must be at least 1, --seed at least 0", file=sys.stderr)
        return 2
    limit_blas_threads(1)   # as the command line and the planner worker: small matrices, threads only contend
    vessel = load_vessel(None)
    trims = TrimLibrary(vessel)
    _plan(trims, random_world(0, vessel.hull.footprint_radius_m), False, 50)   # the trims' tables, once
    status: Counter[str] = Counter()
    times, iters, ratios, p_risk, p_short, fails = [], [], [], [], [], []
    for seed in range(args.seed, args.seed + args.worlds):
        world = random_world(seed, vessel.hull.footprint_radius_m)
        res, dt = _plan(trims, world, False, args.budget)
        status[res.status.value] += 1
        if res.plan is None:
            fails.append(f"{seed}:{res.status.value}")
            continue
        times.append(dt)
        iters.append(res.iterations)
        short, _ = _plan(trims, world, True, args.budget)
        if short.plan is not None:
            ratios.append(res.duration_s / short.duration_s)
            p_risk.append(res.p_hit)
            p_short.append(short.p_hit)
    n = args.worlds
    print(f"== planner on {n} random worlds (seeds {args.seed}..{args.seed + n - 1}, 4-9 obstacles in 12 m x 8 m, "
          f"budget {args.budget} expansions) ==")
    print("risk-aware status: " + ", ".join(f"{k} {v}" for k, v in sorted(status.items())) +
          (f"  (no plan: seeds {' '.join(fails)})" if fails else ""))
    if times:
        print(f"planning time of the plans found: median {statistics.median(times) * 1e3:.0f} ms, p90 "
              f"{_pct(times, 0.9) * 1e3:.0f} ms, max {max(times) * 1e3:.0f} ms; iterations median "
              f"{statistics.median(iters):.0f}, p90 {_pct(iters, 0.9):.0f}, max {max(iters)}")
    if ratios:
        pr, ps = np.array(p_risk), np.array(p_short)
        print(f"against the shortest plan ({len(ratios)} worlds with both): duration ratio median "
              f"{statistics.median(ratios):.3f}, p90 {_pct(ratios, 0.9):.3f}, max {max(ratios):.3f}; P(hit) risk-aware "
              f"against shortest: median {np.median(pr):.2g} against {np.median(ps):.2g}, p90 "
              f"{_pct(list(pr), 0.9):.2g} against {_pct(list(ps), 0.9):.2g}, mean {pr.mean():.2g} against "
              f"{ps.mean():.2g}; risk-aware P(hit) <= shortest's in {int(np.sum(pr <= ps + 1e-12))} of {len(ratios)}")
    found = sum(v for k, v in status.items() if k == "exact")
    print(f"plans found within the budget: {found}/{n} ({found / n:.0%})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
