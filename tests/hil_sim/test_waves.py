"""Waves: spectra reproduce Hs/Tp, regular waves are exact, forces match their integrals and scale as documented."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.config import load_vessel
from hil_sim.waves import (
    G_MPS2,
    BoxHull,
    CalmWater,
    Current,
    ForceParams,
    WaveDisturbance,
    deep_water_wavelength_m,
    elevation_m,
    energy_period_ratio,
    estimate_sea,
    force_coefficients,
    irregular_sea,
    jonswap_spectrum,
    regular_wave,
)
from planner.errors import ConfigError

HULL = BoxHull.from_vessel(load_vessel(None), 0.05)
NO_DRIFT = ForceParams(drift_coeff=0.0)


# ---- spectra and records ---------------------------------------------------------------------


@pytest.mark.parametrize("gamma", [1.0, 3.3])
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_irregular_record_reproduces_requested_hs_and_tp_within_5_percent(gamma: float, seed: int) -> None:
    # 600 s = 1000 peak periods: over 20 seeds the Hs error is at most 2 % (sd 0.8 %), Tp 0.6 %
    hs, tp, dt = 0.03, 0.6, 0.04
    comp = irregular_sea(hs, tp, gamma, seed=seed)
    z = elevation_m(comp, np.arange(int(600 / dt)) * dt)
    est = estimate_sea(z, dt, gamma)
    assert abs(est.hs_m / hs - 1.0) < 0.05
    assert abs(est.tp_s / tp - 1.0) < 0.05


@pytest.mark.parametrize("seed", [1, 2])
def test_jonswap_peak_of_welch_spectrum_is_within_5_percent_of_tp(seed: int) -> None:
    # an estimator that does not know the spectral family: the periodogram's peak
    comp = irregular_sea(0.03, 0.6, 3.3, seed=seed)
    z = elevation_m(comp, np.arange(30000) * 0.02)
    assert abs(estimate_sea(z, 0.02).tp_peak_s / 0.6 - 1.0) < 0.05


def test_equal_energy_discretisation_carries_exactly_the_requested_m0() -> None:
    comp = irregular_sea(0.05, 1.2, 3.3, n_components=137, seed=4)
    assert comp.m0_m2 == pytest.approx((0.05 / 4.0) ** 2, rel=1e-12)
    assert np.all(np.diff(comp.omega_rad_s) > 0.0)
    assert np.std(np.diff(comp.omega_rad_s)) > 0.1 * np.mean(np.diff(comp.omega_rad_s))  # not a grid


def test_components_follow_deep_water_dispersion() -> None:
    comp = irregular_sea(0.03, 0.6, seed=1)
    np.testing.assert_allclose(comp.omega_rad_s**2, G_MPS2 * comp.k_rad_m, rtol=1e-12)


def test_jonswap_integrates_to_hs_over_the_generation_band() -> None:
    wp = 2 * math.pi / 0.6
    w = np.linspace(0.5 * wp, 5 * wp, 200001)
    m0 = np.trapezoid(jonswap_spectrum(w, 0.03, 0.6, 3.3), w)
    assert 4 * math.sqrt(m0) == pytest.approx(0.03, rel=0.02)   # DNV's A_gamma normalisation is ~1 %
    assert 0.85 < energy_period_ratio(1.0) < 0.87 and 0.89 < energy_period_ratio(3.3) < 0.92


def test_same_seed_same_sea_and_spreading_does_not_change_frequencies_or_phases() -> None:
    a, b = irregular_sea(0.03, 0.6, seed=7), irregular_sea(0.03, 0.6, seed=7)
    c = irregular_sea(0.03, 0.6, seed=8)
    spread = irregular_sea(0.03, 0.6, seed=7, spreading_s=5.0)
    assert np.array_equal(a.phase_rad, b.phase_rad) and np.array_equal(a.omega_rad_s, b.omega_rad_s)
    assert not np.array_equal(a.phase_rad, c.phase_rad)
    assert np.array_equal(a.phase_rad, spread.phase_rad) and np.array_equal(a.omega_rad_s, spread.omega_rad_s)
    assert np.std(spread.to_rad) > 0.1 and np.all(a.to_rad == a.to_rad[0])


def test_cos2s_spreading_has_the_theoretical_directional_width() -> None:
    # cos^{2s}(t/2): circular variance 1 - E[cos t] = 1 - s / (s + 1)
    s = 4.0
    comp = irregular_sea(0.03, 0.6, seed=3, spreading_s=s, n_components=4000)
    mean_cos = np.mean(np.cos(comp.to_rad - (math.radians(0.0) + math.pi)))
    assert mean_cos == pytest.approx(s / (s + 1.0), abs=0.015)


# ---- regular waves ---------------------------------------------------------------------------


def test_paper_wave_wavelength_from_deep_water_dispersion_is_27_cm() -> None:
    assert deep_water_wavelength_m(2.4) == pytest.approx(0.271, abs=0.001)
    assert 2 * math.pi / regular_wave(0.02, freq_hz=2.4).k_rad_m[0] == pytest.approx(0.271, abs=0.001)
    assert 2 * math.pi / regular_wave(0.02, freq_hz=2.4, wavelength_m=0.27).k_rad_m[0] == pytest.approx(0.27)


def test_regular_wave_elevation_is_an_exact_cosine_of_half_the_height() -> None:
    comp = regular_wave(0.02, freq_hz=2.4, phase_rad=0.3)
    t = np.arange(10000) * 0.001
    z = elevation_m(comp, t)
    np.testing.assert_allclose(z, 0.01 * np.cos(2 * math.pi * 2.4 * t + 0.3), rtol=0, atol=1e-15)
    assert np.max(z) == pytest.approx(0.01, abs=1e-7)
    assert comp.omega_rad_s[0] / (2 * math.pi) == 2.4
    assert regular_wave(0.02, period_s=0.5).omega_rad_s[0] == pytest.approx(4 * math.pi)


def test_direction_is_coming_from_a_wave_from_the_west_travels_east() -> None:
    comp = regular_wave(0.02, freq_hz=1.0, direction_from_deg=270.0)
    c = comp.omega_rad_s[0] / comp.k_rad_m[0]                   # phase speed
    for t in (0.3, 1.7):
        assert elevation_m(comp, [t], 0.0, c * t)[0] == pytest.approx(0.01, abs=1e-12)   # crest moved east
        assert elevation_m(comp, [t], c * t, 0.0)[0] != pytest.approx(0.01, abs=1e-4)   # not north


def test_regular_wave_needs_exactly_one_of_frequency_and_period() -> None:
    with pytest.raises(ConfigError):
        regular_wave(0.02)
    with pytest.raises(ConfigError):
        regular_wave(0.02, freq_hz=1.0, period_s=1.0)
    with pytest.raises(ConfigError):
        irregular_sea(0.03, -1.0)


def test_regular_wave_record_has_the_exact_frequency() -> None:
    z = elevation_m(regular_wave(0.02, freq_hz=2.4), np.arange(60000) * 0.01)
    est = estimate_sea(z, 0.01)
    assert est.tp_s * 2.4 == pytest.approx(1.0, abs=0.003)
    assert est.hs_m == pytest.approx(4 * 0.01 / math.sqrt(2), rel=1e-3)   # 4 sqrt(m0), m0 = a^2 / 2


# ---- forces ----------------------------------------------------------------------------------


def _quadrature_forces(k: float, to: float, psi: float, a: float, theta0: float, hull: BoxHull,
                       rho: float = 1000.0) -> np.ndarray:
    """Brute force: -int grad p dV over the box (midpoint rule), p = rho g a e^{kz} cos(theta)."""
    L, B, T = hull.length_m, hull.beam_m, hull.draft_m
    nx, ny, nz = 500, 120, 40
    xs = (np.arange(nx) + 0.5) / nx * L - L / 2
    ys = (np.arange(ny) + 0.5) / ny * B - B / 2
    zs = -(np.arange(nz) + 0.5) / nz * T
    X, Y, Z = np.meshgrid(xs, ys, zs, indexing="ij")
    beta = to - psi
    kx, ky = k * math.cos(beta), k * math.sin(beta)
    theta = theta0 - kx * X - ky * Y
    # grad of cos(theta0 - kx x - ky y) = (kx, ky) sin(...)
    common = rho * G_MPS2 * a * np.exp(k * Z) * np.sin(theta)
    fx, fy = -common * kx, -common * ky
    dV = (L / nx) * (B / ny) * (T / nz)
    return np.array([fx.sum() * dV, fy.sum() * dV, (X * fy - Y * fx).sum() * dV])


@pytest.mark.parametrize("freq_hz,psi_deg", [(2.4, 30.0), (0.8, 117.0), (1.5, 250.0), (0.5, 0.0)])
def test_closed_form_forces_equal_the_pressure_integral_over_the_box(freq_hz: float, psi_deg: float) -> None:
    comp = regular_wave(0.02, freq_hz=freq_hz, direction_from_deg=200.0, phase_rad=0.4)
    dist = WaveDisturbance(comp, HULL, NO_DRIFT)
    t_ns, x, y, psi = 1_234_000_000, 0.7, -0.3, math.radians(psi_deg)
    th0 = float(comp.omega_rad_s[0] * 1.234 - comp.k_rad_m[0] * (x * math.cos(comp.to_rad[0])
                                                                  + y * math.sin(comp.to_rad[0])) + 0.4)
    ref = _quadrature_forces(comp.k_rad_m[0], comp.to_rad[0], psi, 0.01, th0, HULL)
    got = np.array(dist.exact_forces(t_ns, x, y, psi))
    scale = np.abs(ref).max() + 1e-9
    np.testing.assert_allclose(got, ref, rtol=0, atol=2e-3 * scale)


def test_head_and_following_seas_give_no_sway_force_or_yaw_moment_and_beam_seas_no_surge() -> None:
    comp = regular_wave(0.02, freq_hz=1.2, direction_from_deg=0.0)      # travelling south
    SX, SY, CN, drift = force_coefficients(comp, HULL, ForceParams(), [0.0, math.pi, math.pi / 2])
    assert abs(SY[0, 0]) < 1e-12 and abs(CN[0, 0]) < 1e-12 and abs(SY[1, 0]) < 1e-12 and abs(CN[1, 0]) < 1e-12
    assert abs(SX[2, 0]) < 1e-12 and abs(CN[2, 0]) < 1e-12
    assert abs(SX[0, 0]) > 0.01 and abs(SY[2, 0]) > 0.01
    assert drift[0, 0] < 0.0 and drift[0, 1] == pytest.approx(0.0, abs=1e-12)   # heading north: pushed astern
    assert drift[1, 0] > 0.0                     # heading south: the same push is ahead


def test_long_wave_limit_surge_amplitude_is_rho_g_a_k_volume() -> None:
    comp = regular_wave(0.02, freq_hz=0.2)                             # lambda = 39 m >> L
    SX = force_coefficients(comp, HULL, NO_DRIFT, [math.pi])[0][0, 0]   # head sea
    vol = HULL.length_m * HULL.beam_m * HULL.draft_m
    assert abs(SX) == pytest.approx(1000.0 * G_MPS2 * 0.01 * comp.k_rad_m[0] * vol, rel=0.01)


def test_first_order_forces_are_linear_in_wave_height_and_drift_is_quadratic() -> None:
    comp = irregular_sea(0.02, 0.7, seed=5, n_components=50).concat(regular_wave(0.02, freq_hz=2.4))
    one, two = WaveDisturbance(comp, HULL, NO_DRIFT), WaveDisturbance(comp.scaled(2.0), HULL, NO_DRIFT)
    for t_ns, psi in ((0, 0.3), (3_210_000_000, 2.0), (10_000_000_000, -1.0)):
        np.testing.assert_allclose(two.forces(t_ns, 0.2, 0.1, psi), 2.0 * np.array(one.forces(t_ns, 0.2, 0.1, psi)),
                                   rtol=1e-12, atol=1e-15)
    d1, d2 = WaveDisturbance(comp, HULL), WaveDisturbance(comp.scaled(2.0), HULL)
    np.testing.assert_allclose(d2.mean_drift(0.4), 4.0 * np.array(d1.mean_drift(0.4)), rtol=1e-12)


def test_time_mean_of_forces_is_the_mean_drift() -> None:
    comp = regular_wave(0.02, freq_hz=2.4, wavelength_m=0.27, direction_from_deg=270.0)
    dist = WaveDisturbance(comp, HULL)
    period_ns = 1e9 / 2.4
    ts = [round(i * period_ns / 50) for i in range(50 * 24)]          # 24 whole periods
    F = np.array([dist.forces(t, 0.0, 0.0, 0.0) for t in ts]).mean(axis=0)
    drift = np.array(dist.mean_drift(0.0))
    assert drift[1] > 0.05                       # beam sea from port pushes to starboard
    np.testing.assert_allclose(F, drift, atol=2e-3 * np.abs(drift).max())


def test_heading_table_interpolation_matches_the_exact_formulas() -> None:
    comp = irregular_sea(0.03, 0.6, seed=2, spreading_s=8.0)
    dist = WaveDisturbance(comp, HULL)
    rng = np.random.default_rng(0)
    amp = np.abs(np.array(force_coefficients(comp, HULL, ForceParams(), [0.0])[:3])).sum(axis=-1).max()
    for _ in range(50):
        t_ns, x, y, psi = int(rng.integers(0, 10**12)), *rng.normal(0, 3, 2), float(rng.uniform(-10, 10))
        np.testing.assert_allclose(dist.forces(t_ns, x, y, psi), dist.exact_forces(t_ns, x, y, psi),
                                   atol=0.005 * amp)


def test_vectorised_forces_equal_one_vessel_at_a_time() -> None:
    comp = irregular_sea(0.03, 0.6, seed=3)
    dist = WaveDisturbance(comp, HULL)
    rng = np.random.default_rng(1)
    x, y, psi = rng.normal(0, 2, 7), rng.normal(0, 2, 7), rng.uniform(-4, 4, 7)
    X, Y, N = dist.forces(5_000_000_000, x, y, psi)
    extra = dist.extra_forces(5_000_000_000, np.stack([x, y], axis=1), psi)
    assert X.shape == (7,) and extra.shape == (7, 3)
    for i in range(7):
        one = dist.forces(5_000_000_000, float(x[i]), float(y[i]), float(psi[i]))
        np.testing.assert_allclose((X[i], Y[i], N[i]), one, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(extra[i], one, rtol=1e-10, atol=1e-12)
    for n in (1, 3):   # the few-vessel path of extra_forces
        few = dist.extra_forces(5_000_000_000, np.stack([x[:n], y[:n]], axis=1), psi[:n])
        assert few.shape == (n, 3)
        np.testing.assert_allclose(few, extra[:n], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(dist.elevation(5_000_000_000, x, y),
                               [dist.elevation(5_000_000_000, float(a), float(b)) for a, b in zip(x, y)])


def test_a_moving_hull_feels_the_encounter_frequency() -> None:
    # head sea (from north, hull heading north at U): omega_e = omega + k U
    comp = regular_wave(0.02, freq_hz=2.4, direction_from_deg=0.0)
    dist = WaveDisturbance(comp, HULL, NO_DRIFT)
    U, dt = 0.15, 0.002
    t_ns = np.arange(20000) * 2_000_000
    X = np.array([dist.forces(int(t), U * t * 1e-9, 0.0, 0.0)[0] for t in t_ns])
    f_e = (comp.omega_rad_s[0] + comp.k_rad_m[0] * U) / (2 * math.pi)
    assert 1.0 / estimate_sea(X, dt).tp_peak_s == pytest.approx(f_e, rel=0.003)
    assert f_e > 2.4 * 1.2


def test_force_amplitudes_are_the_peaks_of_the_regular_wave_force_record() -> None:
    comp = regular_wave(0.02, freq_hz=2.4, wavelength_m=0.27, direction_from_deg=200.0)
    dist = WaveDisturbance(comp, HULL, NO_DRIFT)
    F = np.array([dist.forces(k * 1_000_000, 0.0, 0.0, 0.3) for k in range(2000)])   # 4.8 periods at 1 kHz
    np.testing.assert_allclose(np.abs(F).max(axis=0), dist.force_amplitudes(0.3)[:, 0], rtol=2e-3)


def test_too_many_components_for_the_force_table_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="force table"):
        WaveDisturbance(irregular_sea(0.03, 0.6, n_components=6000), HULL)


def test_current_is_going_to_and_rotates_into_the_body_frame() -> None:
    cur = Current(0.1, 90.0)                     # flowing east
    assert cur.ne_mps() == pytest.approx((0.0, 0.1), abs=1e-15)
    u, v = cur.body_mps(math.pi / 2)             # heading east: straight from astern
    assert (float(u), float(v)) == pytest.approx((0.1, 0.0), abs=1e-15)
    u, v = cur.body_mps(0.0)                     # heading north: from port, towards starboard
    assert (float(u), float(v)) == pytest.approx((0.0, 0.1), abs=1e-15)
    calm = CalmWater(cur)
    assert calm.current_ne_mps(0) == cur.ne_mps() and calm.extra_forces(0, np.zeros((3, 2)), np.zeros(3)).shape == (3, 3)
