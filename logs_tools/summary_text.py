"""Human-readable text of a summary dict (logs_tools.summary): short sections, one fact per line."""

from __future__ import annotations

from typing import Any


def _n(v: Any, fmt: str = "{:.3f}", none: str = "n/a") -> str:
    return none if v is None else fmt.format(v)


def _s(v: Any, none: str = "n/a") -> str:
    """A text field of a record; `none` when the record did not have it (None)."""
    return none if v is None else str(v)


def _pct(v: Any) -> str:
    return "n/a" if v is None else f"{100 * v:.1f} %"


def _p_hit(v: Any) -> str:
    return "n/a" if v is None else f"{100 * v:.3g} %"


def _mission(s: dict[str, Any]) -> list[str]:
    m = s["mission"]
    out = [f"log {s['file']} ({s['bytes']} B, software {s['software_version'] or 'unknown'})"]
    out += [f"  note: {n}" for n in (s.get("world_note"), s.get("missing_note")) if n]
    out += ["", "mission"]
    if m["cycles"] == 0:
        out.append("  no control cycles recorded on /riskpilot/cycle")
    out.append(f"  duration {_n(m['duration_s'], '{:.2f}')} s, {m['cycles']} cycles, "
               f"distance travelled {_n(m['distance_m'], '{:.2f}')} m")
    if m["goal"] is not None:
        g = m["goal"]
        reached = {True: "reached", False: "NOT reached", None: "not known (no position recorded)"}[m["goal_reached"]]
        out.append(f"  goal ({g['x_m']:g}, {g['y_m']:g}) r {g['radius_m']:g} m: {reached}, "
                   f"final distance {_n(g['final_distance_m'])} m")
    else:
        out.append("  goal: not recorded" + ("; a mode change reports 'goal reached'" if m["goal_reached"] else ""))
    for ev in m.get("mission_events", []):
        out.append("  " + _mission_event(ev))
    if m.get("mission_events_total", 0) > len(m.get("mission_events", [])):
        out.append(f"  ... {m['mission_events_total'] - len(m['mission_events'])} more mission events (see --json)")
    return out


def _mission_event(ev: dict[str, Any]) -> str:
    """One step of an uploaded mission, e.g. 't   17.75 s  item 0 (1.9, 1) reached'."""
    t = f"t {_n(ev['t_s'], '{:7.2f}')} s  "
    kind = ev["event"]
    where = f" ({ev['x_m']:g}, {ev['y_m']:g})" if ev.get("x_m") is not None and ev.get("y_m") is not None else ""
    if kind == "loaded":
        return t + f"mission of {ev.get('items', 0)} items uploaded"
    if kind == "current":
        hold = f", hold {ev['hold_s']:g} s" if ev.get("hold_s") else ""
        r = f" r {ev['radius_m']:g} m" if ev.get("radius_m") is not None else ""
        return t + f"item {ev['seq']}{where}{r}{hold}: flying to it"
    if kind == "reached":
        return t + f"item {ev['seq']}{where} reached"
    if kind == "complete":
        return t + f"mission complete (last item {ev['seq']})"
    said = {"cleared": "mission cleared (empty upload)", "replaced": "mission replaced by a fly-to goal"}
    return t + said.get(str(kind), str(kind))


def _safety(sf: dict[str, Any]) -> list[str]:
    out = ["", "safety"]
    if sf.get("clearance_computed", sf["world_known"]):
        out.append(f"  minimum hull clearance {_n(sf['min_clearance_m'])} m at t = "
                   f"{_n(sf['min_clearance_t_s'], '{:.2f}')} s")
        out.append(f"  collisions {sf['collisions']} ({sf['collision_cycles']} cycles), near misses "
                   f"{sf['near_misses']} (clearance < {sf['near_miss_threshold_m']:g} m)")
    else:
        out.append("  " + sf["note"])
    return out


