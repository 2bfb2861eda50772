"""`riskpilot log replay`: re-run the planner on every logged plan request and compare the decisions.

For each request with a logged result, the planner is rebuilt from the vessel config recorded in
the log (metadata riskpilot.config; else the scenario's or the built-in vessel, said so) and run
on the world recorded in the log (metadata riskpilot.world or a scenario attachment; else
`--scenario`) from the logged start: pose start_x/y/heading, velocity start_u/v/r, covariance
diag(sigma0_diag), mission time of the adoption point (adopt_at_ns, or the request time when
holding).  Same decision = same status, same plan code, cost and P(hit) equal to 1e-6 relative; "same plan"
= same status and code with different numbers; anything else is a different plan.

The start's mean pose error and the whole of Sigma0 come from start_pose_error and sigma0 (logs from
before they were recorded: zero and diag(sigma0_diag)), the goal from goal_x_m / goal_y_m / goal_radius_m
(a goal changed in flight is replayed as it was flown; older logs: the recorded world's goal).  What the
log does not hold, and so can explain a difference: the onboard wall-clock deadline (the replay has only
the expansion budget).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from logs_tools.logfile import LogError, LogFile
from logs_tools.progress import Progress
from logs_tools.typed import RecordFields, missing_note
from planner.errors import RiskpilotError

REL_TOL = 1e-6
PLAN = "/riskpilot/plan"
# the fields of a logged result the comparison needs: without one the request is not replayed (said so)
COMPARED = ("status", "code", "cost_s", "p_hit")


def _num(v: Any) -> float:
    return math.nan if v is None else float(v)


def _close(a: float, b: float) -> bool:
    if math.isnan(a) and math.isnan(b):
        return True
    if math.isinf(a) or math.isinf(b):
        return a == b
    return abs(a - b) <= REL_TOL * max(abs(a), abs(b)) + 1e-12


def _setup(log: LogFile, scenario: str | None) -> tuple[Any, Any, list[str]]:
    notes = []
    sc = None
    if scenario is not None:
        from autopilot.scenario import load_scenario

        sc = load_scenario(scenario)
    world, src = log.world()
    if world is None:
        if sc is None:
            raise LogError(f"{log.path}: records no world (no riskpilot.world metadata or scenario attachment); "
                           "pass --scenario FILE to replay against it")
        world, src = sc.world, f"--scenario {scenario}"
    notes.append(f"world from {src}" + ("" if sc is None or src.startswith("--scenario") else
                                        f"; --scenario {scenario} not used for the world: the log records its own"))
    try:
        vessel, vessel_src = log.vessel_with_source()
    except LogError as exc:
        vessel = None
        notes.append(f"the recorded config is not a vessel config ({str(exc).split('(', 1)[-1].rstrip(')')})")
    if vessel is not None:
        sha = log.metadata().get("riskpilot.config", {}).get("config_sha256", "")
        notes.append(f"vessel config from the log: {vessel_src} (config sha256 {sha[:12]})")
    elif sc is not None:
        vessel = sc.vessel
        notes.append(f"vessel from --scenario {scenario} (none usable in the log)")
    else:
        from autopilot.config import load_vessel

        vessel = load_vessel(None)
        notes.append("no vessel config in the log: the built-in default vessel is used")
    return world, vessel, notes


def _requests(log: LogFile, f: RecordFields) -> list[dict[str, Any]]:
    """One entry per request with a logged result: the REQUESTED time and the RESULT event (an event's time, kind
    and request id are needed: one sentence when missing)."""
    req_t: dict[int, int] = {}
    out = []
    for topic, t, d in log.messages([PLAN]):
        rid, kind = int(f.need(topic, d, "request_id", t)), f.need(topic, d, "event", t)
        t_ns = int(f.need(topic, d, "t_ns", t))
        if kind == "requested":
            req_t[rid] = t_ns
        elif kind == "result":
            d.pop("reference", None)
            d.pop("envelope", None)
            out.append({"t_request_ns": req_t.get(rid, t_ns), "result": d})
    return out


def _explain(logged: dict[str, Any], status: str, code: str, cost: float, p_hit: float, letters: list[str],
             weight: float = math.nan) -> list[str]:
    why = []
    ls, lc = logged["status"] or "failed", logged["code"]
    if ls != status:
        if ls == "timeout":
            why.append(f"onboard the search hit its deadline ({_num(logged.get('deadline_s')):g} s; it ran "
                       f"{_num(logged.get('planning_time_s')):.2f} s, {logged.get('iterations', 'n/a')} expansions); "
                       "the replay has no wall-clock deadline")
        else:
            why.append(f"status {ls} onboard, {status} in the replay")
    lw = _num(logged.get("heuristic_weight"))
    if lc != code and math.isfinite(lw) and lw != weight:
        why.append(f"onboard the plan came from the search at heuristic weight {lw:g}, the replay's from {weight:g} "
                   "(the fallback search takes over when the first runs out of its share of the budget, and the "
                   "replay has no wall-clock deadline)")
    elif lc != code:
        logged_letters = [m["letter"] for m in logged.get("maneuvers") or []]
        k = next((i for i, (a, b) in enumerate(zip(logged_letters, letters)) if a != b),
                 min(len(logged_letters), len(letters)))
        lcost = _num(logged["cost_s"])
        first = f"plans part at maneuver {k + 1}"
        if cost < lcost - 1e-9:
            why.append(f"{first}: the replay found a cheaper plan ({cost:.3f} s vs {lcost:.3f} s), so the onboard "
                       "search was cut short or solved a different problem")
        elif cost > lcost + 1e-9:
            why.append(f"{first}: the logged plan is cheaper ({lcost:.3f} s vs {cost:.3f} s), so the replay is not "
                       "solving the same problem (world, goal, vessel config or start error differ)")
        else:
            why.append(f"{first}: equal cost, a tie broken differently")
    elif not (_close(_num(logged["cost_s"]), cost) and _close(_num(logged["p_hit"]), p_hit)):
        full = len(logged.get("sigma0") or ()) == 36 and len(logged.get("start_pose_error") or ()) == 3
        cause = ("the planner differs (software version or a cache-dependent cell of the linearisation)" if full else
                 "the start error statistics differ (this log keeps only the diagonal of Sigma0 and not the mean "
                 "pose error at the start; logs from this version keep both)")
        why.append(f"same maneuvers, different cost/P(hit) ({_num(logged['cost_s']):.6f} s / {_num(logged['p_hit']):.3g} "
                   f"logged, {cost:.6f} s / {p_hit:.3g} replayed): {cause}")
    return why


def _start_statistics(d: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """Sigma0 and the mean pose error at the start of a logged request: the full covariance and pose error
    when the log has them (sigma0, start_pose_error), else diag(sigma0_diag) and zero (older logs)."""
    full = [_num(v) for v in d.get("sigma0") or []]
    if len(full) == 36 and all(math.isfinite(v) for v in full):
        sigma0 = np.array(full).reshape(6, 6)
    else:
        diag = [_num(v) for v in d.get("sigma0_diag") or []]
        sigma0 = np.diag(diag) if len(diag) == 6 and all(math.isfinite(v) for v in diag) else np.zeros((6, 6))
    pose = [_num(v) for v in d.get("start_pose_error") or []]
    ebar_pose0 = np.array(pose) if len(pose) == 3 and all(math.isfinite(v) for v in pose) else np.zeros(3)
    return sigma0, ebar_pose0


def _goal_of(d: dict[str, Any], world: Any) -> Any:
    """The world with the goal the logged request was planned to (goal_x_m, goal_y_m, goal_radius_m), or as
    it is when the log does not have it (logs from before it was recorded)."""
    from dataclasses import replace

    from logs_tools.world_meta import plan_goal
    from planner.world import Goal

    g = plan_goal(d)
    if g is None or g[2] <= 0.0:
        return world
    return replace(world, goal=Goal(*g)) if (world.goal.x_m, world.goal.y_m, world.goal.radius_m) != g else world


def replay(log: LogFile, scenario: str | None = None, max_expansions: int = 20000, progress: bool = False,
           limit: int = 0) -> dict[str, Any]:
    from planner.risk import initial_state
    from planner.search import Budget, Planner
    from planner.trims import TrimLibrary
    from planner.world import Pose

    world, vessel, notes = _setup(log, scenario)
    fields = RecordFields(log.path)
    reqs = _requests(log, fields)
    if not reqs:
        raise LogError(f"{log.path}: has no plan results on /riskpilot/plan, nothing to replay")
    if limit > 0:
        reqs = reqs[:limit]
    try:
        planner = Planner(TrimLibrary(vessel))
    except RiskpilotError as exc:
        raise LogError(f"{log.path}: the planner cannot be built from the recorded vessel config ({exc})") from None
    prog = Progress(len(reqs), "replay", Progress.wanted(progress))
    rows = []
    for i, item in enumerate(reqs):
        prog.update(i)
        d = item["result"]
        g = {k: fields.get(PLAN, d, k) for k in ("start_x_m", "start_y_m", "start_heading_rad", "start_u_mps",
                                                 "start_v_mps", "start_r_radps", *COMPARED)}
        pose = Pose(_num(g["start_x_m"]), _num(g["start_y_m"]), _num(g["start_heading_rad"]))
        nu0 = np.array([_num(g["start_u_mps"]), _num(g["start_v_mps"]), _num(g["start_r_radps"])])
        sigma0, ebar_pose0 = _start_statistics(d)
        status = None if g["status"] is None else g["status"] or "failed"
        row: dict[str, Any] = {"request_id": int(d["request_id"]), "reason": fields.get(PLAN, d, "reason"),
                               "logged": {"status": status, "code": g["code"], "cost_s": g["cost_s"],
                                          "p_hit": g["p_hit"], "iterations": fields.get(PLAN, d, "iterations")}}
        absent = [k for k in COMPARED if k not in d]
        if absent:
            row.update(same=None, replayed=None,
                       why=[f"not replayed: the logged result has no {', '.join(map(repr, absent))} to compare with "
                            "(a log of another software version?)"])
            rows.append(row)
            continue
        if not all(math.isfinite(v) for v in (pose.x_m, pose.y_m, pose.psi_rad, *nu0)):
            row.update(same=None, why=["not replayed: the logged start state is incomplete (non-finite)"],
                       replayed=None)
            rows.append(row)
            continue
        t0_rec = d.get("t0_abs_s")
        # the moving obstacles' clock as the loop gave it to the planner; older logs: the loop clock itself
        t0_abs = float(t0_rec) if t0_rec is not None and math.isfinite(float(t0_rec)) else \
            (adopt if (adopt := fields.get(PLAN, d, "adopt_at_ns", -1)) >= 0 else item["t_request_ns"]) * 1e-9
        res = planner.plan(_goal_of(d, world).with_start(pose), initial_state(nu0, ebar_pose0, sigma0),
                           t0_abs=t0_abs, budget=Budget(max_expansions))
        code = res.plan.code() if res.plan is not None else ""
        letters = [m.letter for m in res.plan.maneuvers] if res.plan is not None else []
        row["replayed"] = {"status": res.status.value, "code": code,
                           "cost_s": res.cost_s if math.isfinite(res.cost_s) else None,
                           "p_hit": res.p_hit, "iterations": res.iterations}
        why = _explain(d, res.status.value, code, float(res.cost_s), float(res.p_hit), letters, res.heuristic_weight)
        same_plan = res.status.value == (d["status"] or "failed") and code == d["code"]
        row.update(same=not why, same_plan=same_plan, why=why)
        rows.append(row)
    prog.done()
    done = [r for r in rows if r["same"] is not None]
    missing = fields.missing()
    note = missing_note(missing, {t: log.message_count([t]) for t in missing})
    if note:
        notes.append(note)
    return {"file": str(log.path), "notes": notes, "missing_fields": missing, "requests": len(rows), "replayed": len(done),
            "same": sum(bool(r["same"]) for r in done),
            "same_plan_only": sum(bool(r.get("same_plan")) and not r["same"] for r in done),
            "all_same": all(r["same"] for r in done), "all_same_plan": all(r.get("same_plan") for r in done),
            "list": rows}


def format_replay(r: dict[str, Any]) -> str:
    diff = r["replayed"] - r["same"] - r["same_plan_only"]
    out = [f"replay of {r['requests']} plan requests in {r['file']}: {r['same']} same decision, "
           f"{r['same_plan_only']} same plan with different numbers, {diff} different plan, "
           f"{r['requests'] - r['replayed']} not replayable"]
    out += [f"  ({n})" for n in r["notes"]]
    for row in r["list"]:
        lg, rp = row["logged"], row["replayed"]
        head = f"#{row['request_id']:<3} {row['reason'] or 'n/a':<17} logged {lg['status'] or 'n/a'} {lg['code'] or '-'} " \
               f"cost {_num(lg['cost_s']):.3f} s P(hit) {_num(lg['p_hit']):.3g}"
        if rp is not None:
            head += f" | replay {rp['status']} {rp['code'] or '-'} cost {_num(rp['cost_s']):.3f} s P(hit) {rp['p_hit']:.3g}"
        tag = ("  same      " if row["same"] else "  skipped   " if row["same"] is None
               else "  same plan " if row.get("same_plan") else "  DIFFERS   ")
        out.append(tag + head)
        out += [f"             why: {w}" for w in row["why"]]
    return "\n".join(out)
