"""The planner in larger open water: 20, 50 and 100 m worlds with one or a few obstacles between start and goal.

    python bench/bench_planner_scale.py [--budget 5000] [--repeats 1] [--only NAME]

Each world: the start at its south end heading north (towards the goal, so straight at the obstacles), the goal
(radius 0.25 m) at its north end, bounds 2 m around.  The built-in vessel plans risk-aware with `--budget`
expansions (the first search at heuristic_weight 1 with its fallback_share of them, then the weighted fallback).

Prints per world: status, which search found the plan (heuristic weight 1: the optimum within the framework,
else the fallback's weight, the bound on its cost), iterations, planning time (median over --repeats, each a
fresh Planner and World on a TrimLibrary that has planned before), the plan, its duration and P(hit), and the
duration over two lower bounds of the start: h(start), the heuristic the search starts from (admissible), and
`vis`, the shortest path around the inner C-space obstacles at the forward speed U (the visibility-path time a
marine engineer would quote, not a proven bound: the trims' sideslip makes a turning hull a little faster).
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "planning"))

from _scale_worlds import scale_worlds  # noqa: E402

from autopilot.blas_threads import limit_blas_threads  # noqa: E402
from autopilot.config import load_vessel  # noqa: E402
from planner.risk import initial_state  # noqa: E402
from planner.search import Budget, Planner, PlanResult  # noqa: E402
from planner.trims import TrimLibrary  # noqa: E402
from planner.world import World  # noqa: E402


def vis_time_s(planner: Planner, world: World) -> float:
    """The shortest path around the inner C-space obstacles to the goal circle, at the forward speed U."""
    heur, _ = planner.map_tables(world)
    return heur.distance(world.start.xy()) / planner.progress.speed_mps


def run(world: World, trims: TrimLibrary, budget: int, repeats: int) -> tuple[PlanResult, list[float], float, float]:
    times: list[float] = []
    res: PlanResult | None = None
    for _ in range(repeats):
        w = World(world.name, world.start, world.goal, world.obstacles, world.bounds, world.moving,
                  world.footprint_radius_m)
        p = Planner(trims)
        t0 = time.perf_counter()
        res = p.plan(w, initial_state(), budget=Budget(budget))
        times.append(time.perf_counter() - t0)
    assert res is not None
    p = Planner(trims)
    heur, _ = p.map_tables(world)
    # the search's bound at the start (Planner.start_bound); a planner without it starts from the heuristic
    bound = getattr(p, "start_bound", None)
    h0 = bound(world) if bound is not None else heur(world.start.xy())
    return res, times, h0, vis_time_s(p, world)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--budget", type=int, default=5000, help="expansions per request (default 5000)")
    ap.add_argument("--repeats", type=int, default=1, help="planning repeats per world for the median time")
    ap.add_argument("--only", default=None, help="one world by name")
    args = ap.parse_args()
    limit_blas_threads(1)
    trims = TrimLibrary(load_vessel(None))
    Planner(trims).plan(scale_worlds()["open-20"], budget=Budget(50))     # warm the library's first cells
    print(f"== open water, budget {args.budget} expansions (first search weight 1 with half, then the fallback) ==")
    for world in scale_worlds().values():
        if args.only and world.name != args.only:
            continue
        res, times, h0, vis = run(world, trims, args.budget, args.repeats)
        code = res.plan.code() if res.plan else None
        ratio = res.duration_s / h0 if res.plan else math.nan
        print(f"{world.name:13s} status {res.status.value:8s} weight {res.heuristic_weight:g}  iterations "
              f"{res.iterations:5d}  time {statistics.median(times):6.2f} s  duration {res.duration_s:7.1f} s  "
              f"P(hit) {res.p_hit:.4f}  h(start) {h0:6.1f} s  vis {vis:6.1f} s  duration / h(start) {ratio:.3f}  "
              f"/ vis {res.duration_s / vis:.3f}  plan {code}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
