"""`riskpilot log calibrate`: how reliable were the predictions, over one log or many.

1. Error statistics: every cycle flown on a plan gives, per error axis, z = (e - predicted mean) /
   predicted sd.  Were the predicted distribution right, z would be standard normal: the
   observed coverage of the central 50/68/90/95 % intervals, the quantiles of z against the
   normal ones, and the PIT histogram (Phi(z) in ten bins: flat when calibrated; U-shaped when the
   predicted sd is too small, peaked when too large) say how far off it is.
2. Collision risk: each run's predicted P(hit) (of the first adopted plan, i.e. the plan the
   mission started on) against whether it collided (hull clearance < 0; needs the world), binned
   into a reliability table with Wilson 95 % intervals, the Brier score, and expected against
   observed collisions (with the Poisson-binomial standard deviation).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from logs_tools.logfile import LogError, LogFile
from logs_tools.progress import Progress
from logs_tools.stats import ZStats, wilson
from logs_tools.summary import summarise_with
from logs_tools.summary_cycles import ERR_KEYS

P_HIT_BINS = (0.0, 0.001, 0.01, 0.05, 0.1, 0.2, 0.5, 1.0)


def _run_p_hit(plans: list[dict[str, Any]]) -> float | None:
    for r in plans:
        if r["outcome"] == "adopted" and r["p_hit"] is not None:
            return float(r["p_hit"])
    return None


def reliability(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Binned predicted P(hit) against observed collisions over runs with both known."""
    usable = [r for r in runs if r["p_hit"] is not None and r["collided"] is not None]
    rows = []
    for lo, hi in zip(P_HIT_BINS[:-1], P_HIT_BINS[1:]):
        sel = [r for r in usable if (lo <= r["p_hit"] < hi) or (hi == 1.0 and r["p_hit"] == 1.0)]
        if not sel:
            continue
        k = sum(1 for r in sel if r["collided"])
        ci = wilson(k, len(sel))
        rows.append({"p_hit_lo": lo, "p_hit_hi": hi, "runs": len(sel),
                     "mean_predicted": sum(r["p_hit"] for r in sel) / len(sel),
                     "collisions": k, "observed": k / len(sel), "ci95": [ci[0], ci[1]]})
    expected = sum(r["p_hit"] for r in usable)
    var = sum(r["p_hit"] * (1 - r["p_hit"]) for r in usable)
    observed = sum(1 for r in usable if r["collided"])
    brier = sum((r["p_hit"] - (1.0 if r["collided"] else 0.0)) ** 2 for r in usable) / len(usable) if usable else None
    return {"runs": len(usable), "excluded": len(runs) - len(usable), "bins": rows,
            "expected_collisions": expected, "observed_collisions": observed,
            "z": (observed - expected) / math.sqrt(var) if var > 0 else None, "brier": brier}


def calibrate(files: list[Path], world: Any = None, progress: bool = False, scenario: str | None = None) -> dict[str, Any]:
    """Calibration over `files`; `world` (that of `--scenario`, named `scenario`) for the logs that record none."""
    axes = {k: ZStats() for k in ERR_KEYS}
    runs = []
    prog = Progress(len(files), "calibrate", Progress.wanted(progress) and len(files) > 1)
    for i, f in enumerate(files):
        prog.update(i, f.name)
        with LogFile(f) as log:
            s, acc = summarise_with(log, world=world, scenario=scenario)
        for k, z in zip(ERR_KEYS, acc.cycles.z):
            axes[k].merge(z)
        safety = s["safety"]
        runs.append({"file": str(f), "p_hit": _run_p_hit(s["plans"]["list"]),
                     "collided": (safety["collisions"] > 0) if safety["clearance_computed"] else None,
                     "min_clearance_m": safety.get("min_clearance_m"), "cycles_on_plan": acc.cycles.z[3].n,
                     "world_source": s["world_source"], "missing_note": s["missing_note"]})
    prog.done()
    if not any(z.n for z in axes.values()):
        raise LogError("no cycle in the given logs has a predicted band (predicted_sd): nothing to calibrate")
    used = sum(1 for r in runs if (r["world_source"] or "").startswith("--scenario"))
    given = "--scenario" + (f" {scenario}" if scenario else "")
    note = None if scenario is None else \
        f"{given} used for {used} of {len(runs)} logs (the others record their world, which is used)"
    return {"files": len(files), "world_note": note, "axes": {k: z.calibration() for k, z in axes.items()},
            "risk": reliability(runs), "runs": runs}


def _f(v: Any, fmt: str = "{:.3f}") -> str:
    return "n/a" if v is None else fmt.format(v)


def format_calibration(r: dict[str, Any]) -> str:
    out = [f"calibration over {r['files']} log(s)"]
    out += [f"  note: {r['world_note']}"] if r.get("world_note") else []
    out += [f"  note: {run['file']}: {run['missing_note']}" for run in r["runs"] if run.get("missing_note")]
    out += ["",
           "coverage of the predicted central intervals (observed share of cycles; calibrated = nominal)"]
    levels = [c["nominal"] for c in next(iter(r["axes"].values()))["coverage"]]
    out.append("  axis      samples  " + "  ".join(f"{int(100 * c):>5d} %" for c in levels) + "   z mean   z sd")
    for k, a in r["axes"].items():
        cov = "  ".join(f"{_f(c['observed'] and 100 * c['observed'], '{:5.1f}')} %" if c["observed"] is not None
                        else "  n/a  " for c in a["coverage"])
        out.append(f"  {k:<9} {a['samples']:>7}  {cov}   {_f(a['z_mean'], '{:6.2f}')}  {_f(a['z_sd'], '{:5.2f}')}")
    out += ["", "quantiles of z = (error - predicted mean) / predicted sd: predicted (normal) vs observed"]
    ps = [q["p"] for q in next(iter(r["axes"].values()))["quantiles"]]
    out.append("  axis      " + " ".join(f"{p:>7.3f}" for p in ps))
    out.append("  normal    " + " ".join(f"{q['predicted_z']:>7.2f}" for q in next(iter(r["axes"].values()))["quantiles"]))
    for k, a in r["axes"].items():
        out.append(f"  {k:<9} " + " ".join(_f(q["observed_z"], "{:>7.2f}").rjust(7) for q in a["quantiles"]))
    out += ["", "PIT histogram (Phi(z) in 10 bins; flat when calibrated)"]
    for k, a in r["axes"].items():
        n = max(sum(a["pit_histogram"]), 1)
        out.append(f"  {k:<9} " + " ".join(f"{100 * v / n:4.0f}" for v in a["pit_histogram"]) + "  (% per bin)")
    rk = r["risk"]
    out += ["", f"predicted P(hit) vs observed collisions: {rk['runs']} runs"
                + (f" ({rk['excluded']} without a plan or a world, excluded)" if rk["excluded"] else "")]
    if rk["bins"]:
        out.append("  P(hit) bin       runs  mean predicted  collisions  observed  95 % interval")
        for b in rk["bins"]:
            out.append(f"  [{b['p_hit_lo']:.3f}, {b['p_hit_hi']:.3f})  {b['runs']:>5}  {b['mean_predicted']:>14.4f}  "
                       f"{b['collisions']:>10}  {b['observed']:>8.3f}  [{b['ci95'][0]:.3f}, {b['ci95'][1]:.3f}]")
        out.append(f"  expected collisions {rk['expected_collisions']:.2f}, observed {rk['observed_collisions']}"
                   f" (z {_f(rk['z'], '{:.2f}')}), Brier score {_f(rk['brier'], '{:.4f}')}")
    return "\n".join(out)
