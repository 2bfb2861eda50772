"""The 3-DOF model and the error model: Jacobians against finite differences, the statistically
linearised drag against quadrature and Monte Carlo, and the steady sideslip of every trim."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from _core_helpers import central_diff
from scipy import integrate, stats

from planner.model import VesselModel, expected_abs_slope, expected_abs_square
from planner.trims import GRID, TrimLibrary, error_jacobian, error_rhs, stat_linearize, steady_sway
from planner.vessel import VesselConfig

LETTERS = list(GRID)
RNG_SEED = 20091216


def _velocities(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    nu = rng.normal(0.0, [0.2, 0.08, 0.25], size=(n, 3))
    nu[0] = 0.0                                   # the kink of |nu| nu at rest
    nu[1] = [0.15, 0.0, 0.0]                      # cruise
    nu[2] = [-0.15, 0.03, -0.157]
    return nu


# ----------------------------------------------------------------------------------------------
# VesselModel
# ----------------------------------------------------------------------------------------------


def test_forces_at_cruise_are_the_drag_by_hand(model: VesselModel) -> None:
    # C(nu) nu = 0 for pure surge; D_l nu + |nu| o D_q nu = [4 * 0.15 + 20 * 0.15^2, 0, 0]
    np.testing.assert_allclose(model.forces(np.array([0.15, 0.0, 0.0])), [1.05, 0.0, 0.0], rtol=0, atol=1e-15)
    # pure yaw: C = 0, D_l = [0, y_r r, n_r r], D_q = [0, 0, n_rr r |r|]
    r = 0.2
    np.testing.assert_allclose(model.forces(np.array([0.0, 0.0, r])), [0.0, 2.0 * r, 3.0 * r + 5.0 * r * r],
                               rtol=0, atol=1e-15)
    # b = M^-1 [[1, 0], [0, 1], [0, -l_t]]
    np.testing.assert_allclose(model.b, [[1 / 22, 0], [0, 1 / 36], [0, -0.55 / 3.0]], rtol=1e-15)


def test_forces_and_accel_are_vectorised_over_leading_axes(model: VesselModel) -> None:
    nu = _velocities(12, RNG_SEED).reshape(3, 4, 3)
    tau = np.random.default_rng(1).normal(size=(3, 4, 2))
    f = model.forces(nu)
    a = model.accel(nu, tau)
    assert f.shape == a.shape == (3, 4, 3)
    for i in range(3):
        for j in range(4):
            np.testing.assert_array_equal(f[i, j], model.forces(nu[i, j]))
            np.testing.assert_allclose(a[i, j], model.Minv @ (model.B_t @ tau[i, j] - f[i, j]), rtol=1e-14, atol=1e-16)


@pytest.mark.parametrize("k", range(10))
def test_jac_nu_is_the_central_difference_of_accel(model: VesselModel, k: int) -> None:
    nu = _velocities(10, RNG_SEED)[k]
    tau = np.array([0.7, -0.3])
    # step 1e-7: at a zero component the kink of |x| x costs D_q h / m (4e-6 at h = 1e-6)
    fd = central_diff(lambda x: model.accel(x, tau), nu, 1e-7)
    np.testing.assert_allclose(model.jac_nu(nu), fd, rtol=0, atol=1e-6)
    # accel is affine in tau with slope b
    np.testing.assert_allclose(central_diff(lambda t: model.accel(nu, t), tau, 1e-3), model.b, atol=1e-12)


# ----------------------------------------------------------------------------------------------
# E[X|X|] and E[2|X|] for X ~ N(mu, s^2)
# ----------------------------------------------------------------------------------------------

CASES = [(0.0, 1.0), (0.3, 0.1), (-0.3, 0.1), (0.05, 0.2), (-0.02, 0.01), (1.5, 0.4), (-4.0, 0.5),
         (0.15, 1e-3), (0.0, 1e-6), (2.0, 30.0), (-0.1, 0.9)]


def _quad(g, mu: float, s: float) -> float:  # noqa: ANN001
    """E[g(X)] by adaptive quadrature split at the kink x = 0 (exact to ~1e-12 here)."""
    pdf = stats.norm(mu, s).pdf
    lo, hi = mu - 40 * s, mu + 40 * s
    pts = [lo, *([0.0] if lo < 0.0 < hi else []), hi]
    return sum(integrate.quad(lambda x: g(x) * pdf(x), a, b, epsabs=1e-13, epsrel=1e-12, limit=200)[0]
               for a, b in zip(pts[:-1], pts[1:]))


@pytest.mark.parametrize(("mu", "s"), CASES)
def test_expected_abs_square_and_slope_match_quadrature(mu: float, s: float) -> None:
    sq = float(expected_abs_square(np.array([mu]), np.array([s]))[0])
    sl = float(expected_abs_slope(np.array([mu]), np.array([s]))[0])
    scale = max(1.0, mu * mu + s * s)
    assert sq == pytest.approx(_quad(lambda x: x * abs(x), mu, s), abs=1e-9 * scale)
    assert sl == pytest.approx(_quad(lambda x: 2 * abs(x), mu, s), abs=1e-9 * max(1.0, abs(mu) + s))


@pytest.mark.parametrize(("mu", "s"), [(0.0, 1.0), (0.3, 0.2), (-0.7, 0.5), (0.04, 0.05), (3.0, 0.1)])
def test_expected_abs_square_and_slope_match_piecewise_gauss_legendre(mu: float, s: float) -> None:
    """Plain Gauss-Hermite converges only algebraically here (2|x| has a kink: 3e-3 off with 250
    nodes), so integrate the Gaussian density with Gauss-Legendre on each side of x = 0 instead."""
    x, w = np.polynomial.legendre.leggauss(80)
    lo, hi = mu - 14 * s, mu + 14 * s
    cuts = [lo, *([0.0] if lo < 0.0 < hi else []), hi]
    X = np.concatenate([0.5 * (b - a) * x + 0.5 * (a + b) for a, b in zip(cuts[:-1], cuts[1:])])
    Wt = np.concatenate([0.5 * (b - a) * w for a, b in zip(cuts[:-1], cuts[1:])])
    Wt = Wt * np.exp(-0.5 * ((X - mu) / s) ** 2) / (s * math.sqrt(2 * math.pi))
    sq = float(expected_abs_square(np.array([mu]), np.array([s]))[0])
    sl = float(expected_abs_slope(np.array([mu]), np.array([s]))[0])
    assert float(Wt.sum()) == pytest.approx(1.0, abs=1e-12)
    assert sq == pytest.approx(float(Wt @ (X * np.abs(X))), abs=1e-10)
    assert sl == pytest.approx(float(Wt @ (2 * np.abs(X))), abs=1e-10)


def test_expected_abs_square_matches_monte_carlo() -> None:
    rng = np.random.default_rng(7)
    mu = np.array([0.1, -0.05, 0.0])
    sd = np.array([0.08, 0.05, 0.3])
    X = rng.normal(mu, sd, size=(400_000, 3))
    mc = (X * np.abs(X)).mean(axis=0)
    se = (X * np.abs(X)).std(axis=0) / math.sqrt(len(X))
    assert np.all(np.abs(expected_abs_square(mu, sd) - mc) < 5 * se)
    mc2 = (2 * np.abs(X)).mean(axis=0)
    se2 = (2 * np.abs(X)).std(axis=0) / math.sqrt(len(X))
    assert np.all(np.abs(expected_abs_slope(mu, sd) - mc2) < 5 * se2)


def test_zero_spread_is_the_deterministic_value_and_the_slope_is_the_mu_derivative() -> None:
    mu = np.array([-0.3, 0.0, 0.2, 1e-9])
    np.testing.assert_array_equal(expected_abs_square(mu, np.zeros(4)), np.abs(mu) * mu)
    np.testing.assert_array_equal(expected_abs_slope(mu, np.zeros(4)), 2 * np.abs(mu))
    # at tiny positive sd the formulas go continuously to the deterministic values
    np.testing.assert_allclose(expected_abs_square(mu, np.full(4, 1e-10)), np.abs(mu) * mu, atol=1e-15)
    sd = np.array([0.1, 0.2, 0.05, 0.3])
    h = 1e-6
    fd = (expected_abs_square(mu + h, sd) - expected_abs_square(mu - h, sd)) / (2 * h)
    np.testing.assert_allclose(expected_abs_slope(mu, sd), fd, atol=1e-8)


def test_expected_forces_and_jacobian_are_expectations_over_independent_velocities(model: VesselModel) -> None:
    mean = np.array([0.12, -0.03, 0.1])
    sd = np.array([0.02, 0.03, 0.05])
    # Coriolis terms are products of independent components, so at the mean they are exact
    rng = np.random.default_rng(11)
    X = rng.normal(mean, sd, size=(400_000, 3))
    F = model.forces(X)
    se = F.std(axis=0) / math.sqrt(len(X))
    assert np.all(np.abs(model.forces_expected(mean, sd) - F.mean(axis=0)) < 5 * se)
    # d/dmu E[f(X)] = E[f'(X)]: the statistically linearised Jacobian is the mean-derivative of E[accel]
    fd = central_diff(lambda m: -model.forces_expected(m, sd) / model.m, mean, 1e-6)
    np.testing.assert_allclose(model.jac_nu_expected(mean, sd), fd, atol=1e-8)
    np.testing.assert_allclose(model.forces_expected(mean, np.zeros(3)), model.forces(mean), atol=1e-15)


# ----------------------------------------------------------------------------------------------
# error model of every trim
# ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("letter", LETTERS)
def test_error_jacobian_is_the_finite_difference_of_error_rhs(lib: TrimLibrary, letter: str) -> None:
    trim = lib[letter]
    rng = np.random.default_rng(ord(letter))
    points = [trim.e_off, np.zeros(6)]
    points += [trim.e_off + rng.normal(0.0, [0.05, 0.03, 0.1, 0.3, 0.3, 0.4]) for _ in range(6)]
    for e in points:
        fd = central_diff(lambda x: error_rhs(lib.model, trim, x), e, 1e-7)  # see the kink note above
        A = error_jacobian(lib.model, trim.nu_r, trim.r_r, e, trim.K)
        np.testing.assert_allclose(A, fd, rtol=0, atol=1e-6, err_msg=f"trim {letter} at e = {e}")


@pytest.mark.parametrize("letter", LETTERS)
def test_the_stored_affine_model_is_the_linearisation_at_e_off(lib: TrimLibrary, letter: str) -> None:
    trim = lib[letter]
    np.testing.assert_allclose(trim.A, error_jacobian(lib.model, trim.nu_r, trim.r_r, trim.e_off, trim.K), atol=1e-15)
    # e_dot = A e + c reproduces f at e_off
    np.testing.assert_allclose(trim.A @ trim.e_off + trim.c, error_rhs(lib.model, trim, trim.e_off), atol=1e-15)
    # with zero spread, stat_linearize is plain relinearisation
    e = trim.e_off + np.array([0.01, -0.005, 0.02, 0.1, -0.1, 0.05])
    A, c = stat_linearize(lib.model, trim, e, np.zeros(3))
    np.testing.assert_allclose(A, error_jacobian(lib.model, trim.nu_r, trim.r_r, e, trim.K), atol=1e-15)
    np.testing.assert_allclose(A @ e + c, error_rhs(lib.model, trim, e), atol=1e-14)


@pytest.mark.parametrize("letter", LETTERS)
def test_the_error_rhs_is_vectorised(lib: TrimLibrary, letter: str) -> None:
    trim = lib[letter]
    E = np.random.default_rng(3).normal(0.0, 0.1, size=(5, 6))
    F = error_rhs(lib.model, trim, E)
    for k in range(5):
        np.testing.assert_allclose(F[k], error_rhs(lib.model, trim, E[k]), atol=1e-16)


def test_with_steady_reference_sway_e_off_is_an_equilibrium(lib: TrimLibrary) -> None:
    for letter in LETTERS:
        trim = lib[letter]
        np.testing.assert_array_equal(trim.e_off, np.zeros(6))
        np.testing.assert_allclose(error_rhs(lib.model, trim, trim.e_off), np.zeros(6), atol=1e-13)


def test_with_zero_reference_sway_the_cross_track_drifts_at_v_ss(cfg: VesselConfig) -> None:
    """analytic-risk.md 2.4: with v_r = 0, f(e_off) = [0, 0, 0, 0, v_ss - v_r, 0] != 0."""
    from dataclasses import replace

    paper = TrimLibrary(replace(cfg, trims=replace(cfg.trims, reference_sway="zero")))
    for letter in LETTERS:
        trim = paper[letter]
        assert trim.v_r == 0.0
        v_ss = float(trim.nu_ss[1])
        np.testing.assert_allclose(trim.e_off, [0.0, v_ss, 0.0, 0.0, 0.0, 0.0], atol=1e-15)
        np.testing.assert_allclose(error_rhs(paper.model, trim, trim.e_off), [0, 0, 0, 0, v_ss, 0], atol=1e-13)
    assert paper["a"].nu_ss[1] == pytest.approx(-0.0451, abs=1e-4)


def test_velocity_only_turning_trims_have_the_rotating_position_modes(lib: TrimLibrary, cfg: VesselConfig) -> None:
    """analytic-risk.md 2.3: eigenvalues 0 (heading integrator) and +/- i r_r; the turns in place d, f, and
    the reverse turns g, i with the paper's controllers (no position feedback on them)."""
    paper = TrimLibrary(replace(cfg, lqr=replace(cfg.lqr, position_feedback="abc")))
    for letter, trim in [(ch, lib[ch]) for ch in "df"] + [(ch, paper[ch]) for ch in "gi"]:
        eig = np.linalg.eigvals(trim.A)
        r = abs(trim.r_r)
        for target in (0.0, 1j * r, -1j * r):
            assert np.min(np.abs(eig - target)) < 1e-9, (letter, eig)
        # the velocity block is the stable closed loop of the 3-state LQR
        np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(trim.A[0:3, 0:3])), np.sort_complex(trim.lqr.eigs),
                                   atol=1e-12)


