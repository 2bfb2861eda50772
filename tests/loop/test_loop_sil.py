"""Lockstep SIL: the unchanged Autopilot flies the simulator.  Two-islands in the paper's regular waves
reaches the goal without collision, with its tracking error inside the predicted band about as often as
predicted (the prediction contains the EKF's estimation error that the LQR feeds back, [noise] est_*); the
same seed gives the same run (hash); the loop records every cycle to MCAP."""

from __future__ import annotations

import hashlib
import json
import math

import numpy as np
import pytest
from mcap.reader import make_reader
from scipy.stats import norm

from autopilot.estimator import EstimatorConfig
from autopilot.recorder import STATUS_TOPIC
from autopilot.records import TOPIC_CYCLE, TOPIC_MODE, TOPIC_PLAN
from autopilot.scenario import load_scenario
from hil_sim.lockstep import SIL_ESTIMATION, estimation_error_stats, run_mission, sil_vessel, waves_config
from hil_sim.sim_config import build_disturbance
from planner.search import Planner
from planner.trims import TrimLibrary


@pytest.fixture(scope="module")
def two_islands():
    sc = load_scenario("two-islands")
    trims = TrimLibrary(sil_vessel(sc.vessel))     # what run_mission's loop predicts with by default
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


def _drift_offset(sc, trims, psi_ref: float = 0.0) -> np.ndarray:
    """Steady error offset [u, v, r, x_e, y_e, psi_e] the paper waves' mean drift (W4) pushes the vessel to on
    a straight leg of heading psi_ref: e_ss = -A^-1 [M^-1 F_drift(psi_ref); 0] with trim b's closed-loop error
    matrix (the planner does not model the drift)."""
    dist = build_disturbance(waves_config("paper", 1), sc.vessel)
    F = np.asarray(dist.mean_drift(psi_ref), dtype=float)
    rhs = np.r_[F / np.asarray(trims.model.m), 0.0, 0.0, 0.0]
    return np.asarray(-np.linalg.solve(trims["b"].A, rhs))


def _drift_offset_m(sc, trims) -> float:
    """The drift's steady cross-track offset on a northward leg."""
    return float(_drift_offset(sc, trims, 0.0)[4])


def test_two_islands_in_paper_waves_reaches_the_goal_without_collision(paper_mission):
    r = paper_mission
    print(json.dumps(r.summary(), indent=1))
    assert r.reached_goal and not r.collided
    assert r.min_clearance_m > 0.0
    assert r.plans_adopted >= 1 and r.time_s < 60.0
    assert not (set(r.failsafes) - {"planner_timeout"})


def test_two_islands_mission_time_has_no_near_goal_dithering(paper_mission):
    """Seed 1 once needed 75.5 s: replans from a few decimetres before the goal offered short trim plans that
    missed it; the final waypoint leg into the goal is now left to finish (ReplanManager.maybe_submit)."""
    r = paper_mission
    assert r.time_s < 60.0


BAND_SEEDS = range(1, 7)


@pytest.fixture(scope="module")
def band_missions(two_islands, paper_mission):
    sc, trims, planner = two_islands
    return [paper_mission] + [run_mission(sc, waves_config("paper", s), s, trims=trims, planner=planner)
                              for s in BAND_SEEDS if s != 1]


def _pooled(missions, axis):
    e = np.concatenate([getattr(r, f"err_{axis}_m") for r in missions])
    m = np.concatenate([getattr(r, f"mean_{axis}_m") for r in missions])
    sd = np.concatenate([getattr(r, f"sd_{axis}_m") for r in missions])
    ok = sd > 1e-9
    z = (e[ok] - m[ok]) / sd[ok]
    # effective sample size: missions are independent, cycles within one are not
    n_eff = sum(_n_eff((getattr(r, f"err_{axis}_m") - getattr(r, f"mean_{axis}_m"))[getattr(r, f"sd_{axis}_m") > 1e-9]
                       / getattr(r, f"sd_{axis}_m")[getattr(r, f"sd_{axis}_m") > 1e-9]) for r in missions)
    return z, sd[ok], n_eff


def _assert_band_shares(axis: str, z: np.ndarray, sd: np.ndarray, n_eff: float, b: float | np.ndarray) -> None:
    """The shares within 1 and 2 sd lie between the drift-offset case P(|Z + b/sd| < k) and the nominal share,
    each widened by 2.5 sd of a share over n_eff independent samples; printed."""
    for k, p in ((1, 0.6827), (2, 0.9545)):
        share = float(np.mean(np.abs(z) <= k))
        tol = 2.5 * math.sqrt(p * (1 - p) / n_eff)
        p_bias = float(np.mean(norm.cdf(k - b / sd) - norm.cdf(-k - b / sd)))
        print(f"{axis}: within {k} sigma {share:.1%} (nominal {p:.1%}, with drift {p_bias:.1%}, n_eff {n_eff:.0f}, "
              f"tol {tol:.1%}); z mean {z.mean():+.2f} sd {z.std():.2f}")
        assert p_bias - tol <= share <= p + tol


