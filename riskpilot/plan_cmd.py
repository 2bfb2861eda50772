"""`riskpilot plan SCENARIO [--no-risk] [--json] [--plot FILE.png] [--deadline S] [--start ...] [--goal ...]`:
wiring of scenario, planner and output."""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from autopilot.arg_types import positive_seconds
from autopilot.clock import MonotonicClock
from autopilot.scenario import Scenario, load_scenario
from autopilot.scenario_args import add_start_goal_options, load_scenario_for
from logs_tools.progress import Progress
from planner.errors import RiskpilotError
from planner.maneuvers import Maneuver
from planner.risk import initial_state
from planner.search import Budget, Planner, PlanResult
from planner.trims import TrimLibrary
from planner.waypoints import goal_waypoint


def maneuver_dict(m: Maneuver) -> dict[str, Any]:
    return {
        "kind": m.kind, "letter": m.letter, "duration_s": m.duration_s, "termination": m.termination,
        "start": [m.start.x_m, m.start.y_m, m.start.psi_rad], "end": [m.end.x_m, m.end.y_m, m.end.psi_rad],
        "waypoint": m.waypoint,
    }


def result_dict(result: PlanResult, planning_time_s: float) -> dict[str, Any]:
    plan = result.plan
    out: dict[str, Any] = {
        "status": result.status.value,
        "plan": plan.code() if plan else None,
        "plan_paper": plan.paper_code() if plan else None,
        "duration_s": result.duration_s if plan else None,
        "p_hit": result.p_hit if plan else None,
        "cost_s": result.cost_s if plan and math.isfinite(result.cost_s) else None,
        "iterations": result.iterations,
        "heuristic_weight": result.heuristic_weight,
        "evaluations": result.evaluations,
        "generated": result.generated,
        "planning_time_s": planning_time_s,
        "maneuvers": [maneuver_dict(m) for m in plan.maneuvers] if plan else [],
        "reference": plan.reference(0.5).tolist() if plan else [],
    }
    return out


@dataclass(frozen=True)
class _ReportingBudget(Budget):
    """The CLI's budget: the same limits, and each expansion count shown on the progress line (the planner itself
    does no I/O; the fallback search's share and rest keep this class)."""

    progress: Progress | None = None

    def expired(self, expansions: int) -> bool:
        if self.progress is not None:
            self.progress.total = self.max_expansions
            self.progress.update(expansions, "expansions")
        return super().expired(expansions)


def run_planner(scenario_ref: str | Scenario, no_risk: bool, record_tree: bool = False,
                deadline_s: float | None = None, progress: Progress | None = None
                ) -> tuple[Any, TrimLibrary, PlanResult, float]:
    scenario = load_scenario(scenario_ref) if isinstance(scenario_ref, str) else scenario_ref
    trims = TrimLibrary(scenario.vessel)
    clock = MonotonicClock()
    cfg = scenario.vessel.planner
    limit = cfg.deadline_s if deadline_s is None else deadline_s
    t0 = clock.now_ns()
    budget = _ReportingBudget(cfg.max_expansions, t0 + int(limit * 1e9) if limit > 0 else None, clock.now_ns,
                              progress=progress)
    start = initial_state(np.asarray(scenario.start_nu, dtype=float))
    try:
        result = Planner(trims).plan(scenario.world, start, no_risk=no_risk, budget=budget, record_tree=record_tree)
    finally:
        if progress is not None:
            progress.done()
    return scenario, trims, result, (clock.now_ns() - t0) / 1e9


def cmd_plan(args: argparse.Namespace) -> int:
    if args.plot is not None and not str(args.plot).lower().endswith(".png"):
        raise RiskpilotError(f"--plot {args.plot}: the plot is written as PNG, give a file name ending in .png")
    if args.plot is not None and not Path(args.plot).resolve().parent.is_dir():
        raise RiskpilotError(f"--plot {args.plot}: no such directory {str(Path(args.plot).resolve().parent)!r}")
    progress = Progress(0, "planning", Progress.wanted(args.progress))
    scenario, trims, result, dt = run_planner(load_scenario_for(args), args.no_risk,
                                              record_tree=args.plot is not None, deadline_s=args.deadline,
                                              progress=progress)
    out = result_dict(result, dt)
    world = scenario.world
    wp = goal_waypoint(world)     # the goal's centre unless the hull does not fit there (then moved into the circle)
    out["goal_waypoint"] = [float(wp[0]), float(wp[1])]
    if args.plot is not None:     # without a plan too: the tree shows where the search went
        from logs_tools.plan_plot import plot_plan

        title = f"{scenario.name}: {out['plan_paper']}" if result.plan is not None else scenario.name
        try:
            plot_plan(args.plot, scenario.world, result, trims, title=title)
        except OSError as exc:
            raise RiskpilotError(f"--plot {args.plot}: cannot write the plot ({exc.strerror or exc})") from None
        out["plot"] = str(args.plot)
    if args.json:
        print(json.dumps(out))
    else:
        if result.plan is None:
            print(f"no plan: {result.status.value} after {result.iterations} iterations ({dt * 1e3:.1f} ms): "
                  f"{result.status.reason}")
            if "plot" in out:
                print(f"plot of the search written to {out['plot']}")
        else:
            print(f"plan {out['plan_paper']}   (code {out['plan']})")
            print(f"duration {result.duration_s:.2f} s   P(hit) {result.p_hit:.4f}   cost {out['cost_s']:.2f} s"
                  if out["cost_s"] is not None else f"duration {result.duration_s:.2f} s   P(hit) {result.p_hit:.4f}")
            print(f"{result.iterations} iterations, {result.evaluations} evaluations, {dt * 1e3:.1f} ms")
            if not np.array_equal(wp, world.goal.xy()):
                clear = float(world.fixed().clearance(wp[None, :])[0])
                print(f"the goal's centre is inside an obstacle (with the hull's footprint): its waypoint is "
                      f"({wp[0]:.3f}, {wp[1]:.3f}) in the circle, {clear * 100:.1f} cm clear of it")
            cfg = scenario.vessel.planner
            if result.heuristic_weight != cfg.heuristic_weight:
                print(f"found by the fallback search at heuristic weight {result.heuristic_weight:g} (cost at most "
                      f"{result.heuristic_weight:g}x the optimum) after the search at {cfg.heuristic_weight:g} "
                      f"ran out of its {cfg.fallback_share:g} of the budget")
            if "plot" in out:
                print(f"plot written to {out['plot']}")
    return 0 if result.plan is not None else 1


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("plan", help="plan from the scenario's start to its goal (risk-aware A*)",
                       description="Plan with the risk-aware A* (cost T / (1 - P_hit)); --no-risk plans for "
                                   "duration alone (the paper's shortest plan).")
    p.add_argument("scenario", help="scenario TOML file, or a built-in name (two-islands, harbour)")
    p.add_argument("--no-risk", action="store_true", help="plan for duration alone")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--plot", metavar="FILE.png", help="draw obstacles, waypoints, search tree, plan and envelopes")
    p.add_argument("--deadline", type=positive_seconds, default=None, metavar="S", help="planning deadline in seconds")
    p.add_argument("--progress", action="store_true",
                   help="show the search's expansions on stderr even when it is not a terminal (always when it is)")
    add_start_goal_options(p)
    p.set_defaults(func=cmd_plan)
