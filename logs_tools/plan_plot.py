"""The paper's Fig. 6 view of a plan: obstacles, waypoints, search tree (grey), plan (black), mean +/- 1 sd."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from planner.search import PlanResult
from planner.trims import TrimLibrary
from planner.waypoints import waypoint_library
from planner.world import World


def envelope_lines(samples: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Predicted mean path and the +/- 1 sd cross-track lines from planner Samples."""
    mean, plus, minus = [], [], []
    for s in samples:
        x, y, psi = s.ref
        c, si = np.cos(psi), np.sin(psi)
        ex, ey = s.ebar[3], s.ebar[4]
        p = np.array([x + c * ex - si * ey, y + si * ex + c * ey])
        lat = np.array([-si, c])
        sd = float(np.sqrt(max(s.Sigma[4, 4], 0.0)))
        mean.append(p)
        plus.append(p + sd * lat)
        minus.append(p - sd * lat)
    return np.array(mean), np.array(plus), np.array(minus)


def plot_plan(path: str | Path, world: World, result: PlanResult, trims: TrimLibrary, title: str = "") -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    fig, ax = plt.subplots(figsize=(8, 6), dpi=110)
    # plot east on the horizontal axis, north up (x north, y east)
    if world.bounds is not None:
        b = np.vstack([world.bounds, world.bounds[:1]])
        ax.plot(b[:, 1], b[:, 0], color="0.4", lw=1)
    for poly in world.obstacles:
        ax.fill(poly[:, 1], poly[:, 0], color="#8c6d46", alpha=0.85, lw=0)
    for mo in world.moving:
        v = mo.vertices_m
        ax.fill(v[:, 1], v[:, 0], color="#c94c4c", alpha=0.5, lw=0)
    for ext in result.tree:
        for m in ext:
            ref = m.reference(np.linspace(0.0, m.duration_s, 12))
            ax.plot(ref[:, 1], ref[:, 0], color="0.75", lw=0.5, zorder=1)
    wps = waypoint_library(world, trims.cfg.planner.waypoint_buffer_m)
    ax.scatter(wps[:-1, 1], wps[:-1, 0], s=60, facecolors="none", edgecolors="#d05fb0", lw=1.2, zorder=3,
               label="waypoints")
    g = world.goal
    ax.add_patch(Circle((g.y_m, g.x_m), g.radius_m, color="#3aa655", alpha=0.6, zorder=2, label="goal"))
    if result.plan is not None:
        ref = result.plan.reference(0.1)
        ax.plot(ref[:, 2], ref[:, 1], color="k", lw=1.6, zorder=4, label=f"plan {result.plan.paper_code()}")
        if result.risk is not None and result.risk.samples:
            mean, plus, minus = envelope_lines(result.risk.samples)
            ax.plot(mean[:, 1], mean[:, 0], "--", color="#2f5fb3", lw=1.0, zorder=5, label="predicted mean")
            ax.plot(plus[:, 1], plus[:, 0], ":", color="#2f5fb3", lw=1.0, zorder=5, label="mean ± 1σ")
            ax.plot(minus[:, 1], minus[:, 0], ":", color="#2f5fb3", lw=1.0, zorder=5)
    s = world.start
    ax.plot([s.y_m], [s.x_m], "o", color="k")
    ax.set_aspect("equal")
    ax.set_xlabel("east y (m)")
    ax.set_ylabel("north x (m)")
    subtitle = ""
    if result.plan is not None:
        subtitle = f"T = {result.duration_s:.2f} s, P(hit) = {100 * result.p_hit:.1f} %, {result.iterations} iterations"
    else:
        subtitle = f"no plan: {result.status.value} after {result.iterations} iterations (the tree searched, in grey)"
    ax.set_title(f"{title}\n{subtitle}", fontsize=10)
    ax.legend(loc="best", fontsize=7)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
