"""Lockstep SIL: the unchanged Autopilot flies the simulator.  Two-islands in the paper's regular waves
reaches the goal without collision, with its tracking error inside the predicted band about as often as
predicted; the same seed gives the same run (hash); the loop records every cycle to MCAP."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from mcap.reader import make_reader
from scipy.stats import norm

from autopilot.records import TOPIC_CYCLE, TOPIC_MODE, TOPIC_PLAN
from autopilot.scenario import load_scenario
from hil_sim.lockstep import run_mission, waves_config
from hil_sim.sim_config import build_disturbance
from planner.search import Planner
from planner.trims import TrimLibrary


@pytest.fixture(scope="module")
def two_islands():
    sc = load_scenario("two-islands")
    trims = TrimLibrary(sc.vessel)
    return sc, trims, Planner(trims)


@pytest.fixture(scope="module")
def paper_mission(two_islands):
    sc, trims, planner = two_islands
    return run_mission(sc, waves_config("paper", 1), 1, trims=trims, planner=planner)


def _n_eff(z: np.ndarray) -> float:
    """Effective number of independent samples of an autocorrelated series (integrated autocorrelation
    time, summed until the autocorrelation first drops below 0.05)."""
    z = z - z.mean()
    var = float(z @ z) / z.size
    tau = 1.0
    for k in range(1, z.size // 2):
        rho = float(z[:-k] @ z[k:]) / (z.size * var)
        if rho < 0.05:
            break
        tau += 2.0 * rho
    return z.size / tau


def _drift_offset_m(sc, trims) -> float:
    """Steady cross-track offset the paper waves' mean drift (W4) pushes the vessel to on a northward leg:
    e_ss = -A^-1 [M^-1 F_drift; 0] with trim b's closed-loop error matrix (the planner does not model it)."""
    dist = build_disturbance(waves_config("paper", 1), sc.vessel)
    F = np.asarray(dist.mean_drift(0.0), dtype=float)
    rhs = np.r_[F / np.asarray(trims.model.m), 0.0, 0.0, 0.0]
    return float(-np.linalg.solve(trims["b"].A, rhs)[4])


def test_two_islands_in_paper_waves_reaches_the_goal_without_collision(paper_mission):
    r = paper_mission
    print(json.dumps(r.summary(), indent=1))
    assert r.reached_goal and not r.collided
    assert r.min_clearance_m > 0.0
    assert r.plans_adopted >= 1 and r.time_s < 60.0
    assert not (set(r.failsafes) - {"planner_timeout"})


def test_tracking_error_stays_in_the_predicted_band_about_as_often_as_predicted(two_islands, paper_mission):
    """Shares of AUTO cycles with the true error within the predicted mean +- k sd.

    Tolerance: the cycles are strongly autocorrelated (closed-loop time constants of seconds), so a
    mission of ~30 s holds only n_eff independent samples (estimated from the residual's integrated
    autocorrelation); a share then scatters with sd sqrt(p (1 - p) / n_eff), and we allow 2.5 of those.
    Along track the prediction is unbiased, so the shares must lie near 68 % / 95 %.  Across track the
    paper's waves push the hull with a mean drift of 0.28 N that the planner's white-noise model does
    not contain (the CDC paper reports the same left-to-right drift): the error then carries an offset
    of up to b = -A^-1 M^-1 F_drift, so the share must lie between the offset case
    P(|Z + b/sd| < k) and the nominal one.
    """
    sc, trims, _ = two_islands
    r = paper_mission
    b = _drift_offset_m(sc, trims)
    assert 0.03 < b < 0.12
    for axis in ("along", "cross"):
        e = r.err_along_m if axis == "along" else r.err_cross_m
        m = r.mean_along_m if axis == "along" else r.mean_cross_m
        sd = r.sd_along_m if axis == "along" else r.sd_cross_m
        ok = sd > 1e-9
        z = (e[ok] - m[ok]) / sd[ok]
        n_eff = _n_eff(z)
        for k, p in ((1, 0.6827), (2, 0.9545)):
            share = r.share_within(k, axis)
            tol = 2.5 * math.sqrt(p * (1 - p) / n_eff)
            print(f"{axis}: within {k} sigma {share:.1%} (nominal {p:.1%}, n_eff {n_eff:.1f}, tol {tol:.1%})")
            if axis == "along":
                assert abs(share - p) <= tol
            else:
                u = b / sd[ok]
                p_bias = float(np.mean(norm.cdf(k - u) - norm.cdf(-k - u)))
                assert p_bias - tol <= share <= p + tol


def test_same_seed_same_run_and_a_different_seed_differs(two_islands):
    sc, trims, planner = two_islands
    runs = [run_mission(sc, waves_config("paper", s), s, max_time_s=8.0, trims=trims, planner=planner)
            for s in (5, 5, 6)]
    assert runs[0].digest == runs[1].digest
    assert runs[0].cycles == runs[1].cycles == 160
    assert runs[2].digest != runs[0].digest


def test_every_cycle_plan_event_and_mode_change_is_recorded(tmp_path, two_islands):
    sc, trims, planner = two_islands
    r = run_mission(sc, waves_config("none", 2), 2, max_time_s=6.0, record_path=tmp_path / "sil.mcap", trims=trims,
                    planner=planner)
    counts: dict[str, int] = {}
    first_cycle = None
    with open(tmp_path / "sil.mcap", "rb") as f:
        for schema, channel, msg in make_reader(f).iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == TOPIC_CYCLE and first_cycle is None:
                first_cycle = json.loads(msg.data)
                assert b"x-unit" in schema.data
    assert counts[TOPIC_CYCLE] == r.cycles
    assert counts[TOPIC_MODE] >= 2 and counts[TOPIC_PLAN] >= 2
    assert first_cycle is not None and first_cycle["mode"] == "HOLD"
