"""`riskpilot montecarlo` and `riskpilot sim ...`: the simulator's command line (also `python -m hil_sim`)."""

from __future__ import annotations

import argparse
import json
import math
import time
from typing import Any

import numpy as np

from autopilot.arg_types import path_text, positive_int
from autopilot.arg_types import seed as seed_arg
from autopilot.output_dir import prepare_output_dir
from autopilot.scenario_args import add_start_goal_options, load_scenario_for
from planner.errors import RiskpilotError
from planner.plan import Plan, parse_plan
from planner.risk import evaluate_plan, initial_state
from planner.trims import TrimLibrary
from planner.vessel import planner_overrides
from planner.waypoints import waypoint_library


def plan_for(scenario: Any, trims: TrimLibrary, code: str | None, no_risk: bool) -> tuple[Plan, dict[str, Any]]:
    """The plan to fly: parsed from `code`, or found by the planner (risk-aware, or shortest with no_risk)."""
    world = scenario.world
    wps = waypoint_library(world, trims.cfg.planner.waypoint_buffer_m)
    if code is not None:
        return parse_plan(code, trims, world.start, wps, goal_heading_rad=world.goal.heading_rad), {}
    try:
        from planner.search import plan_scenario
    except ModuleNotFoundError:
        raise RiskpilotError("no --plan given and the planner is not available in this build") from None
    result = plan_scenario(world, trims, no_risk=no_risk, nu0=scenario.start_nu)
    if result.plan is None:
        hint = "" if result.status.value in ("invalid_start", "invalid_goal") else ": give one with --plan"
        raise RiskpilotError(f"the planner found no plan ({result.status.value}: {result.status.reason}){hint}")
    return result.plan, {"status": result.status.value, "iterations": result.iterations}


def cmd_montecarlo(args: argparse.Namespace) -> int:
    from hil_sim.montecarlo import fly_plan

    scenario = load_scenario_for(args)
    cfg = scenario.vessel
    if args.dt_obs is not None:   # checked against the [planner] field's range, as in a vessel file
        cfg = cfg.with_planner(**planner_overrides({"dt_obs_s": args.dt_obs}, "--dt-obs"))
    trims = TrimLibrary(cfg)
    plan, extra = plan_for(scenario, trims, args.plan, args.no_risk)
    nu0 = scenario.start_nu
    t0 = time.perf_counter()
    risk = evaluate_plan(trims, scenario.world, list(plan.maneuvers), cfg.planner.dt_obs_s,
                         start=initial_state(np.asarray(nu0, dtype=float)), with_samples=False)
    analytic_time = time.perf_counter() - t0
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


