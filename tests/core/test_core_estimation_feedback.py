"""The estimation-error feedback term of the trims' noise (planner.trims.feedback_noise, [noise] est_*).

Onboard the LQR acts on the estimated error; with the estimate's error covariance P the planner adds
B K P + P K' B' to G W G' and then predicts the true error.  Checked here against a Monte Carlo of the
linear closed loop with a Kalman-Bucy filter in it, and shown to be exactly zero by default (so the
risk-core benchmark, whose Monte Carlo has perfect state knowledge, is unchanged).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.linalg as sla

from autopilot.config import load_vessel
from planner.trims import G_NOISE, TrimLibrary, error_jacobian, feedback_noise
from planner.vessel import NoiseParams

EST = {"est_surge_sd_mps": 0.017, "est_sway_sd_mps": 0.013, "est_yaw_rate_sd_deg_s": 0.69, "est_along_sd_m": 0.0135,
       "est_cross_sd_m": 0.0113, "est_heading_sd_deg": 0.23, "est_surge_along_corr": 0.64, "est_sway_cross_corr": 0.49}


def test_by_default_there_is_no_estimation_term_and_the_noise_is_G_W_G():
    cfg = load_vessel()
    assert not np.any(cfg.noise.estimation_covariance())
    trims = TrimLibrary(cfg)
    for t in trims.trims.values():
        assert np.array_equal(t.GWG, G_NOISE @ cfg.noise.W() @ G_NOISE.T)


def test_estimation_covariance_has_the_configured_sds_and_correlations_and_is_positive():
    n = NoiseParams(4e-4, 4e-4, 4e-3, **EST)
    P = n.estimation_covariance()
    sd = np.sqrt(np.diag(P))
    assert sd == pytest.approx([0.017, 0.013, np.radians(0.69), 0.0135, 0.0113, np.radians(0.23)])
    assert P[0, 3] / (sd[0] * sd[3]) == pytest.approx(0.64) and P[1, 4] / (sd[1] * sd[4]) == pytest.approx(0.49)
    assert np.allclose(P, P.T) and np.linalg.eigvalsh(P).min() >= -1e-18
    full = NoiseParams(4e-4, 4e-4, 4e-3, est_surge_sd_mps=0.1, est_along_sd_m=0.1, est_surge_along_corr=-1.0)
    assert np.linalg.eigvalsh(full.estimation_covariance()).min() >= -1e-15


def test_the_term_widens_the_along_track_prediction_of_trim_b():
    cfg = load_vessel()
    est = dataclasses.replace(cfg, noise=dataclasses.replace(cfg.noise, **EST))
    t0, t1 = TrimLibrary(cfg)["b"], TrimLibrary(est)["b"]
    S0 = sla.solve_continuous_lyapunov(t0.A, -t0.GWG)
    S1 = sla.solve_continuous_lyapunov(t1.A, -t1.GWG)
    # along track: 2.8 cm with perfect knowledge, 4.3 cm with the SIL's estimation error
    assert np.sqrt(S0[3, 3]) == pytest.approx(0.0279, abs=5e-4)
    assert np.sqrt(S1[3, 3]) == pytest.approx(0.0427, abs=1e-3)
    assert np.sqrt(S1[4, 4]) / np.sqrt(S0[4, 4]) < 1.1        # cross track: little changes


def test_the_term_predicts_the_true_error_of_a_kalman_filter_in_the_loop():
    """Linear closed loop of trim b: e_dot = F e + B u + G w, a steady Kalman-Bucy filter on noisy along/cross
    position and heading (GNSS- and compass-like), u = -K e_hat.  The stationary covariance of the TRUE error
    solves A S + S A' + G W G' + feedback_noise(b, K, P) = 0 with the filter's P; the perfect-knowledge
    prediction is 30 % too narrow along track."""
    cfg = load_vessel()
    trims = TrimLibrary(cfg)
    t = trims["b"]
    b, K, GWG = trims.model.b, t.K, t.GWG
    B = np.vstack([b, np.zeros((3, 2))])
    F = error_jacobian(trims.model, t.nu_r, t.r_r, t.e_off, np.zeros((2, 6)))
    assert np.allclose(F - B @ K, t.A)
    H = np.zeros((3, 6))
    H[0, 3] = H[1, 4] = H[2, 5] = 1.0
    R = np.diag([8e-5, 8e-5, 3e-5])                       # 2 cm at 5 Hz; 1 deg at 10 Hz (spectral densities)
    P = sla.solve_continuous_are(F.T, H.T, GWG + 1e-14 * np.eye(6), R)
    L = P @ H.T @ np.linalg.inv(R)
    predicted = sla.solve_continuous_lyapunov(t.A, -(GWG + feedback_noise(b, K, P)))
    perfect = sla.solve_continuous_lyapunov(t.A, -GWG)

    rng = np.random.default_rng(7)
    runs, dt, burn_s, keep_s = 800, 0.01, 30.0, 50.0
    sq_w = np.sqrt(np.diag(cfg.noise.W()) * dt)
    sq_v = np.sqrt(np.diag(R) / dt)
    e = np.zeros((runs, 6))
    e_hat = np.zeros((runs, 6))
    acc = np.zeros((6, 6))
    n_acc = 0
    Ad, Bd, Ld = np.eye(6) + dt * F, dt * B, dt * L
    for k in range(int((burn_s + keep_s) / dt)):
        u = -e_hat @ K.T
        y = e @ H.T + sq_v * rng.standard_normal((runs, 3))        # measurement (averaged over dt)
        e_hat = e_hat @ Ad.T + u @ Bd.T + (y - e_hat @ H.T) @ Ld.T
        e = e @ Ad.T + u @ Bd.T
        e[:, 0:3] += sq_w * rng.standard_normal((runs, 3))
        if k * dt >= burn_s and k % 50 == 0:
            acc += e.T @ e
            n_acc += runs
    S = acc / n_acc
    sd, sd_pred, sd_perfect = np.sqrt(np.diag(S)), np.sqrt(np.diag(predicted)), np.sqrt(np.diag(perfect))
    assert sd[3] == pytest.approx(sd_pred[3], rel=0.04)          # along track
    assert sd[4] == pytest.approx(sd_pred[4], rel=0.04)          # cross track
    assert sd[0] == pytest.approx(sd_pred[0], rel=0.04)          # surge speed
    assert sd_perfect[3] < 0.85 * sd[3]
