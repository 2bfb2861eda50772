"""How much a better heuristic could save the risk-aware A*: a diagnostic, not a target.

    python bench/planner_headroom.py [--scenario two-islands]

A* must expand every partial plan whose f = (T + h) / surv lies below the optimum f*.  For each node
the search popped (and expanded, or found in the goal), this prints f, and f with two other values of
h in place of the planner's:

* `rest`: the exact no-risk time to go within the framework, from the no-risk planner started at the
  node's end pose with its last reference velocity.  (T + rest) / surv bounds every completion's cost
  from below (surv only falls), so no admissible heuristic can do better: the nodes still below f*
  are the floor of the search's work.
* `turn`: max(h, the fastest single turn then straight line onto the goal region in open water, any
  turning trim for any time, then straight ahead or astern).  This is a heading-aware estimate, not
  a proven bound: optimal paths may turn twice.  It shows what a heading-aware admissible bound of
  that strength would prune.

The popped nodes are seen by wrapping heapq.heappop inside planner.search for one plan (a diagnostic
only: the planner is not changed).
"""

from __future__ import annotations

import argparse
import heapq
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import planner.search as search  # noqa: E402
from autopilot.scenario import load_scenario  # noqa: E402
from planner.maneuvers import displacement_arrays  # noqa: E402
from planner.risk import initial_state  # noqa: E402
from planner.trims import TrimLibrary  # noqa: E402
from planner.world import World  # noqa: E402


def popped_nodes(planner: search.Planner, world: World, start: Any) -> tuple[search.PlanResult, list[tuple[float, Any]]]:
    """Plan once and return the result and every evaluated node popped, with the f it was popped at."""
    pops: list[tuple[float, Any]] = []
    real = heapq.heappop

    def spy(queue: list[Any]) -> Any:
        item = real(queue)
        if item[4] is None:
            pops.append((item[0], item[3]))
        return item

    search.heapq.heappop = spy  # type: ignore[attr-defined]
    try:
        result = planner.plan(world, start)
    finally:
        search.heapq.heappop = real  # type: ignore[attr-defined]
    return result, pops


def turn_then_straight(trims: TrimLibrary, world: World, x: float, y: float, psi: float) -> float:
    """Fastest single turn (any turning trim, any duration up to a full circle) then a straight run ahead
    or astern at U that enters the goal region (see the module doc: an estimate)."""
    g = world.goal
    U = trims["b"].u_r
    best = math.inf
    for letter in "adgcfi":
        trim = trims[letter]
        tt = np.linspace(0.0, 2.0 * math.pi / abs(trim.r_r), 2001)
        bx, by, dpsi = displacement_arrays(trim.nu_r, tt)
        c, s = math.cos(psi), math.sin(psi)
        dx, dy = g.x_m - (x + c * bx - s * by), g.y_m - (y + s * bx + c * by)
        heading = psi + dpsi
        lat = np.abs(-np.sin(heading) * dx + np.cos(heading) * dy)
        inside = np.hypot(dx, dy) <= g.radius_m
        for sign in (1.0, -1.0):
            along = sign * (np.cos(heading) * dx + np.sin(heading) * dy)
            run = np.maximum(along - np.sqrt(np.maximum(g.radius_m ** 2 - lat ** 2, 0.0)), 0.0)
            reach = (lat <= g.radius_m) & (along >= -g.radius_m)
            total = np.where(inside, tt, np.where(reach, tt + run / U, np.inf))
            best = min(best, float(total.min()))
    return best


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="two-islands")
    ap.add_argument("--quiet", action="store_true", help="print the summary line only")
    args = ap.parse_args()
    sc = load_scenario(args.scenario)
    if sc.vessel.planner.heuristic_weight != 1.0:
        print(f"{args.scenario}: weighted A* (heuristic_weight {sc.vessel.planner.heuristic_weight}) need not expand "
              "every node below the optimum; this diagnostic is for admissible A* (weight 1)")
        return 0
    trims = TrimLibrary(sc.vessel)
    result, pops = popped_nodes(search.Planner(trims), sc.world, initial_state(sc.start_nu))
    if result.plan is None:
        print(f"{args.scenario}: no plan ({result.status.value})")
        return 1
    f_star = result.cost_s
    w0 = sc.world
    floor = turn = 0
    for f, node in pops:
        surv, T = node.stats.surv, node.T
        h = f * surv - T
        if node.parent is None or w0.goal.reached_by(node.end):
            rest = 0.0 if node.parent is not None else h
        else:
            w = World(w0.name, node.end, w0.goal, w0.obstacles, w0.bounds, w0.moving, w0.footprint_radius_m)
            r = search.Planner(trims).plan(w, initial_state(np.asarray(node.stats.nu_ref)), no_risk=True)
            rest = r.duration_s if r.plan is not None else math.inf
        h_turn = max(h, turn_then_straight(trims, w0, node.end.x_m, node.end.y_m, node.end.psi_rad))
        f_rest, f_turn = (T + max(h, rest)) / surv, (T + h_turn) / surv
        floor += f_rest <= f_star + 1e-9
        turn += f_turn <= f_star + 1e-9
        if not args.quiet:
            code = search.Plan(tuple(node.plan_maneuvers()), 0).code() if node.parent is not None else "-"
            verdicts = ["kept" if fx <= f_star + 1e-9 else "pruned" for fx in (f_rest, f_turn)]
            print(f"f {f:7.3f}  T {T:5.2f}  surv {surv:.4f}  h {h:6.2f}  rest {rest:6.2f}  turn {h_turn:6.2f}"
                  f"  -> {verdicts[0]:6s} / {verdicts[1]:6s}  {code}")
    print(f"{args.scenario}: optimum f* = {f_star:.3f} s ({result.plan.code()}); {len(pops)} nodes popped "
          f"({result.iterations} expanded, {result.evaluations} evaluated); below f* with the exact time to go: "
          f"{floor}; with the turn-then-straight estimate: {turn}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
