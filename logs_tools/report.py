"""`riskpilot log report`: one self-contained HTML page (no external files; plots as base64 PNG) with the summary."""

from __future__ import annotations

import base64
import html
import tempfile
from pathlib import Path
from typing import Any

from logs_tools.logfile import LogError, LogFile
from logs_tools.plots import PLOTS, plot_all
from logs_tools.progress import Progress
from logs_tools.summary import summarise
from logs_tools.summary_text import format_summary

CSS = """body{font-family:system-ui,sans-serif;margin:2em auto;max-width:1000px;color:#222}
h1{font-size:1.4em}h2{font-size:1.1em;border-bottom:1px solid #ccc;margin-top:1.6em}
table{border-collapse:collapse;font-size:.9em}td,th{border:1px solid #ddd;padding:3px 8px;text-align:left}
th{background:#f3f3f3}.bad{color:#b00;font-weight:bold}.ok{color:#070}img{max-width:100%}
pre{background:#f7f7f7;padding:1em;font-size:.8em;overflow-x:auto}"""


def _e(v: Any) -> str:
    return html.escape("n/a" if v is None else str(v))


def _table(head: list[str], rows: list[list[Any]]) -> str:
    h = "".join(f"<th>{_e(c)}</th>" for c in head)
    body = "".join("<tr>" + "".join(f"<td>{_e(c)}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table><tr>{h}</tr>{body}</table>"


def _pct(v: Any) -> str:
    return "n/a" if v is None else f"{100 * v:.1f} %"


def _facts(s: dict[str, Any]) -> str:
    m, sf, lp, pl = s["mission"], s["safety"], s["loop"], s["plans"]
    goal = "not recorded" if m["goal_reached"] is None else ("reached" if m["goal_reached"] else "NOT reached")
    cls = "ok" if m["goal_reached"] else "bad"
    if sf.get("clearance_computed", sf["world_known"]):
        coll = f"{sf['collisions']} collisions, {sf['near_misses']} near misses, min clearance {sf['min_clearance_m']} m"
        ccls = "bad" if sf["collisions"] else "ok"
    else:
        coll, ccls = "world not recorded" if not sf["world_known"] else "no position recorded", ""
    rows = [
        ("duration", f"{m['duration_s']} s ({m['cycles']} cycles)", ""),
        ("distance travelled", f"{m['distance_m']} m", ""),
        ("goal", goal, cls),
        ("safety", coll, ccls),
        ("plans", f"{pl['requests']} requests, {pl['adopted']} adopted, {pl['refused']} refused, "
                  f"max adopted P(hit) {pl['max_adopted_p_hit']}", ""),
        ("loop", f"{lp['achieved_rate_hz']} Hz, lateness p99 {lp['jitter_p99_ms']} ms, {lp['overruns']} overruns, "
                 f"{lp['missing_cycles']} missing cycles", "bad" if lp["missing_cycles"] or lp["overruns"] else "ok"),
        ("links", _links_fact(s["links"]), "bad" if s["links"].get("security_rejects") else ""),
        ("estimator", _estimator_fact(s.get("estimator")), ""),
    ]
    return "<table>" + "".join(f"<tr><th>{_e(k)}</th><td class='{c}'>{_e(v)}</td></tr>" for k, v, c in rows) + "</table>"


def _links_fact(lk: dict[str, Any]) -> str:
    if not lk["topics"]:
        return str(lk["note"])
    worst = max(lk["topics"].items(), key=lambda kv: kv[1]["rejected_total"])
    return (f"{lk['rejected_total']} packets rejected ({lk['security_rejects']} unsigned or badly signed; most on "
            f"{worst[0]}: {worst[1]['rejected_total']}), {lk['bus_errors']} bus errors")


def _estimator_fact(est: dict[str, Any] | None) -> str:
    if est is None or not est["sensors"]:
        return "no estimator statistics recorded"
    per = ", ".join(f"{n} {c['rejected']}/{c['accepted'] + c['rejected']}" for n, c in est["sensors"].items()
                    if c["accepted"] or c["rejected"])
    return f"{est['rejected_total']} measurements rejected by the gate (rejected/received: {per})"


def render(s: dict[str, Any], images: dict[str, bytes]) -> str:
    plans = [[r["id"], r["t_request_s"], r["reason"], r["status"], r["code"], r["p_hit"], r["cost_s"], r["outcome"]]
             for r in s["plans"]["list"][:200]]
    bands = [[k, b["cycles"], _pct(b["within_1sigma"]), _pct(b["within_2sigma"])] for k, b in s["bands"].items()]
    track = [[k, t["samples"], t["rms"], t["p95"], t["max"]] for k, t in s["tracking"].items()]
    modes = [[c["t_s"], c["old"], c["new"], c["armed"], c["reason"]] for c in s["modes"]["changes"]]
    fs = [[f["t_s"], ",".join(f["raised"]), ",".join(f["cleared"]), f["action"], f["reasons"]]
          for f in s["failsafes"]["events"]]
    imgs = "".join(f"<h2>{_e(name)}</h2><img alt='{_e(name)}' src='data:image/png;base64,"
                   f"{base64.b64encode(data).decode('ascii')}'>" for name, data in images.items())
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>riskpilot log report: {_e(Path(s['file']).name)}</title>
<style>{CSS}</style></head><body>
<h1>riskpilot mission report: {_e(Path(s['file']).name)}</h1>
<p>{_e(s['file'])}, {_e(s['bytes'])} bytes, software {_e(s['software_version'] or 'unknown')}, world from
{_e(s['world_source'] or 'nowhere (not recorded)')}</p>
{_facts(s)}
<h2>plans and replans</h2>{_table(['#', 't (s)', 'reason', 'status', 'plan', 'P(hit)', 'cost (s)', 'outcome'], plans)}
<h2>tracking error while flying a plan</h2>{_table(['axis', 'cycles', 'RMS', '95th pct', 'max'], track)}
<h2>inside the predicted band (Gaussian: 68.3 % / 95.4 %)</h2>{_table(['axis', 'cycles', '1σ', '2σ'], bands)}
<h2>mode timeline</h2>{_table(['t (s)', 'from', 'to', 'armed', 'reason'], modes)}
<h2>failsafe timeline</h2>{_table(['t (s)', 'raised', 'cleared', 'action', 'reasons'], fs)}
{imgs}
<h2>full summary</h2><pre>{_e(format_summary(s, max_list=1000))}</pre>
</body></html>
"""


def write_report(log: LogFile, out: Path, world: Any = None, progress: bool = False, near_miss_m: float = 0.1,
                 scenario: str | None = None) -> Path:
    """The page for one log; `world` (that of `--scenario`, named `scenario`) only when the log records none."""
    prog = Progress(0, "summary", Progress.wanted(progress))
    s = summarise(log, near_miss_m=near_miss_m, world=world, progress=prog, scenario=scenario)
    with tempfile.TemporaryDirectory(prefix="riskpilot-report-") as tmp:
        paths = plot_all(log, Path(tmp), world=world, progress=progress)
        images = {name.removesuffix(".png").replace("_", " "): p.read_bytes() for (name, _), p in zip(PLOTS, paths)}
    try:
        out.write_text(render(s, images), encoding="utf-8")
    except OSError as exc:
        raise LogError(f"{out}: cannot write the report ({exc.strerror})") from None
    return out
