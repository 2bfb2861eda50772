"""The predicted tracking-error band of a plan: the planner's samples grouped per maneuver, interpolated
at a maneuver-local time, and the k-sigma test against it.  Pure: no I/O, no clock.

The samples are the replanner's (autopilot.replan.plan_band) or the planner's own (planner.risk).
Which maneuver is current, and that there is no band while holding or slowed, is
autopilot.executor.PlanExecutor's (band, off_band).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from planner.plan import Plan
from planner.risk import Sample

FloatArray = NDArray[np.float64]

BAND_FLOOR = np.array([0.01, 0.01, 0.01, 0.02, 0.02, 0.02])   # m/s, m/s, rad/s, m, m, rad: sd floor for off_band


@dataclass(frozen=True)
class Band:
    """Predicted mean and standard deviation of e at the current point of the plan."""

    mean: FloatArray
    sd: FloatArray


_Band = tuple[FloatArray, FloatArray, FloatArray]   # one maneuver's sample times, means (k, 6), variances (k, 6)


def _group_samples(plan: Plan, samples: tuple[Sample, ...], dt_obs: float) -> list[_Band]:
    """Per maneuver: local sample times, means (k, 6), variances (k, 6), as planner.risk emits them
    (one sample at the start, one per dt_obs interval at its obstacle test, the last one at the end)."""
    out: list[_Band] = []
    i = 0
    for m in plan.maneuvers:
        n_full = int(math.floor(m.duration_s / dt_obs + 1e-9))
        n = 1 + n_full + (1 if m.duration_s - n_full * dt_obs > 1e-9 else 0)
        group = samples[i:i + n]
        i += n
        if not group:
            out.append((np.zeros(0), np.zeros((0, 6)), np.zeros((0, 6))))
            continue
        t0 = group[0].t_s
        out.append((np.array([s.t_s - t0 for s in group]), np.array([s.ebar for s in group]),
                    np.array([np.maximum(np.diag(s.Sigma), 0.0) for s in group])))
    return out


def band_at(band: _Band, tau: float) -> Band | None:
    """Predicted mean and sd of e at local time `tau` of one maneuver (clamped to its samples' span),
    interpolated linearly (mean, variance) between its samples.  None without samples."""
    ts, mean, var = band
    if ts.size == 0:
        return None
    tau = min(max(tau, 0.0), float(ts[-1]))
    k = int(np.searchsorted(ts, tau, side="right"))
    if k <= 0:
        return Band(mean[0].copy(), np.sqrt(var[0]))
    if k >= ts.size:
        return Band(mean[-1].copy(), np.sqrt(var[-1]))
    w = (tau - ts[k - 1]) / max(ts[k] - ts[k - 1], 1e-12)
    return Band((1 - w) * mean[k - 1] + w * mean[k], np.sqrt((1 - w) * var[k - 1] + w * var[k]))


def outside_band(b: Band, e: FloatArray, k: float, axes: tuple[int, ...]) -> bool:
    """An error coordinate in `axes` lies outside the predicted mean +- k sd (sd floored by BAND_FLOOR)."""
    sd = np.maximum(b.sd, BAND_FLOOR)
    return any(abs(float(e[i]) - float(b.mean[i])) > k * float(sd[i]) for i in axes)
