"""How fast any plan can close on a point: an admissible time bound that ignores obstacles. Pure.

The visibility-graph heuristic divides a path length by U_max, the fastest trim's speed over ground
with its sideslip (0.1566 m/s for the built-in vessel against U = 0.15 m/s).  But a turning trim
only moves that fast in a direction that its turn carries away at once: no plan closes on a fixed
point faster than the fastest forward trim for long.  This module proves that with a potential.

Lemma.  Let the trims have reference body velocities (u_j, v_j, r_j), fix a unit direction at angle
phi and write delta = psi - phi.  Inside trim j the reference's progress along phi grows at

    p_j(delta) = u_j cos(delta) - v_j sin(delta)           (the world velocity R(psi) [u_j, v_j])

and delta at r_j.  If a periodic function F of delta satisfies

    p_j(delta) + F'(delta) r_j <= U        for every trim j and every delta,         (*)

then W = progress + F(delta) grows at most at U whatever the trims and their durations, so over any
plan of duration T (the reference pose is continuous across maneuvers, so F(delta) is too)

    progress(T) <= U T + F(delta_0) - F(delta_T) <= U T + (max F - min F).

A plan ending in a goal region of radius r_g at distance d makes progress >= d - r_g towards its
centre, hence T >= (d - r_g - (max F - min F)) / U: admissible for every plan of the framework.

Construction (progress_bound): F' piecewise constant on N cells of delta.  Inside a cell p_j exceeds
its value at the cell centre by at most |(u_j, v_j)| times half the cell, so (*) holds on the whole
cell if it holds at the centre with that margin (a trim with r_j = 0 needs U >= |(u_j, v_j)|).  The
smallest U for which a band of F' exists everywhere with zero mean (F periodic) is found by
bisection, and F' is the middle value clipped to the band.  A remaining mean rho (rounding) lets F
drift by rho per turn of the heading: folded into U (|rho| r_max / 2 pi) and the slack (|rho|), so
the bound stays exact.  For the built-in vessel U = 0.15003 m/s (the forward speed, and the cells'
margin) and the slack is 0.020 m; the best switching of its trims found by dynamic programming
beats 0.15 m/s by 0.016 m (tests/planning/test_planning_progress.py).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

__all__ = ["ProgressBound", "progress_bound"]

_CELLS = 1 << 14


@dataclass(frozen=True)
class ProgressBound:
    """speed_mps: U of the lemma; slack_m: max F - min F (plus the goal test's 1e-9 m)."""

    speed_mps: float
    slack_m: float

    def time_s(self, distance_m: float) -> float:
        """Lower bound on the time any plan needs to make `distance_m` of progress in one direction."""
        return max(distance_m - self.slack_m, 0.0) / self.speed_mps


def progress_bound(nus: Iterable[tuple[float, float, float]], cells: int = _CELLS) -> ProgressBound:
    """The bound of the lemma for trims with reference body velocities `nus` (u, v, r); cached (~20 ms)."""
    key = tuple(sorted((float(u), float(v), float(r)) for u, v, r in nus))
    if not key:
        raise ValueError("progress_bound needs at least one trim")
    return _progress_bound(key, cells)


@functools.lru_cache(maxsize=64)
def _progress_bound(key: tuple[tuple[float, float, float], ...], cells: int) -> ProgressBound:
    nu = np.array(key, dtype=float)
    width = 2.0 * math.pi / cells
    delta = -math.pi + (np.arange(cells) + 0.5) * width
    speed = np.hypot(nu[:, 0], nu[:, 1])
    # the largest progress rate of each trim over each cell (centre value plus the Lipschitz margin)
    p_hat = nu[:, 0:1] * np.cos(delta) - nu[:, 1:2] * np.sin(delta) + (speed * 0.5 * width)[:, None]
    r = nu[:, 2]
    pos, neg, zero = r > 0.0, r < 0.0, r == 0.0
    r_max = float(np.max(np.abs(r)))

    def band(U: float) -> tuple[np.ndarray, np.ndarray]:
        hi = np.min((U - p_hat[pos]) / r[pos, None], axis=0) if pos.any() else np.full(cells, np.inf)
        lo = np.max((U - p_hat[neg]) / r[neg, None], axis=0) if neg.any() else np.full(cells, -np.inf)
        return lo, hi

    def feasible(U: float) -> bool:
        if zero.any() and float(speed[zero].max()) > U:   # p_j <= |(u_j, v_j)|, attained: exact
            return False
        lo, hi = band(U)
        return bool(np.all(lo <= hi)) and float(np.sum(lo)) <= 0.0 <= float(np.sum(hi))

    u_hi = float(speed.max()) * (1.0 + 0.5 * width) + 1e-12   # F' = 0 is in the band at this speed
    u_lo = 0.0
    for _ in range(60):
        mid = 0.5 * (u_lo + u_hi)
        if feasible(mid):
            u_hi = mid
        else:
            u_lo = mid
    U = u_hi
    lo, hi = band(U)
    # F' = clip(c, lo, hi) with zero mean: the sum is continuous and non-decreasing in c
    finite = np.concatenate([lo[np.isfinite(lo)], hi[np.isfinite(hi)], [0.0]])
    c_lo, c_hi = float(finite.min()) - 1.0, float(finite.max()) + 1.0
    for _ in range(120):
        c = 0.5 * (c_lo + c_hi)
        if float(np.sum(np.clip(c, lo, hi))) > 0.0:
            c_hi = c
        else:
            c_lo = c
    dF = np.clip(0.5 * (c_lo + c_hi), lo, hi) * width
    F = np.concatenate([[0.0], np.cumsum(dF)])
    rho = abs(float(F[-1]))
    slack = float(F.max() - F.min()) + rho + 1e-9
    return ProgressBound(U + rho * r_max / (2.0 * math.pi), slack)