def test_cross_track_error_stays_in_the_predicted_band_about_as_often_as_predicted(two_islands, band_missions):
    """Shares of AUTO cycles whose true cross-track error lies within the predicted mean +- k sd, pooled
    over six seeds of the paper's waves.

    Tolerance: cycles are strongly autocorrelated (closed-loop time constants of seconds), so the pool
    holds only n_eff independent samples (integrated autocorrelation per mission, summed); a share then
    scatters with sd sqrt(p (1 - p) / n_eff) and we allow 2.5 of those.  The paper's waves also push the
    hull with a mean drift of 0.28 N (W4) that the planner's white-noise model does not contain (the CDC
    paper reports the same left-to-right drift): the error carries an offset of up to
    b = -A^-1 M^-1 F_drift (trim b's closed loop), so the share must lie between the offset case
    P(|Z + b/sd| < k) and the nominal one.  (Calm water, same seeds: 64 % / 91 %, z sd 1.15.)
    """
    sc, trims, _ = two_islands
    b = _drift_offset_m(sc, trims)
    assert 0.03 < b < 0.12
    z, sd, n_eff = _pooled(band_missions, "cross")
    _assert_band_shares("cross", z, sd, n_eff, b)
    assert 0.0 < z.mean() < 2.0 * b / float(np.median(sd))     # the drift pushes to leeward (+y), not beyond b


def test_along_track_error_stays_in_the_predicted_band_about_as_often_as_predicted(two_islands, band_missions):
    """Shares of AUTO cycles whose true along-track error lies within the predicted mean +- k sd, pooled over
    the same six seeds, with the same tolerance (n_eff) as across track.

    The loop's LQR acts on the EKF's estimate, so the estimation error (truth - estimate) enters the closed loop
    through the gain; the prediction contains it ([noise] est_* = SIL_ESTIMATION, planner.trims.feedback_noise):
    stationary along-track sd 2.8 -> 4.3 cm on trim b.  Without it the z-score had sd 1.9 (40 % / 69 %; an ideal
    actuator or 100 Hz control changed that by 1-3 points each, cycles where the 20 Hz crossing detection
    matters are 0.3 %: the estimator's error was the cause).  The predicted band is sampled every 0.25 s
    (autopilot.replan.plan_band): the planner's own one-per-dt_obs samples bend too little in the
    start-from-rest transient.  What is still not predicted: the waves' mean drift, which pushes along track
    wherever the reference heading has a component along the waves (up to +-2.8 cm, trim b's closed loop, in
    the 45-deg turns of a and c); as across track, the share must lie between that offset case
    P(|Z + b/sd| < k) and the nominal one.
    """
    sc, trims, _ = two_islands
    z, sd, n_eff = _pooled(band_missions, "along")
    psi = np.concatenate([r.ref_heading_rad[r.sd_along_m > 1e-9] for r in band_missions])
    grid = np.linspace(-math.pi, math.pi, 361)
    table = np.array([_drift_offset(sc, trims, float(p))[3] for p in grid])
    assert 0.015 < float(np.abs(table).max()) < 0.05
    b = np.interp((psi + math.pi) % (2.0 * math.pi) - math.pi, grid, table)
    _assert_band_shares("along", z, sd, n_eff, b)
    assert abs(z.mean()) < 0.5


def test_the_sil_estimation_error_is_what_its_planner_is_told(band_missions):
    """SIL_ESTIMATION, the estimation error the SIL's planner predicts with (measured over 40 missions), is what
    the EKF's error (truth - estimate, per AUTO cycle) measures in these six: sds within 25 %, correlations within
    0.15 (one mission's sds scatter by up to +-35 % with its maneuvers: along track 0.9-1.9 cm).  A change of the
    estimator or the sensors that moves it needs new values, not a wider band."""
    got = estimation_error_stats(np.concatenate([r.est_err for r in band_missions]))
    print("measured estimation error: " + ", ".join(f"{k} {v:.4g}" for k, v in got.items()))
    for key, want in SIL_ESTIMATION.items():
        if key.endswith("_corr"):
            assert abs(got[key] - want) <= 0.15, key
        else:
            assert got[key] == pytest.approx(want, rel=0.25), key
    # the GNSS fixes' 0.1 s latency, which the EKF treats as current, lags the estimate by u * 0.1 s
    assert 0.005 < got["along_mean_m"] < 0.025


