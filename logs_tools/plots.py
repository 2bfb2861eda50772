"""`riskpilot log plot`: PNGs of one log — the paper's Fig. 6 map view, tracking error against the predicted
band, thruster command, loop timing.  Long logs are decimated to at most `MAX_POINTS` cycles per plot
(every k-th cycle, k fixed from the message count up front), so memory stays bounded.
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from autopilot.output_dir import prepare_output_dir
from logs_tools.logfile import LogError, LogFile
from logs_tools.progress import Progress
from logs_tools.typed import RecordFields
from logs_tools.world_meta import plan_goal

MAX_POINTS = 20000
AXES = (("along", "x_m", "m"), ("cross", "y_m", "m"), ("heading", "psi_rad", "rad"))
COLS = ("t", "x", "y", "rx", "ry", "thrust", "azimuth", "limited", "late_ms", "comp_ms", "fx", "fy", "ax", "ay",
        "e_x_m", "e_y_m", "e_psi_rad", "m_x_m", "m_y_m", "m_psi_rad", "s_x_m", "s_y_m", "s_psi_rad")


@dataclass
class LogSeries:
    """Decimated cycle columns (seconds from the first message) and the adopted plans."""

    cols: dict[str, np.ndarray] = field(default_factory=dict)
    plans: list[dict[str, Any]] = field(default_factory=list)
    stride: int = 1
    world: Any = None
    budget_ms: float | None = None


def _nan(v: Any) -> float:
    return math.nan if v is None else float(v)


def load_series(log: LogFile, world: Any = None, progress: bool = False,
                fields: RecordFields | None = None) -> LogSeries:
    """The decimated cycles, the adopted plans and the world the log records (else `world`).  A cycle's time and
    state and a plan event's kind and request id are needed (one sentence when missing); any other field missing is
    drawn as a gap (NaN) and counted in `fields`."""
    f = fields if fields is not None else RecordFields(log.path)
    C, P = "/riskpilot/cycle", "/riskpilot/plan"
    n = log.message_count(["/riskpilot/cycle"])
    stride = max(1, math.ceil(n / MAX_POINTS))
    tr = log.time_range_ns()
    t0 = tr[0] if tr else 0
    rows: list[tuple[float, ...]] = []
    results: dict[int, dict[str, Any]] = {}
    adopted: list[dict[str, Any]] = []
    prog = Progress(log.message_count(["/riskpilot/cycle", "/riskpilot/plan"]), "reading", Progress.wanted(progress))
    k = 0
    for i, (topic, _t, d) in enumerate(log.messages([C, P])):
        if i & 1023 == 0:
            prog.update(i)
        if topic == P:
            kind, rid = f.need(P, d, "event", _t), int(f.need(P, d, "request_id", _t))
            if kind == "result" and f.get(P, d, "reference"):
                results[rid] = d
            elif kind == "adopted" and rid in results:
                adopted.append(results.pop(rid))
            continue
        k += 1
        if (k - 1) % stride:
            continue
        t_ns, st = f.need(C, d, "t_ns", _t), f.need(C, d, "state", _t)
        ref, e, m, s = (f.get(C, d, key) or {} for key in ("reference", "error", "predicted_mean", "predicted_sd"))
        rows.append(((t_ns - t0) * 1e-9, _nan(st.get("x_m")), _nan(st.get("y_m")), _nan(ref.get("x_m")),
                     _nan(ref.get("y_m")), _nan(f.get(C, d, "cmd_thrust_n")), _nan(f.get(C, d, "cmd_azimuth_rad")),
                     float(bool(f.get(C, d, "cmd_limited"))), _nan(f.get(C, d, "lateness_ns")) * 1e-6,
                     _nan(f.get(C, d, "compute_ns")) * 1e-6, _nan(f.get(C, d, "force_x_n")),
                     _nan(f.get(C, d, "force_y_n")), _nan(f.get(C, d, "achieved_x_n")), _nan(f.get(C, d, "achieved_y_n")),
                     *(_nan(e.get(a)) for _, a, _ in AXES), *(_nan(m.get(a)) for _, a, _ in AXES),
                     *(_nan(s.get(a)) for _, a, _ in AXES)))
    prog.done()
    if not rows:
        raise LogError(f"{log.path}: has no control cycles on /riskpilot/cycle, nothing to plot")
    arr = np.array(rows, dtype=float)
    lc = log.loop_config()
    recorded, _ = log.world()
    world = recorded if recorded is not None else world     # the log's own world wins; `world` only without one
    return LogSeries({c: arr[:, j] for j, c in enumerate(COLS)}, adopted, stride, world,
                     lc.control_budget_ns * 1e-6 if lc else None)


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _envelope(plan: dict[str, Any]) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    env, ref = plan.get("envelope") or [], plan.get("reference") or []
    if len(env) < 2 or len(ref) < 2:
        return None
    rt = np.array([_nan(r.get("t_s")) for r in ref])
    rh = np.unwrap(np.array([_nan(r.get("heading_rad")) for r in ref]))
    t = np.array([_nan(p.get("t_s")) for p in env])
    mean = np.array([[_nan(p.get("x_m")), _nan(p.get("y_m"))] for p in env])
    sd = np.array([_nan(p.get("sd_cross_m")) for p in env])
    h = np.interp(t, rt, rh)
    lat = np.column_stack([-np.sin(h), np.cos(h)])      # starboard unit vector (x north, y east)
    return mean, mean + sd[:, None] * lat, mean - sd[:, None] * lat


def _goals(ser: LogSeries) -> list[tuple[float, float, float]]:
    """The recorded world's goal, then each other goal of the adopted plans (goal_x_m, goal_y_m, goal_radius_m;
    absent in logs from before they were recorded), each once, in order."""
    out: list[tuple[float, float, float]] = []
    if ser.world is not None:
        g = ser.world.goal
        out.append((g.x_m, g.y_m, g.radius_m))
    for p in ser.plans:
        g3 = plan_goal(p)
        if g3 is not None and g3 not in out:
            out.append(g3)
    return out


def plot_map(ser: LogSeries, path: Path, title: str) -> None:
    """Fig. 6 view: obstacles, goal, each adopted plan with its predicted mean +/- 1 sd, the actual track."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 6), dpi=110)
    w = ser.world
    if w is not None:
        if w.bounds is not None:
            b = np.vstack([w.bounds, w.bounds[:1]])
            ax.plot(b[:, 1], b[:, 0], color="0.4", lw=1)
        for poly in w.obstacles:
            ax.fill(poly[:, 1], poly[:, 0], color="#8c6d46", alpha=0.85, lw=0)
    for k, (gx, gy, gr) in enumerate(_goals(ser)):
        # the goal circle of the recorded world, and any other goal an adopted plan was planned to (changed in flight)
        ax.add_patch(plt.Circle((gy, gx), gr, color="#3aa655", alpha=0.6, zorder=2, label="goal" if k == 0 else None))
    for k, p in enumerate(ser.plans):
        ref = np.array([[_nan(r.get("x_m")), _nan(r.get("y_m"))] for r in p["reference"]], dtype=float)
        ax.plot(ref[:, 1], ref[:, 0], color="k", lw=1.6 if k == 0 else 0.9, zorder=4,
                label=f"plan {p.get('code', 'n/a')} (#{p['request_id']}, P(hit) {100 * _nan(p.get('p_hit')):.2g} %)"
                if k < 4 else None)
        env = _envelope(p)
        if env is not None:
            mean, plus, minus = env
            first = k == 0
            ax.plot(mean[:, 1], mean[:, 0], "--", color="#2f5fb3", lw=1.0, zorder=5,
                    label="predicted mean" if first else None)
            ax.plot(plus[:, 1], plus[:, 0], ":", color="#2f5fb3", lw=1.0, zorder=5, label="mean ± 1σ" if first else None)
            ax.plot(minus[:, 1], minus[:, 0], ":", color="#2f5fb3", lw=1.0, zorder=5)
    c = ser.cols
    ax.plot(c["y"], c["x"], color="#d03030", lw=1.2, zorder=6, label="actual track")
    ok = np.isfinite(c["x"])
    if ok.any():
        i = int(np.argmax(ok))
        ax.plot([c["y"][i]], [c["x"][i]], "o", color="k", zorder=7)
    ax.set_aspect("equal")
    ax.set_xlabel("east y (m)")
    ax.set_ylabel("north x (m)")
    ax.set_title(title + ("" if w is not None else "\n(no world recorded: obstacles not shown)"), fontsize=10)
    ax.legend(loc="best", fontsize=7)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def plot_tracking(ser: LogSeries, path: Path) -> None:
    """Along, cross and heading error against the predicted mean and its 1 and 2 sd bands."""
    plt = _plt()
    c = ser.cols
    fig, axs = plt.subplots(3, 1, figsize=(9, 7), dpi=110, sharex=True)
    for ax, (name, key, unit) in zip(axs, AXES):
        m, s = c["m_" + key], c["s_" + key]
        ax.fill_between(c["t"], m - 2 * s, m + 2 * s, color="#2f5fb3", alpha=0.15, lw=0, label="predicted ± 2σ")
        ax.fill_between(c["t"], m - s, m + s, color="#2f5fb3", alpha=0.3, lw=0, label="predicted ± 1σ")
        ax.plot(c["t"], m, "--", color="#2f5fb3", lw=0.8, label="predicted mean")
        ax.plot(c["t"], c["e_" + key], color="k", lw=0.8, label="actual error")
        ax.set_ylabel(f"{name} ({unit})")
        ax.grid(alpha=0.3)
    axs[0].legend(loc="upper right", fontsize=7, ncol=4)
    axs[0].set_title("tracking error against the predicted band", fontsize=10)
    axs[-1].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def plot_thruster(ser: LogSeries, path: Path) -> None:
    plt = _plt()
    c = ser.cols
    fig, (a1, a2, a3) = plt.subplots(3, 1, figsize=(9, 7), dpi=110, sharex=True)
    a1.plot(c["t"], c["thrust"], color="k", lw=0.9, label="commanded thrust")
    lim = c["limited"] > 0
    if lim.any():
        a1.plot(c["t"][lim], c["thrust"][lim], ".", color="#d03030", ms=3, label="limited")
    a1.set_ylabel("thrust (N)")
    a1.legend(loc="upper right", fontsize=7)
    a2.plot(c["t"], np.degrees(c["azimuth"]), color="k", lw=0.9)
    a2.set_ylabel("azimuth (deg)")
    a3.plot(c["t"], c["fx"], color="#2f5fb3", lw=0.8, label="LQR surge request")
    a3.plot(c["t"], c["ax"], "--", color="#2f5fb3", lw=0.8, label="achieved surge")
    a3.plot(c["t"], c["fy"], color="#3aa655", lw=0.8, label="LQR sway request")
    a3.plot(c["t"], c["ay"], "--", color="#3aa655", lw=0.8, label="achieved sway")
    a3.set_ylabel("force (N)")
    a3.legend(loc="upper right", fontsize=7, ncol=2)
    a3.set_xlabel("time (s)")
    for a in (a1, a2, a3):
        a.grid(alpha=0.3)
    a1.set_title("thruster command", fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def plot_timing(ser: LogSeries, path: Path) -> None:
    plt = _plt()
    c = ser.cols
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4), dpi=110, gridspec_kw={"width_ratios": [3, 1]})
    a1.plot(c["t"], c["late_ms"], color="k", lw=0.7, label="start lateness")
    a1.plot(c["t"], c["comp_ms"], color="#2f5fb3", lw=0.7, label="compute time")
    if ser.budget_ms:
        a1.axhline(ser.budget_ms, color="#d03030", lw=1, ls="--", label=f"budget {ser.budget_ms:g} ms")
    a1.set_xlabel("time (s)")
    a1.set_ylabel("ms")
    a1.legend(loc="upper right", fontsize=7)
    a1.grid(alpha=0.3)
    late = c["late_ms"][np.isfinite(c["late_ms"])]
    a2.hist(late, bins=50, color="0.4")
    a2.set_yscale("log")
    a2.set_xlabel("start lateness (ms)")
    a2.set_ylabel("cycles")
    a1.set_title("loop timing" + (f" (every {ser.stride}th cycle)" if ser.stride > 1 else ""), fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


PLOTS = (("map.png", "map"), ("tracking_error.png", "tracking"), ("thruster.png", "thruster"),
         ("loop_timing.png", "timing"))


def plot_all(log: LogFile, out: Path, world: Any = None, progress: bool = False,
             fields: RecordFields | None = None) -> list[Path]:
    """Write the four PNGs into `out` (created if needed); returns their paths.  Fields missing from the records
    are counted in `fields` (see load_series)."""
    created = prepare_output_dir(out, str(out), "the plots are written into it", LogError)
    try:
        ser = load_series(log, world, progress, fields)
    except BaseException:
        if created:      # nothing to plot (e.g. no control cycles): leave no empty directory behind
            with contextlib.suppress(OSError):
                out.rmdir()
        raise
    paths = [out / name for name, _ in PLOTS]
    try:
        plot_map(ser, paths[0], f"{log.path.name}: plan and track")
        plot_tracking(ser, paths[1])
        plot_thruster(ser, paths[2])
        plot_timing(ser, paths[3])
    except OSError as exc:
        raise LogError(f"{out}: cannot write the plots ({exc.strerror})") from None
    return paths
