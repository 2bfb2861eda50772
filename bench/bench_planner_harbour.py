"""The planner as the onboard loop uses it, on random requests in the harbour: how often a plan comes back within
the loop's planner deadline, with and without the weighted-A* fallback, and for goals drawn on a quay.

Requests (seeded): a start pose anywhere in the basin or outside the breakwaters with at least 0.3 m of clearance
for the hull, any heading, at rest; a goal (radius 0.3 m) at least 5 m away, free likewise ("open water"), or
centred on an obstacle's edge ("on a quay": a pier, breakwater or boat face, its circle partly free).  Each is
planned with the built-in harbour scenario's vessel and the onboard budget: 20000 expansions and a wall-clock
deadline of `--deadline` seconds (default 2.0, `[loop] planner_deadline_s`), once as configured (fallback_weight 3
after fallback_share 0.5 of the budget) and once with the fallback off (fallback_share = 1).

    python bench/bench_planner_harbour.py [--requests 40] [--seed 5] [--deadline 2.0]      (~2-4 min)

Prints, per configuration and request set: plans found, of them by the fallback, timeouts, other statuses, and
the planning time (median, p90, max) of the plans found; for requests both configurations solve without the
fallback, whether the plans are the same (they must be: the first search is the same search).
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from collections import Counter
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from autopilot.blas_threads import limit_blas_threads  # noqa: E402
from autopilot.scenario import load_scenario  # noqa: E402
from planner.risk import initial_state  # noqa: E402
from planner.search import Budget, Planner, PlanResult, Status  # noqa: E402
from planner.trims import TrimLibrary  # noqa: E402
from planner.world import Goal, Pose, World  # noqa: E402

CLEAR_M = 0.3
GOAL_R_M = 0.3


def _free(world: World, x: float, y: float) -> bool:
    return float(world.static().clearance(np.array([[x, y]]))[0]) > CLEAR_M


def requests(world: World, n: int, seed: int, on_quay: bool) -> list[tuple[Pose, Goal]]:
    rng = np.random.default_rng(seed)
    lo = world.bounds.min(axis=0) + 0.5 if world.bounds is not None else np.array([-1.0, -9.5])
    hi = world.bounds.max(axis=0) - 0.5 if world.bounds is not None else np.array([23.0, 9.5])
    out: list[tuple[Pose, Goal]] = []
    while len(out) < n:
        x, y = rng.uniform(lo, hi)
        if not _free(world, x, y):
            continue
        if on_quay:
            poly = world.obstacles[int(rng.integers(len(world.obstacles)))]
            k = int(rng.integers(len(poly)))
            g = poly[k] + rng.uniform(0.2, 0.8) * (poly[(k + 1) % len(poly)] - poly[k])
            goal = Goal(float(g[0]), float(g[1]), GOAL_R_M)
            # the circle must have a free point (else the request is invalid_goal, not a planning problem)
            probe = replace(world, goal=goal)
            ang = np.linspace(0.0, 2 * math.pi, 32, endpoint=False)
            ring = np.stack([g[0] + 0.95 * GOAL_R_M * np.cos(ang), g[1] + 0.95 * GOAL_R_M * np.sin(ang)], axis=1)
            if not (probe.static().clearance(ring) > 0.0).any():
                continue
        else:
            gx, gy = rng.uniform(lo, hi)
            if not _free(world, gx, gy):
                continue
            goal = Goal(float(gx), float(gy), GOAL_R_M)
        if math.hypot(goal.x_m - x, goal.y_m - y) < 5.0:
            continue
        out.append((Pose(float(x), float(y), float(rng.uniform(0.0, 2 * math.pi))), goal))
    return out


def _plan(planner: Planner, world: World, deadline_s: float) -> tuple[PlanResult, float]:
    t0 = time.perf_counter_ns()
    budget = Budget(planner.cfg.planner.max_expansions, t0 + round(deadline_s * 1e9), time.perf_counter_ns)
    res = planner.plan(world, initial_state(), budget=budget)
    return res, (time.perf_counter_ns() - t0) * 1e-9


def _pct(xs: list[float], q: float) -> float:
    s = sorted(xs)
    return s[min(len(s) - 1, max(0, math.ceil(q * len(s)) - 1))]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--requests", type=int, default=40, help="requests per set (open water, on a quay)")
    ap.add_argument("--seed", type=int, default=5, help="request seed")
    ap.add_argument("--deadline", type=float, default=2.0, help="planner deadline per request (s)")
    args = ap.parse_args()
    limit_blas_threads(1)
    sc = load_scenario("harbour")
    configs = {"with fallback": sc.vessel, "fallback off": sc.vessel.with_planner(fallback_share=1.0)}
    planners = {name: Planner(TrimLibrary(v)) for name, v in configs.items()}
    fb_w = sc.vessel.planner.fallback_weight
    print(f"harbour, {args.requests} requests per set, seed {args.seed}, deadline {args.deadline:g} s, "
          f"heuristic_weight {sc.vessel.planner.heuristic_weight:g}, fallback_weight {fb_w:g} after "
          f"{sc.vessel.planner.fallback_share:g} of the budget")
    for label, on_quay in (("open water", False), ("on a quay", True)):
        reqs = requests(sc.world, args.requests, args.seed + (1000 if on_quay else 0), on_quay)
        results: dict[str, list[tuple[PlanResult, float]]] = {}
        for name, planner in planners.items():
            results[name] = [_plan(planner, replace(sc.world, start=s, goal=g), args.deadline) for s, g in reqs]
            rs = results[name]
            found = [(r, t) for r, t in rs if r.plan is not None]
            by_fb = sum(1 for r, _ in found if r.heuristic_weight == fb_w and fb_w > sc.vessel.planner.heuristic_weight)
            statuses = Counter(r.status.value for r, _ in rs if r.plan is None)
            times = [t * 1e3 for _, t in found]
            timing = (f"time of the plans found: median {statistics.median(times):.0f} ms, p90 {_pct(times, 0.9):.0f} ms, "
                      f"max {max(times):.0f} ms" if times else "no plan found")
            print(f"{label:10s} {name:13s}: {len(found)}/{len(rs)} planned ({by_fb} by the fallback), "
                  f"{statuses.get(Status.TIMEOUT.value, 0)} timeout, "
                  f"other {dict((k, v) for k, v in statuses.items() if k != Status.TIMEOUT.value) or 'none'}; {timing}")
        both = [(a, b) for (a, _), (b, _) in zip(results["with fallback"], results["fallback off"], strict=True)
                if a.plan is not None and b.plan is not None and a.heuristic_weight == b.heuristic_weight]
        same = sum(1 for a, b in both if a.plan is not None and b.plan is not None and a.plan.code() == b.plan.code())
        print(f"{label:10s} solved by the first search in both: {len(both)}, same plan {same}/{len(both)} "
              f"(a deadline can cut one short where the other finished)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
