"""`riskpilot demo [--out DIR] [--realtime] [--seed S]`: the whole system on the built-in two-island scenario, no hardware.

Default (lockstep, about 5-15 s): the unchanged onboard loop (`autopilot.loop.Autopilot`) flies
the simulated vessel (`hil_sim.lockstep.run_mission`: nonlinear plant, azimuth thruster, the
paper's 2.4 Hz / 2 cm regular waves from the west, GNSS / heading / gyro sensors) on a simulated
clock from the start to the goal, recording every cycle to MCAP; a scripted operator arms, sends
the goal and AUTO.

`--realtime` (about a minute): the same mission over the boat's own wires with separate
processes on loopback (riskpilot.rig): a python-can-remote CAN bus, `riskpilot sim hil` (the
vessel), `riskpilot run` (the service) and, in this process, a pymavlink ground station that
uploads the goal as a mission, arms and switches to AUTO, until the goal or `--timeout`.

Either way it writes into `--out` (default ./riskpilot-demo): the MCAP log, `report.md`,
`report.json` and the HTML report of `riskpilot log report` (logs_tools), and prints where they are.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path
from typing import Any

from autopilot.arg_types import path_text, positive_seconds
from autopilot.arg_types import seed as seed_arg
from autopilot.output_dir import prepare_output_dir
from autopilot.schemas import json_safe
from planner.errors import RiskpilotError

SCENARIO = "two-islands"
EXPECTED = {1: 0.6827, 2: 0.9545}


def _pct(v: Any) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "n/a"
    return f"{100 * v:.1f} %" if v == 0 or abs(v) >= 0.01 else f"{100 * v:.2g} %"


def _num(v: Any, fmt: str) -> str:
    return "n/a" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, fmt)


def log_facts(mcap: Path, world: Any) -> dict[str, Any]:
    """The figures the report shows, from the log itself (logs_tools.summary)."""
    from logs_tools.logfile import LogFile
    from logs_tools.summary import summarise

    with LogFile(mcap) as log:
        s = summarise(log, world=world)
    adopted = [p for p in s["plans"]["list"] if p.get("outcome") == "adopted"]
    first = adopted[0] if adopted else None
    return {
        "cycles": s["mission"]["cycles"], "duration_s": s["mission"]["duration_s"],
        "goal_reached": s["mission"]["goal_reached"], "distance_m": s["mission"]["distance_m"],
        "collisions": s["safety"].get("collisions"), "min_clearance_estimated_m": s["safety"].get("min_clearance_m"),
        "plan": None if first is None else first["code"], "p_hit": None if first is None else first["p_hit"],
        "plan_duration_s": None if first is None else first.get("duration_s"),
        "plans_adopted": [p["code"] for p in adopted], "plan_requests": s["plans"]["requests"],
        "bands": {k: {"cycles": b["cycles"], "within_1sigma": b["within_1sigma"], "within_2sigma": b["within_2sigma"]}
                  for k, b in s["bands"].items()},
        "missing_cycles": s["loop"]["missing_cycles"], "counter_gaps": s["loop"]["counter_gaps"],
        "loop_rate_hz": s["loop"]["achieved_rate_hz"], "failsafes": [e["reasons"] for e in s["failsafes"]["events"]],
    }


def write_reports(out: Path, mode: str, seed: int, mcap: Path, world: Any, facts: dict[str, Any],
                  extra: dict[str, Any]) -> dict[str, Path]:
    """report.json, report.md and (logs_tools) report.html next to the log; returns the paths."""
    files = {"log": mcap, "report_md": out / "report.md", "report_json": out / "report.json",
             "report_html": out / "report.html"}
    html_error = ""
    try:
        from logs_tools.logfile import LogFile
        from logs_tools.report import write_report

        with LogFile(mcap) as log:
            write_report(log, files["report_html"], world=world)
    except (ImportError, RiskpilotError) as exc:   # the HTML report is optional: say why it is missing
        html_error = str(exc)
        files.pop("report_html")
    data = {"scenario": SCENARIO, "mode": mode, "seed": seed, "waves": "paper (regular, 2.4 Hz, 2 cm, 0.27 m, from 270 deg)",
            **facts, **extra, "files": {k: str(v) for k, v in files.items()}}
    if html_error:
        data["report_html_error"] = html_error
    files["report_json"].write_text(json.dumps(json_safe(data), indent=1) + "\n", encoding="utf-8")
    files["report_md"].write_text(markdown(data), encoding="utf-8")
    return files


def markdown(d: dict[str, Any]) -> str:
    reached = "reached the goal" if d.get("goal_reached") else "did NOT reach the goal"
    coll = d.get("collided", (d.get("collisions") or 0) > 0)
    lines = [f"# riskpilot demo: {d['scenario']}, {d['mode']}", "",
             f"Waves: {d['waves']}; seed {d['seed']}.", "",
             f"* **Result:** {reached} after {_num(d.get('duration_s'), '.1f')} s ({d.get('cycles')} control cycles, "
             f"{d.get('missing_cycles')} missing), {'COLLISION' if coll else 'no collision'}.",
             f"* **Plan:** `{d.get('plan')}` with predicted P(hit) {_pct(d.get('p_hit'))} "
             f"(duration {_num(d.get('plan_duration_s'), '.1f')} s); plans adopted: "
             f"{', '.join(f'`{c}`' for c in d.get('plans_adopted') or []) or 'none'}.",
             f"* **Minimum clearance** of the hull: {_num(d.get('min_clearance_m'), '.3f')} m (true position), "
             f"{_num(d.get('min_clearance_estimated_m'), '.3f')} m (estimated, from the log).",
             f"* **Wall time** of the mission: {_num(d.get('mission_wall_s', d.get('wall_s')), '.1f')} s.", "",
             "## Tracking error against the predicted distribution", "",
             "Share of AUTO cycles whose error lies within the predicted mean ± kσ "
             "(Gaussian: 68.3 % within 1σ, 95.4 % within 2σ).", "",
             "| error | source | cycles | within 1σ | within 2σ |", "|---|---|---|---|---|"]
    for k, row in (d.get("truth_bands") or {}).items():
        lines.append(f"| {k} | true position (simulator) | {row['cycles']} | {_pct(row['within_1sigma'])} | "
                     f"{_pct(row['within_2sigma'])} |")
    for k, b in (d.get("bands") or {}).items():
        lines.append(f"| {k} | estimated (log) | {b['cycles']} | {_pct(b['within_1sigma'])} | "
                     f"{_pct(b['within_2sigma'])} |")
    lines += ["", "## Files", ""]
    lines += [f"* {k}: `{v}`" for k, v in d["files"].items()]
    lines += ["", "Look further with `riskpilot log summary FILE`, `riskpilot log plot FILE -o DIR`, or open the "
              "MCAP file in Foxglove.", ""]
    return "\n".join(lines)


# --- the two ways to run it ------------------------------------------------------------------------


def run_lockstep(out: Path, seed: int) -> tuple[Path, Any, dict[str, Any]]:
    from autopilot.scenario import load_scenario
    from hil_sim.lockstep import run_mission, waves_config

    sc = load_scenario(SCENARIO)
    mcap = out / "riskpilot-demo.mcap"
    t0 = time.perf_counter()
    res = run_mission(sc, waves_config("paper", seed), seed, record_path=mcap)
    s = res.summary()
    truth = {axis: {"cycles": s["band_samples"], "within_1sigma": s[f"within_1sigma_{axis}"],
                    "within_2sigma": s[f"within_2sigma_{axis}"]} for axis in ("cross", "along")}
    extra = {"collided": res.collided, "min_clearance_m": res.min_clearance_m, "time_s": res.time_s,
             "sim_s": res.sim_s, "speed_factor": res.speed_factor, "digest": res.digest, "truth_bands": truth,
             "mission_wall_s": time.perf_counter() - t0}
    if not res.reached_goal or res.collided:
        extra["problem"] = "collided" if res.collided else "did not reach the goal"
    return mcap, sc.world, extra


def run_realtime(out: Path, seed: int, timeout_s: float, say: Any) -> tuple[Path, Any, dict[str, Any]]:
    from autopilot.scenario import load_scenario
    from riskpilot import rig

    sc = load_scenario(SCENARIO)
    g = sc.world.goal
    ports = rig.RigPorts.free()
    hil_cfg, svc_cfg, logs = out / "hil.toml", out / "vessel.toml", out / "logs"
    w = sc.world.start
    hil_cfg.write_text(rig.hil_config_text(ports, seed, start=(w.x_m, w.y_m, math.degrees(w.psi_rad))),
                       encoding="utf-8")
    svc_cfg.write_text(rig.service_config_text(ports, SCENARIO), encoding="utf-8")
    say(f"realtime: CAN bus ws://127.0.0.1:{ports.can}/, navigation udp {ports.nav}, ground station udp {ports.gcs}")
    procs: list[Any] = []
    flight = None
    svc_out = ""
    try:
        procs.append(rig.start_can_server(ports.can))
        procs.append(rig.start_hil(hil_cfg))
        say("realtime: riskpilot sim hil is up")
        svc = rig.start_service(svc_cfg, logs)
        procs.append(svc)
        say("realtime: riskpilot run is up")
        gcs = rig.ScriptedGcs(ports.gcs)
        try:
            flight = gcs.fly_to(g.x_m, g.y_m, g.radius_m, timeout_s, log=lambda m: say("gcs: " + m))
        finally:
            gcs.close()
        rc, svc_out, svc_err = rig.stop_process(svc)
        procs.remove(svc)
        if rc != 0:
            raise RiskpilotError(f"riskpilot run exited with status {rc}: {svc_err.strip()[-400:]}")
    finally:
        for p in reversed(procs):
            rig.stop_process(p)
    files = sorted(logs.glob("riskpilot_*.mcap"))
    if not files:
        raise RiskpilotError(f"riskpilot run wrote no log in {logs}")
    extra: dict[str, Any] = {"service_stop_line": svc_out.strip().splitlines()[-1] if svc_out.strip() else "",
                             "configs": {"hil": str(hil_cfg), "service": str(svc_cfg)}}
    if flight is not None:
        extra.update(gcs_reached=flight.reached, gcs_final_distance_m=flight.distance_m, gcs_elapsed_s=flight.elapsed_s)
        if not flight.reached:
            extra["problem"] = "the ground station did not see the vessel reach the goal"
    return files[-1], sc.world, extra


def cmd_demo(args: argparse.Namespace) -> int:
    if args.timeout is not None and not args.realtime:   # (it was ignored silently)
        raise RiskpilotError("--timeout is for --realtime only: the lockstep demo runs on a simulated clock and "
                             "ends at the goal or at its own time limit (three times the straight-line time plus 60 s)")
    out = Path(args.out)
    prepare_output_dir(out, f"--out {out}", "the demo writes its log and report there", RiskpilotError)
    t0 = time.perf_counter()

    def say(msg: str) -> None:
        print(msg, flush=True)

    if args.realtime:
        mcap, world, extra = run_realtime(out, args.seed, 120.0 if args.timeout is None else args.timeout, say)
        mode = "real time: riskpilot sim hil + riskpilot run over MAVLink and CAN on loopback"
    else:
        say(f"demo: {SCENARIO} in the paper's waves, lockstep (the onboard loop on a simulated clock) ...")
        mcap, world, extra = run_lockstep(out, args.seed)
        mode = "lockstep: the onboard loop against the simulated vessel (hil_sim.lockstep)"
    facts = log_facts(mcap, world)
    extra["wall_s"] = time.perf_counter() - t0
    files = write_reports(out, mode, args.seed, mcap, world, facts, extra)
    extra["wall_s"] = time.perf_counter() - t0
    verdict = "reached the goal" if facts["goal_reached"] else "did NOT reach the goal"
    clear = extra.get("min_clearance_m", facts["min_clearance_estimated_m"])
    say(f"demo: {verdict} in {_num(facts['duration_s'], '.1f')} s, plan {facts['plan']} "
        f"P(hit) {_pct(facts['p_hit'])}, min clearance {_num(clear, '.3f')} m, {facts['cycles']} cycles "
        f"({facts['missing_cycles']} missing); wall time {extra['wall_s']:.1f} s")
    for key, label in (("log", "MCAP log"), ("report_md", "report"), ("report_json", "report (JSON)"),
                       ("report_html", "report (HTML)")):
        if key in files:
            say(f"{label:14s} {files[key]}")
    return 0 if "problem" not in extra and facts["goal_reached"] else 1


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("demo", help="the whole system on the built-in two-island scenario in waves, no hardware",
                       description="Fly the built-in two-island scenario with the paper's waves: the onboard loop "
                                   "against the simulated vessel, to the goal; write the MCAP log and a short report "
                                   "and print where they are.  Lockstep by default (seconds); --realtime runs the "
                                   "service and the simulator as separate processes over MAVLink and CAN.")
    p.add_argument("--out", type=path_text, default="riskpilot-demo", metavar="DIR",
                   help="output directory (default ./riskpilot-demo)")
    p.add_argument("--realtime", action="store_true",
                   help="separate processes in real time: riskpilot sim hil, riskpilot run, a scripted ground station")
    p.add_argument("--seed", type=seed_arg, default=1, metavar="S", help="seed of waves and sensors (default 1)")
    p.add_argument("--timeout", type=positive_seconds, default=None, metavar="S",
                   help="--realtime: give up on the goal after this many seconds (default 120)")
    p.set_defaults(func=cmd_demo)