def test_gnss_latency_compensation_removes_the_sil_estimates_along_track_lag(two_islands):
    """The SIL's fixes arrive 0.1 s late; fused at their measurement time ([estimator] gnss_latency_s = 0.1) the
    estimate no longer lags by u * 0.1 s along track (bench/bench_gnss_latency.py: +1.35 -> -0.09 cm, 40 missions)."""
    sc, trims, planner = two_islands
    lag = {}
    for latency in (0.0, 0.1):
        rs = [run_mission(sc, waves_config("paper", s), s, max_time_s=25.0, trims=trims, planner=planner,
                          estimator=EstimatorConfig(gnss_latency_s=latency)) for s in (2, 3)]
        lag[latency] = estimation_error_stats(np.concatenate([r.est_err for r in rs]))["along_mean_m"]
    assert 0.008 < lag[0.0] < 0.02 and abs(lag[0.1]) < 0.004, lag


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


def test_a_lockstep_log_is_the_same_bytes_run_to_run(tmp_path, two_islands):
    """The lockstep Recorder writes inline (no writer thread), so the recorder's own status messages fall at
    the same places each time: the whole file, not only the flight messages, repeats for the same seed."""
    sc, trims, planner = two_islands
    paths = [tmp_path / f"run{i}.mcap" for i in range(2)]
    for p in paths:
        run_mission(sc, waves_config("paper", 4), 4, max_time_s=12.0, record_path=p, trims=trims, planner=planner)
    first, second = (p.read_bytes() for p in paths)
    assert len(first) > 10_000 and hashlib.sha256(first).hexdigest() == hashlib.sha256(second).hexdigest()
    with open(paths[0], "rb") as f:
        status = [json.loads(m.data) for _, ch, m in make_reader(f).iter_messages() if ch.topic == STATUS_TOPIC]
    # one status per second of sim time, none of them with anything left queued (there is no queue to fill)
    assert len(status) >= 11 and all(s["queue_depth_count"] == 0 and s["dropped_full_count"] == 0 for s in status)


@pytest.mark.slow
def test_twenty_paper_wave_missions_mostly_reach_the_goal(two_islands):
    """Campaign: 20 seeds of the paper waves.  The adopted plans predict P(hit) of 0-6 % each (several per
    mission), so a collision or two in 20 is within expectation; more means the loop or the prediction broke."""
    sc, trims, planner = two_islands
    rs = [run_mission(sc, waves_config("paper", s), s, trims=trims, planner=planner) for s in range(1, 21)]
    ok = sum(r.reached_goal and not r.collided for r in rs)
    print(f"{ok}/20 reached the goal; collisions at seeds {[s for s, r in zip(range(1, 21), rs) if r.collided]}")
    assert ok >= 16
    assert all(r.reached_goal or r.collided for r in rs)      # never stuck


def test_each_reading_is_fused_at_the_time_it_arrived(two_islands, tmp_path):
    """The 50-Hz gyro delivers two or three readings per 20-Hz control cycle.  Fused all at the cycle's time
    (as if simultaneous), the gate refused 22 % of them in these waves, and the yaw-rate error was 0.69 deg/s.
    Each is now fused at its own time (the filter predicted up to it first): none refused, counted in the log's
    /riskpilot/estimator as `log summary` reads it, and the yaw-rate error is below 0.4 deg/s."""
    from logs_tools.logfile import LogFile
    from logs_tools.summary import summarise

    sc, trims, planner = two_islands
    r = run_mission(sc, waves_config("paper", 1), 1, trims=trims, planner=planner, max_time_s=15.0,
                    record_path=tmp_path / "m.mcap")
    with LogFile(tmp_path / "m.mcap") as log:
        est = summarise(log)["estimator"]["sensors"]
    gyro = est["yaw_rate"]
    assert gyro["accepted"] >= 0.95 * 50 * 15.0 and gyro["rejected"] == 0 and gyro["forced"] == 0, est
    assert est["heading"]["rejected"] == 0 and est["heading"]["accepted"] >= 0.95 * 10 * 15.0, est
    assert estimation_error_stats(r.est_err)["est_yaw_rate_sd_deg_s"] < 0.4


@pytest.mark.parametrize("seed", [1, 2])
def test_the_estimate_settles_at_start_up_without_refusing_fixes(two_islands, seed):
    """At rest before arming, the EKF on raw sensors settles with no GNSS fix refused (with a start-up speed
    spread of 1 m/s these seeds had ten refused in a row and the estimate 0.5 m off; docs/onboard.md)."""
    sc, trims, planner = two_islands
    got = {}
    run_mission(sc, waves_config("paper", seed), seed, trims=trims, planner=planner, max_time_s=4.0,
                injections=[(0.0, lambda m: got.setdefault("m", m))])
    e = got["m"].autopilot.estimator
    assert e.accepted["gnss"] >= 18 and e.rejected["gnss"] == 0 and e.forced["gnss"] == 0, (e.accepted, e.rejected)
    err = got["m"].autopilot.last.state
    assert math.hypot(err.x_m - got["m"].sim.x, err.y_m - got["m"].sim.y) < 0.05
