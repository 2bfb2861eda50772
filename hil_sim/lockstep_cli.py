"""`riskpilot sim lockstep SCENARIO [--seed N] [--waves W] [--max-time S] [--json] [--log PATH] [--start ...]
[--goal ...]`: one lockstep mission (hil_sim.lockstep.run_mission) from the command line, its verdict and
tracking figures, optionally recorded to MCAP."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from autopilot.arg_types import path_text, positive_seconds, seed32
from autopilot.scenario_args import add_start_goal_options, load_scenario_for
from autopilot.schemas import json_safe
from hil_sim.disturbance_file import read_disturbance
from hil_sim.lockstep import run_mission, waves_config
from planner.errors import RiskpilotError
from planner.result import Status
from planner.search import refusal


def cmd_lockstep(args: argparse.Namespace) -> int:
    sc = load_scenario_for(args)
    if sc.world.goal.has_heading:
        raise RiskpilotError("the goal has an arrival heading, but the onboard loop flies position goals only (an "
                             "arrival alignment turns in place without position feedback and drifts off the goal "
                             "in waves); plan it with 'riskpilot plan' or 'montecarlo' (docs/planner.md)")
    # a start or goal the planner refuses (its own tests): the loop would fly nothing, and a start in an obstacle
    # 'COLLIDED' at once, a goal outside the bounds held until the time limit, neither naming the start or goal
    refused = refusal(sc.world)
    if refused is not None:
        raise RiskpilotError(f"the planner would find no plan ({refused.value}: {refused.reason}); move it with "
                             f"{'--start' if refused is Status.INVALID_START else '--goal'} or in the scenario")
    log_path = _log_target(args.log) if args.log is not None else None
    res = run_mission(sc, waves_config(args.waves, args.seed), args.seed, max_time_s=args.max_time,
                      record_path=log_path)
    out = res.summary()
    replayed_s = _replayed_span_s(args.waves)
    if replayed_s is not None:
        # a file shorter than the mission is replayed from its start again (replay_end 'repeat'): say so
        out["waves_file_s"] = replayed_s
        out["waves_repeated"] = res.sim_s > replayed_s
    if args.json:
        print(json.dumps(json_safe(out), allow_nan=False))   # (a share of no cycles is NaN: null)
    else:
        verdict = "reached the goal" if res.reached_goal else ("COLLIDED" if res.collided else "did not reach the goal")
        print(f"{sc.name}: {verdict} at t = {res.time_s:.1f} s, min clearance {res.min_clearance_m:.3f} m, "
              f"plans {', '.join(res.plan_codes) or '-'}")
        print(f"tracking error within predicted 1 sigma / 2 sigma: cross {out['within_1sigma_cross']:.0%} / "
              f"{out['within_2sigma_cross']:.0%}, along {out['within_1sigma_along']:.0%} / "
              f"{out['within_2sigma_along']:.0%} ({out['band_samples']} cycles)")
        print(f"{res.cycles} cycles, {res.sim_s:.1f} s simulated in {res.wall_s:.2f} s ({res.speed_factor:.0f}x), "
              f"digest {res.digest[:16]}")
        if replayed_s is not None and res.sim_s > replayed_s:
            print(f"waves: {args.waves} covers {replayed_s:.1f} s, replayed from its start again after that "
                  f"({res.sim_s / replayed_s:.1f} times over the {res.sim_s:.1f} s flown)")
        if res.log_files and not res.log_error:
            print(f"log: {', '.join(res.log_files)}")
    if res.log_error:
        raise RiskpilotError(f"--log {args.log}: logging stopped: {res.log_error}")
    return 0 if res.reached_goal and not res.collided else 1


def _log_target(text: str) -> Path:
    """--log: an .mcap file (overwritten) or a directory (riskpilot_NNNN.mcap inside, a new index each run);
    a path under a plain file, an existing directory given as FILE.mcap, or an existing plain file not named
    .mcap (taken for a directory, it failed only after the flight), is refused before flying."""
    path = Path(text)
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise RiskpilotError(f"--log {text}: {parent} is not a directory")
            break
    if path.suffix == ".mcap" and path.is_dir():
        raise RiskpilotError(f"--log {text}: is a directory; give a directory without the .mcap suffix or a file")
    if path.suffix != ".mcap" and path.exists() and not path.is_dir():
        raise RiskpilotError(f"--log {text}: is a file but not an .mcap file; give a FILE.mcap (overwritten) "
                             "or a directory")
    return path


def _replayed_span_s(waves: str) -> float | None:
    """The time a `--waves FILE` covers (s), None for 'paper' and 'none'."""
    if waves in ("paper", "none"):
        return None
    rec = read_disturbance(waves)
    return round((rec.end_ns - rec.t0_ns) * 1e-9, 9)


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("lockstep", help="fly a scenario with the onboard loop in lockstep with the simulator",
                       description="Software in the loop: the unchanged autopilot on a simulated clock flies the "
                                   "scenario in the nonlinear simulator with waves and sensors; deterministic.")
    p.add_argument("scenario", help="scenario TOML file, or a built-in name (two-islands, harbour)")
    p.add_argument("--seed", type=seed32, default=1, help="seed of waves, sensors and plant noise (default 1)")
    p.add_argument("--waves", default="paper", help="'paper' (regular 2.4 Hz, 2 cm), 'none', or a disturbance file")
    p.add_argument("--max-time", type=positive_seconds, default=None, help="stop after this much simulated time (s)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--log", type=path_text, default=None, metavar="PATH",
                   help="record the mission to MCAP: a FILE.mcap (overwritten) or a directory; the same seed gives "
                        "the same bytes")
    add_start_goal_options(p)
    p.set_defaults(func=cmd_lockstep)


__all__ = ["cmd_lockstep", "register"]
