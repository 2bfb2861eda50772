"""Prediction against Monte Carlo: the analytic mean/covariance of the error at every sample vs MC."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from hil_sim.montecarlo import McResult, fly_plan
from planner.maneuvers import TIME, Maneuver
from planner.risk import Sample, initial_state, propagate_maneuver, terminate
from planner.trims import TrimLibrary
from planner.world import World

FloatArray = NDArray[np.float64]
COMPONENTS = ("u_e", "v_e", "r_e", "x_e", "y_e", "psi_e")


def predicted_samples(trims: TrimLibrary, world: World, maneuvers: list[Maneuver], sample_dt: float,
                      nu0: FloatArray | None = None) -> list[Sample]:
    """Analytic statistics (no obstacle conditioning) on the MC's sample grid; end samples projected."""
    state = initial_state(nu0)
    out: list[Sample] = []
    for m in maneuvers:
        samples: list[Sample] = []
        state = propagate_maneuver(trims, world, state, m, sample_dt, samples=samples, with_risk=False)
        body = samples[1:]
        last = body[-1]
        if m.termination != TIME:
            e, S = terminate(trims, m, last.ebar, last.Sigma)
            body[-1] = Sample(last.t_s, last.ref, e, S)
        out.extend(body)
    return out


@dataclass(frozen=True)
class Validation:
    """Worst disagreement over all samples and components (z: mean error in MC sigmas)."""

    worst_mean_z: float
    worst_mean_at: tuple[float, str]
    worst_sd_rel: float
    worst_sd_at: tuple[float, str]
    n_samples: int
    mc: McResult


def validate(trims: TrimLibrary, world: World, maneuvers: list[Maneuver], runs: int, seed: int,
             sample_dt: float = 0.5, min_sd: float | None = None) -> Validation:
    """Compare analytic mean/sd with MC at every sample (components with predicted sd ~ 0 skipped).

    `min_sd` (per component, default 1 mm / 1 mm/s / 1 mrad scale) skips samples where both the
    predicted and MC sd are below it: relative errors of numerically zero quantities mean nothing.
    """
    pred = predicted_samples(trims, world, maneuvers, sample_dt)
    mc = fly_plan(trims, world, maneuvers, runs, seed, sample_dt=sample_dt, stop_on_collision=False)
    assert mc.samples is not None
    floor = np.array([1e-3, 1e-3, 1e-3, 1e-3, 1e-3, 1e-3]) if min_sd is None else np.full(6, min_sd)
    worst_z, worst_z_at = 0.0, (0.0, "")
    worst_s, worst_s_at = 0.0, (0.0, "")
    for k, s in enumerate(pred):
        x = mc.samples[:, k, :]
        ok = ~np.isnan(x[:, 0])
        if ok.sum() < runs:
            # some runs terminated this maneuver before this sample (early crossing or heading):
            # the rest are a biased subset, so the sample is not comparable with the marginal
            continue
        x = x[ok]
        mean_mc = x.mean(axis=0)
        sd_mc = x.std(axis=0, ddof=1)
        sd_pred = np.sqrt(np.maximum(np.diag(s.Sigma), 0.0))
        for c in range(6):
            if sd_pred[c] < floor[c] and sd_mc[c] < floor[c]:
                continue
            z = abs(s.ebar[c] - mean_mc[c]) / max(sd_mc[c], 1e-12)
            rel = abs(sd_pred[c] - sd_mc[c]) / max(sd_mc[c], 1e-12)
            if z > worst_z:
                worst_z, worst_z_at = z, (s.t_s, COMPONENTS[c])
            if rel > worst_s:
                worst_s, worst_s_at = rel, (s.t_s, COMPONENTS[c])
    return Validation(worst_z, worst_z_at, worst_s, worst_s_at, len(pred), mc)