def _plans(pl: dict[str, Any], max_list: int) -> list[str]:
    out = ["", f"plans: {pl['requests']} requests ({pl['replans']} replans), {pl['adopted']} adopted, "
               f"{pl['refused']} refused, {pl['dropped']} dropped, {pl['failed']} failed"]
    for r in pl["list"][:max_list]:
        out.append(f"  #{r['id']:<3} t {_n(r['t_request_s'], '{:7.2f}')} s  {_s(r['reason']):<17} "
                   f"{_s(r['status']) or '-':<10} {_s(r['code']) or '-':<14} P(hit) {_p_hit(r['p_hit']):<9} "
                   f"cost {_n(r['cost_s'], '{:.2f}')} s  -> {r['outcome']}")
    if len(pl["list"]) > max_list:
        out.append(f"  ... {len(pl['list']) - max_list} more (see --json)")
    return out


def _tracking_and_bands(s: dict[str, Any]) -> list[str]:
    out = ["", "tracking error while flying a plan (RMS / 95th percentile / max)"]
    for name, unit in (("along_m", "m"), ("cross_m", "m"), ("heading_rad", "rad")):
        t = s["tracking"][name]
        out.append(f"  {name.split('_')[0]:<8} {_n(t['rms'], '{:.4f}')} / {_n(t['p95'], '{:.4f}')} / "
                   f"{_n(t['max'], '{:.4f}')} {unit}  ({t['samples']} cycles)")
    out += ["", "inside the predicted band (share of cycles; Gaussian: 68.3 % within 1 sd, 95.4 % within 2 sd)"]
    for axis, b in s["bands"].items():
        out.append(f"  {axis:<8} 1 sd {_pct(b['within_1sigma']):>8}   2 sd {_pct(b['within_2sigma']):>8}   "
                   f"({b['cycles']} cycles)")
    return out


def _modes_and_failsafes(s: dict[str, Any], max_list: int) -> list[str]:
    out = ["", "modes: " + ", ".join(f"{k} {v} cycles" for k, v in s["modes"]["cycles_by_mode"].items())]
    for c in s["modes"]["changes"][:max_list]:
        out.append(f"  t {_n(c['t_s'], '{:7.2f}')} s  {_s(c['old'])} -> {_s(c['new'])}"
                   f"{' (armed)' if c['armed'] else ''}: {c['reason']}")
    refusals = s["modes"].get("refusals", [])
    if refusals:
        out.append(f"refused requests: {s['modes'].get('refusals_total', len(refusals))}")
        for r in refusals[:max_list]:
            out.append(f"  t {_n(r['t_s'], '{:7.2f}')} s  {r['requested']} refused in {r['mode']}: {r['because']}")
    fse = s["failsafes"]
    out.append(f"failsafes: {fse['events_total']} events")
    for f in fse["events"][:max_list]:
        what = (("raised " + ",".join(f["raised"]) + " ") if f["raised"] else "") + \
               (("cleared " + ",".join(f["cleared"]) + " ") if f["cleared"] else "")
        out.append(f"  t {_n(f['t_s'], '{:7.2f}')} s  {what}-> action {_s(f['action'])}"
                   + (f" ({f['reasons']})" if f["reasons"] else ""))
    return out


def _loop(lp: dict[str, Any], max_list: int) -> list[str]:
    out = ["", "loop health"]
    out.append(f"  rate {_n(lp['achieved_rate_hz'], '{:.2f}')} Hz achieved "
               f"(nominal {_n(lp['nominal_rate_hz'], '{:.2f}')} Hz); "
               f"start lateness p50 {_n(lp['jitter_p50_ms'])} ms, p99 {_n(lp['jitter_p99_ms'])} ms, "
               f"max {_n(lp['jitter_max_ms'])} ms")
    out.append(f"  compute p99 {_n(lp['compute_p99_ms'])} ms, max {_n(lp['compute_max_ms'])} ms; "
               f"overruns {lp['overruns']} (budget {_n(lp['budget_ms'], '{:g}')} ms)")
    out.append(f"  cycle counter gaps {lp['counter_gaps']} ({lp['missing_cycles']} cycles missing), "
               f"time gaps {lp['time_gaps']}")
    for g in lp["gaps"][:max_list]:
        out.append(f"    after cycle {g['after_cycle']} (t {_n(g['t_s'], '{:.2f}')} s): {g['missing']} missing")
    if "scheduler" in lp:
        sc = lp["scheduler"]
        out.append(f"  scheduler: {_s(sc['misses'])} misses, {_s(sc['overruns'])} overruns, {_s(sc['skipped'])} skipped; "
                   + _texts_dropped(sc.get("status_texts_dropped")))
        n = sc.get("status_texts_dropped")
        if n:           # its own line: failsafe changes the operator was never told of
            out.append(f"  {n} failsafe {'text' if n == 1 else 'texts'} not said (the ground station missed "
                       f"{'it' if n == 1 else 'them'}; see /riskpilot/failsafe)")
    return out


