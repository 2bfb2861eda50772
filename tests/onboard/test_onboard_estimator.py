"""The EKF state estimator: converges on simulated data, wraps heading across +-pi, gates outliers, is consistent (NEES)."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import chi2

from autopilot.estimator import StateEstimator
from autopilot.estimator_models import VesselDynamics
from autopilot.messages import GnssFix, HeadingMeasurement, NavState, YawRateMeasurement
from hil_sim.plant import Plant
from planner.geometry import wrap_pi
from planner.model import VesselModel
from planner.vessel import VesselConfig

MS = 1_000_000
GNSS_SD, HEADING_SD, GYRO_SD = 0.02, math.radians(1.0), math.radians(0.2)


def truth_vector(plant: Plant) -> np.ndarray:
    s = plant.state
    return np.array([s.pos[0, 0], s.pos[0, 1], s.psi[0], *s.nu[0]])


def error(x_true: np.ndarray, nav: NavState) -> np.ndarray:
    e = x_true - np.array([nav.x_m, nav.y_m, nav.heading_rad, nav.u_mps, nav.v_mps, nav.r_radps])
    e[2] = wrap_pi(float(e[2]))
    return e


def fly(cfg: VesselConfig, est: StateEstimator, seed: int, duration_s: float, psi0: float = 0.0,
        r0: float = 0.0, fy_n: float = 0.15, sample_every: int = 20,
        gnss_latency_ms: int = 0) -> tuple[list[np.ndarray], list[NavState]]:
    """Fly the simulated plant with a steady turn-inducing force; feed the filter GNSS 5 Hz (delivered
    `gnss_latency_ms` after it was measured and stamped on receipt, as the simulator's sensors and the drivers do),
    heading 10 Hz, gyro 20 Hz and its commanded force at 20 Hz.  Returns sampled (truth, estimate) pairs."""
    pending: list[GnssFix] = []
    rng = np.random.default_rng(seed)
    plant = Plant(cfg.model, cfg.noise.W(), 1, rng)
    plant.reset(np.array([0.1, 0.0, r0]), np.zeros(2), np.array([psi0]))
    meas = np.random.default_rng(seed + 10_000)
    h_ns = 10 * MS
    force = np.array([[1.0, fy_n]])
    truths, navs = [], []
    steps = int(duration_s * 1e9 / h_ns)
    for k in range(1, steps + 1):
        plant.step(force, h_ns / 1e9)
        t = k * h_ns
        if k % 5:
            continue
        est.predict(t, force_body_n=force[0])
        x = truth_vector(plant)
        if k % 20 == 0:
            pending.append(GnssFix(t + gnss_latency_ms * MS, x[0] + GNSS_SD * meas.standard_normal(),
                                   x[1] + GNSS_SD * meas.standard_normal(), 0.0, 0.0, GNSS_SD))
        while pending and pending[0].t_ns <= t:
            est.update_gnss(pending.pop(0))
        if k % 10 == 0:
            est.update_heading(HeadingMeasurement(t, wrap_pi(x[2] + HEADING_SD * meas.standard_normal()), HEADING_SD))
        est.update_yaw_rate(YawRateMeasurement(t, x[5] + GYRO_SD * meas.standard_normal(), GYRO_SD))
        if k % sample_every == 0:
            truths.append(x)
            navs.append(est.state(t))
    return truths, navs


def start_state(cov_sd: tuple[float, ...], **kw: float) -> NavState:
    cov = np.diag(np.square(cov_sd))
    return NavState(t_ns=0, x_m=kw.get("x", 0.0), y_m=kw.get("y", 0.0), heading_rad=kw.get("psi", 0.0),
                    u_mps=kw.get("u", 0.1), v_mps=0.0, r_radps=kw.get("r", 0.0),
                    covariance=tuple(tuple(row) for row in cov))


def test_converges_from_a_wrong_start_on_simulated_data(cfg: VesselConfig) -> None:
    est = StateEstimator(cfg, initial=start_state((1.0, 1.0, 0.5, 0.2, 0.2, 0.2), x=0.6, y=-0.5, psi=0.4, u=0.0))
    truths, navs = fly(cfg, est, seed=1, duration_s=30.0)
    e = np.abs(np.array([error(x, n) for x, n in zip(truths, navs)]))
    final = e[-50:].max(axis=0)  # the last 10 s
    assert final[0] < 0.04 and final[1] < 0.04  # m, with 2 cm GNSS
    assert final[2] < math.radians(1.5)
    assert final[3] < 0.05 and final[4] < 0.05  # m/s: the model's own noise keeps sd(u) near 1.5 cm/s
    assert final[5] < math.radians(0.6)
    sd = np.array([np.sqrt(np.diag(np.array(n.covariance))) for n in navs[-50:]])
    assert np.all(e[-50:] / sd < 4.0)  # and the errors are what the covariance says
    assert sum(est.rejected.values()) <= 2  # gate 0.9999 over ~1200 good measurements


def test_heading_estimate_crosses_plus_minus_pi_without_a_jump(cfg: VesselConfig) -> None:
    # start at 170 deg turning clockwise at ~10 deg/s: the heading crosses +pi -> -pi within seconds
    est = StateEstimator(cfg, initial=start_state((0.05, 0.05, 0.05, 0.05, 0.05, 0.05),
                                                  psi=math.radians(170.0), r=0.17))
    truths, navs = fly(cfg, est, seed=2, duration_s=12.0, psi0=math.radians(170.0), r0=0.17, fy_n=-0.4,
                       sample_every=5)
    headings = np.array([n.heading_rad for n in navs])
    true_h = np.array([wrap_pi(x[2]) for x in truths])
    assert np.any(true_h > 3.0) and np.any(true_h < -3.0)  # it did cross
    assert np.all((headings >= -math.pi) & (headings < math.pi))
    errs = np.array([abs(error(x, n)[2]) for x, n in zip(truths, navs)])
    assert errs.max() < math.radians(3.0)
    assert est.rejected["heading"] == 0


def test_heading_residual_is_wrapped_at_the_update() -> None:
    from autopilot.config import load_vessel

    est = StateEstimator(load_vessel(None), initial=start_state((0.1, 0.1, 0.05, 0.1, 0.1, 0.1), psi=math.pi - 0.01))
    assert est.update_heading(HeadingMeasurement(0, -math.pi + 0.01, 0.02))
    nav = est.state()
    assert abs(wrap_pi(nav.heading_rad - math.pi)) < 0.015  # moved towards the measurement across the seam
    assert est.last_nis["heading"] < 1.0  # residual 0.02 rad, not 2 pi - 0.02


def test_outlier_is_rejected_counted_and_leaves_the_state_alone(cfg: VesselConfig) -> None:
    est = StateEstimator(cfg, initial=start_state((0.05, 0.05, 0.05, 0.05, 0.05, 0.05)))
    before = est.state()
    assert not est.update_gnss(GnssFix(0, 5.0, 0.0, 0.0, 0.0, 0.05))
    assert not est.update_heading(HeadingMeasurement(0, 1.5, 0.02))
    assert not est.update_yaw_rate(YawRateMeasurement(0, 2.0, 0.01))
    assert est.rejected == {"gnss": 1, "heading": 1, "yaw_rate": 1, "nav": 0}
    assert est.state() == before
    assert est.last_nis["gnss"] > est.gate[2]
    assert est.update_gnss(GnssFix(0, 0.03, 0.0, 0.0, 0.0, 0.05))  # a plausible one is accepted
    assert est.accepted["gnss"] == 1


def test_a_persistent_offset_is_accepted_after_the_rejection_limit(cfg: VesselConfig) -> None:
    est = StateEstimator(cfg, initial=start_state((0.05, 0.05, 0.05, 0.05, 0.05, 0.05)), max_consecutive_rejections=3)
    results = [est.update_gnss(GnssFix(0, 5.0, 0.0, 0.0, 0.0, 0.05)) for _ in range(4)]
    assert results == [False, False, False, True]
    assert est.forced["gnss"] == 1 and est.rejected["gnss"] == 3
    assert est.state().x_m > 4.9  # the covariance was inflated first: it jumps to the sensor


@pytest.mark.parametrize("runs, duration_s", [(8, 10.0), pytest.param(40, 40.0, marks=pytest.mark.slow)])
def test_nees_is_consistent_with_chi_square(cfg: VesselConfig, runs: int, duration_s: float) -> None:
    dim = 6
    nees: list[list[float]] = []
    for seed in range(runs):
        est = StateEstimator(cfg, initial=start_state((GNSS_SD, GNSS_SD, HEADING_SD, 0.01, 0.01, GYRO_SD), u=0.1))
        truths, navs = fly(cfg, est, seed=100 + seed, duration_s=duration_s, sample_every=10)
        row = []
        for x, n in zip(truths, navs):
            e = error(x, n)
            row.append(float(e @ np.linalg.solve(np.array(n.covariance), e)))
        nees.append(row)
    avg = np.mean(np.array(nees), axis=0)  # average NEES over the runs, per time
    lo, hi = chi2.ppf([0.005, 0.995], runs * dim) / runs
    inside = float(np.mean((avg >= lo) & (avg <= hi)))
    anees = float(np.mean(avg))
    print(f"NEES over {runs} runs of {duration_s:g} s: ANEES {anees:.2f} (dim 6), "
          f"{inside:.0%} of times within the 99% band [{lo:.2f}, {hi:.2f}]")
    assert 0.8 * dim <= anees <= 1.25 * dim
    assert inside >= 0.85


def test_late_gnss_fixes_are_fused_at_their_measurement_time(cfg: VesselConfig) -> None:
    """Fixes arriving 0.1 s after they were measured: fused as if current (gnss_latency_ns = 0) the estimate lags by
    about u * 0.1 s along track; compensated (gnss_latency_ns = 0.1 s) the lag is gone and the errors are no larger."""
    along: dict[int, float] = {}
    rms: dict[int, float] = {}
    for latency_ns in (0, 100 * MS):
        errs = []
        for seed in range(4):
            est = StateEstimator(cfg, initial=start_state((GNSS_SD, GNSS_SD, HEADING_SD, 0.01, 0.01, GYRO_SD), u=0.1),
                                 gnss_latency_ns=latency_ns)
            truths, navs = fly(cfg, est, seed=200 + seed, duration_s=20.0, fy_n=0.0, sample_every=5,
                               gnss_latency_ms=100)
            for x, n in list(zip(truths, navs))[40:]:        # after 5 s
                e = error(x, n)
                c, s = math.cos(x[2]), math.sin(x[2])
                errs.append((c * e[0] + s * e[1], x[3]))
        a = np.array(errs)
        along[latency_ns] = float(a[:, 0].mean() / a[:, 1].mean())  # lag in seconds of the true surge speed
        rms[latency_ns] = float(np.sqrt(np.mean(a[:, 0] ** 2)))
    assert 0.07 < along[0] < 0.13        # uncompensated: lags by ~ u * latency
    assert abs(along[100 * MS]) < 0.02   # compensated
    assert rms[100 * MS] < rms[0]


def test_gnss_update_without_latency_is_the_plain_update_and_a_late_fix_is_compared_with_the_past(
        cfg: VesselConfig) -> None:
    a = StateEstimator(cfg, initial=start_state((0.1,) * 6, u=0.15), gnss_latency_ns=0)
    b = StateEstimator(cfg, initial=start_state((0.1,) * 6, u=0.15), gnss_latency_ns=100 * MS)
    for est in (a, b):
        est.predict(200 * MS, (1.0, 0.0))
    x0, P0 = a.x.copy(), a.P.copy()
    for est in (a, b):
        assert est.update_gnss(GnssFix(200 * MS, 0.05, 0.0, 0.0, 0.0, 0.02))
    H = np.eye(6)[0:2]
    K = P0 @ H.T @ np.linalg.inv(H @ P0 @ H.T + np.eye(2) * 0.02 ** 2)
    np.testing.assert_allclose(a.x, x0 + K @ (np.array([0.05, 0.0]) - H @ x0), atol=1e-12)  # z_pred = p(now)
    # 0.1 s old: the fix is where the vessel was, ~ u * 0.1 s = 1.5 cm behind it now, so the estimate moves further
    # ahead, and the velocity moves with it (the H velocity columns)
    assert b.x[0] > a.x[0] + 0.005
    assert b.x[3] != a.x[3]
    with pytest.raises(ValueError, match="gnss_latency_ns"):
        StateEstimator(cfg, gnss_latency_ns=-1)


def test_state_lookahead_equals_predict_and_does_not_change_the_filter(cfg: VesselConfig) -> None:
    est = StateEstimator(cfg, initial=start_state((0.1,) * 6, u=0.15, r=0.1))
    est.predict(0, force_body_n=(1.0, 0.2))
    ahead = est.state(130 * MS)
    assert est.t_ns == 0 and est.state().t_ns == 0
    est.predict(130 * MS)  # held force
    assert est.state() == ahead


def test_process_jacobian_matches_finite_differences_and_the_planner_model(cfg: VesselConfig) -> None:
    dyn = VesselDynamics(cfg)
    model = VesselModel(cfg.model)
    X = np.array([1.0, -2.0, 0.7, 0.15, -0.02, 0.12])
    tau = np.array([1.2, -0.3])
    np.testing.assert_allclose(dyn.accel(X[3:], tau), model.accel(X[3:], tau), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(dyn.jacobian(X)[3:, 3:], model.jac_nu(X[3:]), rtol=1e-12, atol=1e-15)
    h = 0.02
    Phi, Q = dyn.discrete(X, h)
    num = np.zeros((6, 6))
    for j in range(6):
        d = np.zeros(6)
        d[j] = 1e-6
        num[:, j] = (dyn.step_mean(X + d, tau, h) - dyn.step_mean(X - d, tau, h)) / 2e-6
    np.testing.assert_allclose(Phi, num, atol=1e-4)  # the second-order expansion of the midpoint step
    np.testing.assert_allclose(np.diag(Q)[3:], np.diag(cfg.noise.W()) * h, rtol=0.05)  # N(0, W h) per step
    assert np.all(np.linalg.eigvalsh(Q) > -1e-15)


def test_nav_update_with_and_without_covariance_and_reset(cfg: VesselConfig) -> None:
    est = StateEstimator(cfg)
    assert not est.initialized
    first = NavState(1_000, 2.0, 3.0, 4.0, 0.1, 0.0, 0.0, None)
    assert est.update_nav(first)  # an uninitialised filter starts there
    nav = est.state()
    assert (nav.t_ns, nav.x_m, nav.y_m) == (1_000, 2.0, 3.0)
    assert nav.heading_rad == pytest.approx(wrap_pi(4.0))
    cov = tuple(tuple(0.01 if i == j else 0.0 for j in range(6)) for i in range(6))
    assert est.update_nav(NavState(2_000, 2.05, 3.0, 4.0, 0.1, 0.0, 0.0, cov))
    assert 2.0 < est.state().x_m < 2.05
    bad = tuple(tuple(math.nan for _ in range(6)) for _ in range(6))  # MAVLink "unknown": defaults
    assert est.update_nav(NavState(3_000, 2.05, 3.0, 4.0, 0.1, 0.0, 0.0, bad))
    est.reset(NavState(5_000, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0, cov))
    assert est.state().x_m == -1.0 and np.allclose(est.P, np.eye(6) * 0.01)
    assert est.last_input_ns == 3_000


def test_non_finite_measurements_are_rejected(cfg: VesselConfig) -> None:
    est = StateEstimator(cfg, initial=start_state((0.1,) * 6))
    assert not est.update_gnss(GnssFix(0, math.nan, 0.0, 0.0, 0.0))
    assert not est.update_yaw_rate(YawRateMeasurement(0, math.inf))
    assert est.rejected["gnss"] == 1 and est.rejected["yaw_rate"] == 1
    assert np.all(np.isfinite(est.x))


def test_measurements_too_old_are_dropped(cfg: VesselConfig) -> None:
    est = StateEstimator(cfg, initial=start_state((0.1,) * 6), max_lag_ns=100 * MS)
    est.predict(1_000 * MS, (0.0, 0.0))
    assert not est.update_gnss(GnssFix(800 * MS, 0.0, 0.0, 0.0, 0.0))
    assert est.too_old["gnss"] == 1
    assert est.update_gnss(GnssFix(950 * MS, 0.0, 0.0, 0.0, 0.0))


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.sampled_from(["p", "g", "h", "r", "n"]), st.floats(-3, 3), st.integers(1, 300)),
                min_size=1, max_size=30))
def test_covariance_stays_symmetric_positive_definite(ops: list[tuple[str, float, int]]) -> None:
    from autopilot.config import load_vessel

    est = StateEstimator(load_vessel(None), initial=start_state((0.1,) * 6))
    t = 0
    for kind, value, dt_ms in ops:
        t += dt_ms * MS
        if kind == "p":
            est.predict(t, (value, value / 3))
        elif kind == "g":
            est.update_gnss(GnssFix(t, value, -value, 0.0, 0.0, 0.05))
        elif kind == "h":
            est.update_heading(HeadingMeasurement(t, value, 0.02))
        elif kind == "r":
            est.update_yaw_rate(YawRateMeasurement(t, value / 10, 0.01))
        else:
            est.update_nav(NavState(t, value, value, value, 0.1, 0.0, 0.0))
        P = np.array(est.state().covariance)
        assert np.array_equal(P, P.T)
        assert np.linalg.eigvalsh(P).min() > 0.0
        assert -math.pi <= est.state().heading_rad < math.pi


def test_predict_and_update_cost(cfg: VesselConfig) -> None:
    est = StateEstimator(cfg, initial=start_state((0.05,) * 6, u=0.15))
    n = 400
    t = 0
    t0 = time.perf_counter()
    for _ in range(n):
        t += 50 * MS
        est.predict(t, (1.0, 0.0))
    predict_us = (time.perf_counter() - t0) / n * 1e6
    t0 = time.perf_counter()
    for _ in range(n):
        est.update_gnss(GnssFix(t, est.x[0], est.x[1], 0.0, 0.0, 0.05))
    update_us = (time.perf_counter() - t0) / n * 1e6
    print(f"estimator: predict {predict_us:.0f} us, GNSS update {update_us:.0f} us")
    assert predict_us < 2000 and update_us < 2000  # loose: the budget is a 20 ms period at 50 Hz


def test_estimator_section_defaults_match_the_constructor_and_errors_name_the_key(cfg: VesselConfig) -> None:
    from autopilot.estimator_models import ESTIMATOR_FIELDS, EstimatorConfig, estimator_config_from_dict
    from planner.errors import ConfigError

    assert estimator_config_from_dict(None) == EstimatorConfig()
    assert [f.key for f in ESTIMATOR_FIELDS] == list(EstimatorConfig.__dataclass_fields__)
    a, b = StateEstimator(cfg), StateEstimator.from_config(cfg)
    assert (a.gnss_sd_m, a.gate, a.max_step_ns, a.max_lag_ns, a.gnss_latency_ns) == \
        (b.gnss_sd_m, b.gate, b.max_step_ns, b.max_lag_ns, b.gnss_latency_ns) == \
        (a.gnss_sd_m, a.gate, a.max_step_ns, a.max_lag_ns, 0)
    np.testing.assert_allclose(a.nav_R, b.nav_R)
    tuned = StateEstimator.from_config(cfg, estimator_config_from_dict({"q_scale": 4.0, "gnss_sd_m": 0.5}, "b.toml"))
    np.testing.assert_allclose(tuned.dynamics.Qc[3:, 3:], 4.0 * cfg.noise.W())
    assert tuned.gnss_sd_m == 0.5
    with pytest.raises(ConfigError, match="b.toml: 'estimator.gate_probability' = 0.5 is out of range"):
        estimator_config_from_dict({"gate_probability": 0.5}, "b.toml")


def test_names_moved_to_estimator_models_stay_importable_from_estimator() -> None:
    import autopilot.estimator as est
    import autopilot.estimator_models as models

    for name in ("FloatArray", "VesselDynamics", "wrap_pi", "ESTIMATOR_FIELDS", "EstimatorConfig",
                 "estimator_config_from_dict"):
        assert name in est.__all__ and getattr(est, name) is getattr(models, name)


def _outage(cfg: VesselConfig, gap_s: float, offset_m: float, **kw: int) -> tuple[StateEstimator, list[bool]]:
    """A vessel at rest fixed at 5 Hz for 2 s, then no fix for `gap_s` (heading and gyro go on), then fixes
    `offset_m` east of where they were (the drift of a current the model does not know)."""
    est = StateEstimator(cfg, initial=start_state((0.05, 0.05, 0.05, 0.01, 0.01, 0.01), u=0.0), **kw)
    t = 0
    for _ in range(10):
        t += 200 * MS
        assert est.update_gnss(GnssFix(t, 0.0, 0.0, 0.0, 0.0, GNSS_SD))
    end = t + round(gap_s * 1e9)
    while t < end:
        t += 100 * MS
        est.update_heading(HeadingMeasurement(t, 0.0, HEADING_SD))
        est.update_yaw_rate(YawRateMeasurement(t, 0.0, GYRO_SD))
    taken = []
    for _ in range(12):
        taken.append(est.update_gnss(GnssFix(t, 0.0, offset_m, 0.0, 0.0, GNSS_SD)))
        t += 200 * MS
    return est, taken


def test_a_fix_after_a_position_outage_is_taken_at_once_not_gated_for_ten(cfg: VesselConfig) -> None:
    """After 3 s without a fix the dead-reckoned estimate had drifted 0.5 m from the truth: the gate refused the
    first 10 fixes (2 s at 5 Hz, the position_lost failsafe held on 2 s longer) and then jumped.  A position after
    position_reset_ns (2 s) without one is now forced in at once; within it the gate stands."""
    est, taken = _outage(cfg, 3.0, 0.5)
    assert taken == [True] * 12 and est.forced["gnss"] == 1 and est.rejected["gnss"] == 0
    assert abs(est.state().y_m - 0.5) < 0.03
    old, taken = _outage(cfg, 3.0, 0.5, position_reset_ns=0)       # 0: never, the gate as before
    assert taken == [False] * 10 + [True, True] and old.rejected["gnss"] == 10 and old.forced["gnss"] == 1
    # 1 s: a 0.5 m jump is an outlier while the last accepted fix is at most 2 s old (the fixes at 1.0 .. 2.0 s
    # after it), and a gate that refused fixes for 2 s is an outage too: the one at 2.2 s is forced in
    short, taken = _outage(cfg, 1.0, 0.5)
    assert taken[:7] == [False] * 6 + [True] and short.rejected["gnss"] == 6 and short.forced["gnss"] == 1
