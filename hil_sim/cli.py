"""`riskpilot montecarlo` and `riskpilot sim ...`: the simulator's command line (also `python -m hil_sim`)."""

from __future__ import annotations

import argparse
import json
import math
import time
from typing import Any

from autopilot.scenario import load_scenario
from planner.errors import RiskpilotError
from planner.plan import Plan, parse_plan
from planner.risk import evaluate_plan, initial_state
from planner.trims import TrimLibrary
from planner.waypoints import waypoint_library


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if v <= 0:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {v}")
    return v


def _seed(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {v}")
    return v


def plan_for(scenario: Any, trims: TrimLibrary, code: str | None, no_risk: bool) -> tuple[Plan, dict[str, Any]]:
    """The plan to fly: parsed from `code`, or found by the planner (risk-aware, or shortest with no_risk)."""
    world = scenario.world
    wps = waypoint_library(world, trims.cfg.planner.waypoint_buffer_m)
    if code is not None:
        return parse_plan(code, trims, world.start, wps), {}
    try:
        from planner.search import plan_scenario
    except ModuleNotFoundError:
        raise RiskpilotError("no --plan given and the planner is not available in this build") from None
    result = plan_scenario(world, trims, no_risk=no_risk, nu0=scenario.start_nu)
    if result.plan is None:
        raise RiskpilotError(f"the planner found no plan ({result.status.value}): give one with --plan")
    return result.plan, {"status": result.status.value, "iterations": result.iterations}


def cmd_montecarlo(args: argparse.Namespace) -> int:
    from hil_sim.montecarlo import fly_plan

    scenario = load_scenario(args.scenario)
    cfg = scenario.vessel
    if args.dt_obs is not None:
        cfg = cfg.with_planner(dt_obs_s=args.dt_obs)
    trims = TrimLibrary(cfg)
    plan, extra = plan_for(scenario, trims, args.plan, args.no_risk)
    nu0 = scenario.start_nu
    t0 = time.perf_counter()
    risk = evaluate_plan(trims, scenario.world, list(plan.maneuvers), cfg.planner.dt_obs_s,
                         start=initial_state(nu0), with_samples=False)
    analytic_time = time.perf_counter() - t0
    import numpy as np

    mc = fly_plan(trims, scenario.world, list(plan.maneuvers), args.runs, args.seed, nu0=np.array(nu0))
    lo, hi = mc.ci95()
    out = {
        "plan": plan.code(),
        "plan_paper": plan.paper_code(),
        "duration_s": round(plan.duration_s, 4),
        "p_hit_analytic": risk.p_hit,
        "p_hit_mc": mc.p_hit,
        "ci95": [lo, hi],
        "runs": args.runs,
        "seed": args.seed,
        "dt_obs_s": cfg.planner.dt_obs_s,
        "analytic_time_s": analytic_time,
        "mc_time_s": mc.elapsed_s,
        **extra,
    }
    if args.json:
        print(json.dumps(out))
    else:
        inside = lo <= risk.p_hit <= hi
        print(f"plan {out['plan']}  ({plan.duration_s:.2f} s)")
        print(f"P(hit) analytic {risk.p_hit:.4f}   Monte Carlo {mc.p_hit:.4f}  95% CI [{lo:.4f}, {hi:.4f}]"
              f"  ({'inside' if inside else 'outside'})")
        speed = mc.elapsed_s / analytic_time if analytic_time > 0 else math.inf
        print(f"time analytic {analytic_time * 1e3:.2f} ms   Monte Carlo {mc.elapsed_s:.2f} s ({args.runs} runs)"
              f"   ratio {speed:.0f}x")
    return 0


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    mc = sub.add_parser("montecarlo", help="fly a plan N times in the nonlinear simulator and compare P(hit)",
                        description="Plan (or take --plan), then fly the plan N times with the model's noise, "
                                    "counting footprint collisions; compare with the analytic P(hit).")
    mc.add_argument("scenario", help="scenario TOML file, or a built-in name (two-islands, harbour)")
    mc.add_argument("--plan", help="plan code to fly, e.g. 'bbab' or 'c(cw)c(aw)' (default: the planner's plan)")
    mc.add_argument("--no-risk", action="store_true", help="with no --plan: fly the shortest plan instead")
    mc.add_argument("--runs", type=_positive_int, required=True, help="number of Monte Carlo runs")
    mc.add_argument("--seed", type=_seed, required=True, help="random seed (same seed, same result)")
    mc.add_argument("--dt-obs", type=float, default=None, help="override the obstacle sample interval (s)")
    mc.add_argument("--json", action="store_true", help="print one JSON object")
    mc.set_defaults(func=cmd_montecarlo)

    sim = sub.add_parser("sim", help="the simulator: wave series, lockstep missions, real-time HIL peer")
    sim_sub = sim.add_subparsers(dest="sim_command", metavar="SIMCOMMAND")
    sim_sub.required = True
    from hil_sim.waves_cli import add_waves_parser

    add_waves_parser(sim_sub)
    for name in ("hil_sim.hil", "hil_sim.lockstep"):
        try:
            mod = __import__(name, fromlist=["register"])
        except ModuleNotFoundError as exc:
            if exc.name == name:
                continue
            raise
        mod.register(sim_sub)
