"""The termination transform (analytic-risk.md 3): zeroing the crossing coordinate of a leg and the
heading error of a turn in place, a termination lagging on average flown on for the mean delay, the
first-order part as the marginal projection, Monte Carlo of its own map, and terminate's scalar event
rates against the vectorised definition (error_rhs / error_jacobian, kept here as a reference copy)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from _core_helpers import random_cov as _random_cov

from planner.maneuvers import CROSSING, HEADING, Maneuver, make_trim
from planner.risk import terminate
from planner.trims import TrimLibrary, error_jacobian, error_rhs
from planner.world import Pose

# ----------------------------------------------------------------------------------------------
# 3: termination
# ----------------------------------------------------------------------------------------------


def _leg(lib: TrimLibrary, psi: float = 0.4) -> Maneuver:
    b = lib["b"]
    start = Pose(1.0, 2.0, psi)
    end = Pose(1.0 + 3.0 * math.cos(psi), 2.0 + 3.0 * math.sin(psi), psi)
    return Maneuver("leg", "w", 3.0 / b.u_r, start, end, CROSSING, tuple(float(x) for x in b.nu_r), waypoint=0)


def _cov(seed: int, sd: tuple[float, ...] = (0.01, 0.01, 0.02, 0.05, 0.04, 0.05)) -> np.ndarray:
    return _random_cov(np.random.default_rng(seed), np.array(sd))


def test_termination_zeroes_the_crossing_coordinate_exactly(lib: TrimLibrary) -> None:
    m = _leg(lib)
    for seed in range(4):
        Sigma = _cov(seed)
        ebar = np.random.default_rng(seed + 10).normal(0.0, 0.01, 6)
        e, S = terminate(lib, m, ebar, Sigma)
        assert e[3] == 0.0 and np.all(S[3, :] == 0.0) and np.all(S[:, 3] == 0.0)
        np.testing.assert_array_equal(S, S.T)
        assert np.linalg.eigvalsh(S).min() > -1e-15
        # the velocity errors keep their marginal spread exactly
        np.testing.assert_array_equal(S[0:3, 0:3], Sigma[0:3, 0:3])


def test_termination_zeroes_the_heading_error_of_a_turn_in_place(lib: TrimLibrary) -> None:
    for letter in "df":
        m = make_trim(lib[letter], Pose(0.0, 0.0, 0.3), 5.0)
        assert m.termination == HEADING
        for seed in range(3):
            Sigma = _cov(seed)
            ebar = np.random.default_rng(seed).normal(0.0, 0.001, 6)   # mean delay well under MEAN_DELAY_S
            e, S = terminate(lib, m, ebar, Sigma)
            assert e[5] == 0.0 and np.all(S[5, :] == 0.0) and np.all(S[:, 5] == 0.0)
            np.testing.assert_array_equal(S[0:3, 0:3], Sigma[0:3, 0:3])
            assert np.linalg.eigvalsh(S).min() > -1e-15


def test_a_termination_lagging_on_average_is_flown_on_for_the_mean_delay(lib: TrimLibrary) -> None:
    """A heading 0.2 rad behind at the nominal end (about 1.3 s at 9 deg/s): the velocity statistics
    are those of the trim flown on for the mean delay, and psi_e is still zeroed."""
    from planner.risk import DELAY_STEP_S, MEAN_DELAY_S, _advance

    m = make_trim(lib["f"], Pose(0.0, 0.0, 0.0), 5.0)
    Sigma = _cov(1)
    ebar = np.zeros(6)
    ebar[5] = 0.2                       # f turns to port (r_r < 0): a positive psi_e lags
    delay = -ebar[5] / lib["f"].r_r
    assert delay > MEAN_DELAY_S
    delay = round(delay / DELAY_STEP_S) * DELAY_STEP_S      # flown on for the delay on its 10-ms grid
    e_adv, S_adv = _advance(lib, lib["f"], ebar, Sigma, delay)
    e, S = terminate(lib, m, ebar, Sigma)
    assert e[5] == 0.0 and np.all(S[5, :] == 0.0)
    np.testing.assert_allclose(S[0:3, 0:3], S_adv[0:3, 0:3], rtol=0, atol=1e-15)
    assert abs(e[0] - e_adv[0]) < 0.05 * np.sqrt(S_adv[0, 0])   # only the small selection term remains


def test_the_first_order_part_of_a_straight_leg_termination_is_the_marginal_projection(lib: TrimLibrary) -> None:
    """With a zero mean on a straight leg, terminate = P Sigma P' + the second-order (Isserlis) term
    of its docstring, J (Sigma_ss Sigma + Sigma_s Sigma_s') J' / a^2 with the velocity rows of J zeroed."""
    m = _leg(lib)
    b = lib["b"]
    s = np.zeros(6)
    s[3] = 1.0
    P = np.eye(6) - np.outer(s, s)
    for seed in range(4):
        Sigma = _cov(seed)
        e, S = terminate(lib, m, np.zeros(6), Sigma)
        J = error_jacobian(lib.model, b.nu_r, 0.0, np.zeros(6), b.K)
        mean_shift = -J @ Sigma[:, 3] / b.u_r
        J[0:3] = 0.0
        JS = J @ Sigma[:, 3]
        second = (Sigma[3, 3] * J @ Sigma @ J.T + np.outer(JS, JS)) / b.u_r**2
        second = P @ second @ P
        np.testing.assert_allclose(S - second, P @ Sigma @ P, rtol=0, atol=1e-12 * float(np.abs(Sigma).max()))
        np.testing.assert_allclose(e, P @ mean_shift, atol=1e-15)
        # and the second-order part is small against the marginal for these spreads
        assert np.abs(second).max() < 0.05 * np.abs(Sigma).max()


def test_the_termination_transform_matches_monte_carlo_of_its_own_map(lib: TrimLibrary) -> None:
    """Moments of e' = e + F(e) delta, delta = -e_s / a_s, with F linear around the mean (the docstring's
    model; Isserlis for the covariance), by sampling: checks the algebra, not the physics."""
    m = make_trim(lib["d"], Pose(0.0, 0.0, 0.0), 5.0)
    trim = lib["d"]
    Sigma = _cov(4, (0.01, 0.01, 0.02, 0.05, 0.04, 0.08))
    ebar = np.array([0.002, -0.003, 0.004, 0.01, -0.02, 0.03])
    e_an, S_an = terminate(lib, m, ebar, Sigma)

    F, J, _ = _event_rates_reference(lib, trim, m, 5, ebar)   # the rates from error_rhs / error_jacobian
    a = float(F[5])
    assert a == pytest.approx(trim.r_r, rel=0.2)              # the mean rate is the reliable one here
    rng = np.random.default_rng(9)
    z = rng.standard_normal((400_000, 6)) @ np.linalg.cholesky(Sigma).T
    e = ebar + z
    delta = -e[:, 5] / a
    e_full = e + (F + z @ J.T) * delta[:, None]               # all rows: the mean
    Fp, Jp = F.copy(), J.copy()
    Fp[0:3] = 0.0
    Jp[0:3] = 0.0
    e_pose = e + (Fp + z @ Jp.T) * delta[:, None]             # velocity spread keeps its marginal
    mc_mean = e_full.mean(axis=0)
    mc_cov = np.cov(e_pose.T)
    se = e_full.std(axis=0) / math.sqrt(len(z))
    assert np.all(np.abs(e_an[:5] - mc_mean[:5]) < 5 * se[:5] + 1e-12)
    sd = np.sqrt(np.diag(mc_cov))
    assert np.all(np.abs(S_an[:5, :5] - mc_cov[:5, :5]) < 0.01 * np.outer(sd, sd)[:5, :5] + 1e-12)


def _event_rates_reference(trims: TrimLibrary, trim, m, idx: int, ebar: np.ndarray):  # type: ignore[no-untyped-def]
    """Reference copy of terminate's former rates, from the vectorised error_rhs and error_jacobian."""
    model = trims.model
    F = error_rhs(model, trim, ebar)
    # relative to the fixed end pose: drop the reference's own motion and the frame rotation
    F[3] += trim.u_r - trim.r_r * ebar[4]
    F[4] += trim.v_r + trim.r_r * ebar[3]
    F[5] += trim.r_r
    J = error_jacobian(model, trim.nu_r, 0.0, ebar, trim.K)  # r_r = 0: fixed end frame
    a_s = float(F[idx])
    nominal = m.nu_r[2] if idx == 5 else m.nu_r[0]
    if abs(a_s) < 0.2 * abs(nominal) or a_s * nominal <= 0:
        a_s = float(nominal)
    return F, J, a_s


def test_the_scalar_event_rates_equal_the_vectorised_definition(lib: TrimLibrary) -> None:
    """terminate's rates in scalar arithmetic agree with error_rhs / error_jacobian (to rounding) for every
    trim, both termination coordinates and errors far from the trim's steady state."""
    from planner.risk import _event_rates

    rng = np.random.default_rng(5)
    for letter in "abcdefghi":
        m = make_trim(lib[letter], Pose(0.0, 0.0, 0.3), 5.0)
        for idx in (3, 5):
            for _ in range(50):
                e = rng.normal(0.0, [0.05, 0.03, 0.05, 0.3, 0.3, 0.3])
                F1, J1, a1 = _event_rates(lib, lib[letter], m, idx, e)
                F2, J2, a2 = _event_rates_reference(lib, lib[letter], m, idx, e)
                np.testing.assert_allclose(F1, F2, rtol=0, atol=1e-14 * np.abs(F2).max())
                np.testing.assert_allclose(J1, J2, rtol=0, atol=1e-14 * np.abs(J2).max())
                assert abs(a1 - a2) <= 1e-14 * abs(a2)