def cmd_calibrate(args: argparse.Namespace) -> int:
    """Choose dt_obs by Monte Carlo for the configured vessel; write the value and a short report."""
    from pathlib import Path

    from autopilot.config import load_vessel
    from hil_sim.calibrate import DT_GRID, canonical_cases, case_error, choose_dt, run_case

    cfg = load_vessel(args.vessel)
    out = Path(args.out)
    # before the Monte Carlo runs (minutes at the default --runs), not after them
    prepare_output_dir(out, f"--out {out}", "dt_obs.toml and the report are written there", RiskpilotError)
    trims = TrimLibrary(cfg)
    results = []
    for case in canonical_cases(trims):
        r = run_case(trims, case, args.runs, args.seed)
        results.append(r)
        if not args.json:
            print(f"  {case.name:<20} P_MC {r.p_mc:.4f} [{r.ci95[0]:.4f}, {r.ci95[1]:.4f}]", flush=True)
    best, score = choose_dt(results)
    report = {
        "vessel": cfg.hull.name, "runs": args.runs, "seed": args.seed, "dt_obs_s": best,
        "score_by_dt": {str(k): v for k, v in score.items()},
        "cases": [{"name": r.name, "plan": r.code, "p_mc": r.p_mc, "ci95": list(r.ci95),
                   "p_analytic": {str(k): v for k, v in r.p_analytic.items()},
                   "error_band": case_error(r.p_analytic[best], r.p_mc)} for r in results],
    }
    try:
        (out / "dt_obs.toml").write_text(f"# riskpilot calibrate: {cfg.hull.name}, {args.runs} runs, seed {args.seed}\n"
                                         f"[planner]\ndt_obs_s = {best}\n", encoding="utf-8")
        (out / "calibration.json").write_text(json.dumps(report, indent=1), encoding="utf-8")
        lines = [f"# dt_obs calibration for {cfg.hull.name}", "",
                 f"Chosen dt_obs = {best} s (smallest worst-case error in units of max(30 %, 1 point)); "
                 f"{args.runs} Monte Carlo runs per case, seed {args.seed}.", "",
                 "| case | plan | P_MC | 95 % CI | " + " | ".join(f"dt {d:g}" for d in DT_GRID) + " |",
                 "|---|---|---|---|" + "---|" * len(DT_GRID)]
        for r in results:
            lines.append(f"| {r.name} | {r.code} | {r.p_mc:.4f} | [{r.ci95[0]:.4f}, {r.ci95[1]:.4f}] | "
                         + " | ".join(f"{r.p_analytic[d]:.4f}" for d in DT_GRID) + " |")
        lines += ["", "worst error/band by dt: " + ", ".join(f"{d:g} s: {score[d]:.2f}" for d in DT_GRID)]
        (out / "calibration.md").write_text("\n".join(lines) + "\n", encoding="utf-8")
    except OSError as exc:
        raise RiskpilotError(f"--out {out}: cannot write the calibration files ({exc.strerror})") from None
    if args.json:
        print(json.dumps(report))
    else:
        print(f"dt_obs = {best} s  (worst error/band {score[best]:.2f}); written to {out / 'dt_obs.toml'} "
              f"and {out / 'calibration.md'}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    mc = sub.add_parser("montecarlo", help="fly a plan N times in the nonlinear simulator and compare P(hit)",
                        description="Plan (or take --plan), then fly the plan N times with the model's noise, "
                                    "counting footprint collisions; compare with the analytic P(hit).")
    mc.add_argument("scenario", help="scenario TOML file, or a built-in name (two-islands, harbour)")
    mc.add_argument("--plan", help="plan code to fly, e.g. 'a(cw2)(cw)' (two-islands' risk-aware plan) or 'bbab' "
                    "(default: the planner's plan)")
    mc.add_argument("--no-risk", action="store_true", help="with no --plan: fly the shortest plan instead")
    mc.add_argument("--runs", type=positive_int, required=True, help="number of Monte Carlo runs")
    mc.add_argument("--seed", type=seed_arg, required=True, help="random seed (same seed, same result)")
    mc.add_argument("--dt-obs", type=float, default=None, help="override the obstacle sample interval (s)")
    mc.add_argument("--json", action="store_true", help="print one JSON object")
    add_start_goal_options(mc)
    mc.set_defaults(func=cmd_montecarlo)

    cal = sub.add_parser("calibrate", help="choose the obstacle sample interval dt_obs by Monte Carlo",
                         description="Fly canonical plan/obstacle cases in the nonlinear simulator and pick the "
                                     "dt_obs whose analytic P(hit) agrees best (paper IV-B).")
    cal.add_argument("--vessel", default=None, help="vessel config TOML (default: the built-in vessel)")
    cal.add_argument("--runs", type=positive_int, default=2000, help="Monte Carlo runs per case (default 2000)")
    cal.add_argument("--seed", type=seed_arg, default=1, help="random seed (default 1)")
    cal.add_argument("--out", type=path_text, default="riskpilot-calibration",
                     help="directory for dt_obs.toml and the report")
    cal.add_argument("--json", action="store_true", help="print one JSON object")
    cal.set_defaults(func=cmd_calibrate)

    sim = sub.add_parser("sim", help="the simulator: wave series, lockstep missions, real-time HIL peer")
    sim_sub = sim.add_subparsers(dest="sim_command", metavar="SIMCOMMAND")
    sim_sub.required = True
    from hil_sim.waves_cli import add_waves_parser

    add_waves_parser(sim_sub)
    for name in ("hil_sim.hil", "hil_sim.lockstep_cli"):
        try:
            mod = __import__(name, fromlist=["register"])
        except ModuleNotFoundError as exc:
            if exc.name == name:
                continue
            raise
        mod.register(sim_sub)