def _texts_dropped(n: Any) -> str:
    """The loop's count of failsafe status texts dropped before a telemetry message carried them (None: the log's
    LoopHealth has no such count, as every log from before it was recorded)."""
    if n is None:
        return "failsafe texts dropped n/a (not counted by the software that wrote this log)"
    return f"{n} failsafe texts dropped"


def _thruster_status(th: dict[str, Any]) -> list[str]:
    """What the thruster reported (/riskpilot/thruster_status): reports, hottest motor, each fault with its times."""
    n = th.get("status_reports")
    if n is None:           # a summary of another version
        return []
    if n == 0:
        return ["  status: none recorded on /riskpilot/thruster_status"]
    faults = th.get("faults", [])
    out = [f"  status: {n} reports, max temperature {_n(th.get('max_temperature_c'), '{:.1f}')} degC, "
           f"max |rpm| {_n(th.get('max_abs_rpm'), '{:.0f}')}, "
           f"{th.get('faults_total', len(faults))} fault episodes"]
    for f in faults:
        until = "to the end" if f["end_t_s"] is None else f"until t {f['end_t_s']:.2f} s"
        out.append(f"    t {_n(f['t_s'], '{:7.2f}')} s  fault {f['fault']} (code {f['code']}) {until}")
    return out


def _thruster_links_recorder(s: dict[str, Any]) -> list[str]:
    th = s["thruster"]
    out = ["", f"thruster: mean |thrust| {_n(th['mean_abs_thrust_n'], '{:.2f}')} N, "
               f"max {_n(th['max_abs_thrust_n'], '{:.2f}')} N, "
               f"limited {th['limited_cycles']} cycles, not sent {th['unsent_cycles']} cycles"]
    out += _thruster_status(th)
    lk = s["links"]
    if not lk["topics"]:
        out.append("links: " + lk["note"])
    else:
        out.append(f"links: {lk['rejected_total']} packets rejected ({lk['security_rejects']} unsigned or badly signed), "
                   f"{lk['bus_errors']} bus errors")
        for topic, d in lk["topics"].items():
            rj = ", ".join(f"{k} {v}" for k, v in sorted(d["rejected"].items())) or "none rejected"
            out.append(f"  {topic}: rx {_s(d['rx'])}, tx {_s(d['tx'])}, {rj}, bus errors {_s(d['bus_errors'])}")
    est = s.get("estimator")
    if est is not None:
        if not est["sensors"]:
            out.append("estimator: " + est["note"])
        else:
            out.append(f"estimator: {est['rejected_total']} measurements rejected by the gate")
            for name, c in est["sensors"].items():
                if any(c.values()):
                    out.append(f"  {name}: {c['accepted']} taken, {c['rejected']} rejected, {c['forced']} forced in, "
                               f"{c['too_old']} too old")
    rec = s.get("recorder")
    if rec:
        out.append(f"recorder: {_s(rec.get('written_count'))} written, {_s(rec.get('dropped_full_count'))} dropped "
                   f"(queue full), {_s(rec.get('encode_error_count'))} encode errors")
    return out


def format_summary(s: dict[str, Any], max_list: int = 20) -> str:
    """The summary as text: a section per part of the mission; each event list shows at most `max_list` entries."""
    return "\n".join([
        *_mission(s),
        *_safety(s["safety"]),
        *_plans(s["plans"], max_list),
        *_tracking_and_bands(s),
        *_modes_and_failsafes(s, max_list),
        *_loop(s["loop"], max_list),
        *_thruster_links_recorder(s),
    ])