# ----------------------------------------------------------------------------------------------
# steady sideslip
# ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("letter", LETTERS)
def test_steady_state_residual_vanishes(lib: TrimLibrary, letter: str) -> None:
    trim = lib[letter]
    res = lib.model.accel(trim.nu_ss, trim.tau_ss)
    assert np.abs(res).max() < 1e-10, (letter, res)
    v_ss, tau = steady_sway(lib.model, float(trim.nu_ss[0]), float(trim.nu_ss[2]))
    assert v_ss == trim.nu_ss[1]
    np.testing.assert_array_equal(tau, trim.tau_ss)


@pytest.mark.parametrize(("u", "r"), [(0.3, 0.05), (0.05, -0.4), (-0.4, 0.3), (1.0, 0.5), (0.0, 1.0), (0.2, 1e-4)])
def test_steady_state_residual_vanishes_off_the_grid(model: VesselModel, u: float, r: float) -> None:
    v, tau = steady_sway(model, u, r)
    nu = np.array([u, v, r])
    assert np.abs(model.accel(nu, tau)).max() < 1e-10
    # and F_x, F_y are simply the forces the thruster must balance
    np.testing.assert_allclose(tau, model.forces(nu)[0:2], atol=1e-15)


def test_steady_states_are_mirror_symmetric(lib: TrimLibrary) -> None:
    """Mirroring y (starboard <-> port) flips v, r and F_y: a <-> c, d <-> f, g <-> i."""
    for p, s in (("a", "c"), ("d", "f"), ("g", "i")):
        A, C = lib[p], lib[s]
        assert A.nu_ss[1] == pytest.approx(-C.nu_ss[1], abs=1e-14)
        assert A.nu_ss[1] != 0.0
        assert A.tau_ss[0] == pytest.approx(C.tau_ss[0], abs=1e-13)
        assert A.tau_ss[1] == pytest.approx(-C.tau_ss[1], abs=1e-13)
        mirror = np.diag([1.0, -1.0])
        np.testing.assert_allclose(A.K @ np.diag([1, -1, -1, 1, -1, -1]), mirror @ C.K, atol=1e-9)
    for straight in "beh":
        assert lib[straight].nu_ss[1] == 0.0 and lib[straight].tau_ss[1] == 0.0
    assert lib["b"].tau_ss[0] == pytest.approx(1.05, abs=1e-14)
    assert lib["h"].tau_ss[0] == pytest.approx(-1.05, abs=1e-14)
    np.testing.assert_array_equal(lib["e"].tau_ss, [0.0, 0.0])


def test_the_published_toy_sideslip_of_trim_a(lib: TrimLibrary) -> None:
    """analytic-risk.md 2.4: 'v_ss = -0.045 m/s in trim a' for the toy model the built-in vessel uses."""
    a = lib["a"]
    assert a.nu_ss[1] == pytest.approx(-0.045127, abs=2e-6)
    np.testing.assert_allclose(a.tau_ss, [1.305187, -0.826755], atol=2e-6)
    assert a.nu_r[2] == pytest.approx(math.radians(9.0), abs=1e-15)
