"""Exact discretisation (analytic-risk.md 2.6): Van Loan pieces against an ODE solution of the moment
equations and against a fine composition, long spans composed from short pieces, Discrete.then."""

from __future__ import annotations

import numpy as np
import pytest
from _core_helpers import psd_floor
from scipy.integrate import solve_ivp

from planner.discretize import Discrete, van_loan
from planner.trims import GRID, TrimDesign, TrimLibrary

LETTERS = list(GRID)


def moments_ode(A: np.ndarray, c: np.ndarray, GWG: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Phi, g, Q) over h from  Phi' = A Phi, g' = A g + c, Q' = A Q + Q A' + GWG  (zero start)."""
    n = len(c)

    def rhs(_t: float, y: np.ndarray) -> np.ndarray:
        Phi = y[: n * n].reshape(n, n)
        g = y[n * n: n * n + n]
        Q = y[n * n + n:].reshape(n, n)
        return np.concatenate([(A @ Phi).ravel(), A @ g + c, (A @ Q + Q @ A.T + GWG).ravel()])

    y0 = np.concatenate([np.eye(n).ravel(), np.zeros(n), np.zeros(n * n)])
    sol = solve_ivp(rhs, (0.0, h), y0, method="DOP853", rtol=1e-13, atol=1e-15)
    assert sol.success
    y = sol.y[:, -1]
    return y[: n * n].reshape(n, n), y[n * n: n * n + n], y[n * n + n:].reshape(n, n)


def rel_err(x: np.ndarray, ref: np.ndarray) -> float:
    return float(np.abs(x - ref).max()) / max(1e-300, float(np.abs(ref).max()))


def compose(piece: Discrete, n: int) -> Discrete:
    out = piece
    for _ in range(n - 1):
        out = out.then(piece)
    return out


def _affine_trim(trim: TrimDesign) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The trim's model with a non-zero affine term as well (c = 0 for the steady references)."""
    c = trim.c + np.array([1e-3, -2e-3, 5e-3, 0.01, -0.02, 0.003])
    return trim.A, c, trim.GWG


@pytest.mark.parametrize("letter", LETTERS)
@pytest.mark.parametrize("h", [0.25, 1.0, 2.5, 5.0])
def test_van_loan_matches_the_moment_ode(lib: TrimLibrary, letter: str, h: float) -> None:
    A, c, GWG = _affine_trim(lib[letter])
    d = van_loan(A, c, GWG, h)
    Phi, g, Q = moments_ode(A, c, GWG, h)
    assert d.h == h
    assert rel_err(d.Phi, Phi) < 1e-9
    assert rel_err(d.g, g) < 1e-9
    assert rel_err(d.Q, Q) < 1e-9
    np.testing.assert_array_equal(d.Q, d.Q.T)
    assert np.linalg.eigvalsh(d.Q).min() > psd_floor(d.Q)


@pytest.mark.parametrize("letter", LETTERS)
def test_van_loan_at_5_s_matches_500_composed_10_ms_pieces(lib: TrimLibrary, letter: str) -> None:
    A, c, GWG = _affine_trim(lib[letter])
    fine = compose(van_loan(A, c, GWG, 0.01), 500)
    d = van_loan(A, c, GWG, 5.0)
    assert fine.h == pytest.approx(5.0, abs=1e-12)
    assert rel_err(d.Phi, fine.Phi) < 1e-9
    assert rel_err(d.g, fine.g) < 1e-9
    assert rel_err(d.Q, fine.Q) < 1e-9


@pytest.mark.parametrize("letter", LETTERS)
def test_a_20_s_span_is_composed_and_still_exact(lib: TrimLibrary, letter: str) -> None:
    trim = lib[letter]
    d = trim.discrete(20.0)
    Phi, g, Q = moments_ode(trim.A, trim.c, trim.GWG, 20.0)
    assert d.h == pytest.approx(20.0, abs=1e-12)
    assert rel_err(d.Phi, Phi) < 1e-9
    assert np.abs(d.g - g).max() < 1e-12   # c = 0 here: g = 0
    assert rel_err(d.Q, Q) < 1e-9
    np.testing.assert_array_equal(d.Q, d.Q.T)
    assert np.linalg.eigvalsh(d.Q).min() > psd_floor(d.Q)
    # it is the composition of ceil(20 / h_max) equal pieces
    n = int(np.ceil(20.0 / trim.h_max - 1e-9))
    ref = compose(van_loan(trim.A, trim.c, trim.GWG, 20.0 / n), n)
    np.testing.assert_allclose(d.Q, ref.Q, rtol=0, atol=1e-15 * float(np.abs(ref.Q).max()) + 1e-300)


def test_discrete_is_cached_by_duration(lib: TrimLibrary) -> None:
    trim = lib["a"]
    assert trim.discrete(3.0) is trim.discrete(3.0)
    assert trim.discrete(3.0) is not trim.discrete(3.0 + 1e-3)


@pytest.mark.parametrize("letter", ["a", "d", "h"])
def test_the_relinearised_piece_at_the_steady_state_is_the_fixed_model(lib: TrimLibrary, letter: str) -> None:
    trim = lib[letter]
    key = TrimDesign.lin_key(np.zeros(6), np.zeros((6, 6)))
    for h in (0.5, 2.0):
        p = trim.piece(lib.model, key, h)
        d = van_loan(trim.A, trim.c, trim.GWG, h)
        np.testing.assert_allclose(p.Phi, d.Phi, atol=1e-13)
        np.testing.assert_allclose(p.g, d.g, atol=1e-13)
        np.testing.assert_allclose(p.Q, d.Q, atol=1e-13 * float(np.abs(d.Q).max()))


def test_lin_key_quantises_the_mean_velocity_heading_and_spread() -> None:
    S = np.diag([1e-4, 4e-4, 1e-4, 1.0, 1.0, 1e-2])
    e = np.array([0.0101, -0.002, 0.004, 5.0, -3.0, 0.05])
    k = np.array(TrimDesign.lin_key(e, S))
    np.testing.assert_array_equal(k, [10, -2, 2, 25, 5, 10, 2])  # cells 1 mm/s, 2 mrad/s, 2 mrad; sd 2 mm/s, 5 mrad/s
    # the position error does not enter (f is linear in p_e), nor do off-diagonal covariances
    e2 = e.copy()
    e2[3:5] = [-40.0, 7.0]
    S2 = S.copy()
    S2[0, 3] = S2[3, 0] = 0.003
    assert TrimDesign.lin_key(e2, S2) == TrimDesign.lin_key(e, S)


# ----------------------------------------------------------------------------------------------
# Discrete.then
# ----------------------------------------------------------------------------------------------


def _random_piece(rng: np.random.Generator, h: float) -> Discrete:
    n = 6
    A = rng.normal(0.0, 0.3, size=(n, n)) - 0.5 * np.eye(n)
    c = rng.normal(size=n)
    L = rng.normal(size=(n, 3))
    return van_loan(A, c, L @ L.T, h)


def test_then_is_associative_and_applies_the_pieces_in_order() -> None:
    rng = np.random.default_rng(42)
    p1, p2, p3 = (_random_piece(rng, h) for h in (0.3, 1.1, 0.7))
    left = p1.then(p2).then(p3)
    right = p1.then(p2.then(p3))
    assert left.h == pytest.approx(right.h) == pytest.approx(2.1)
    for a, b in ((left.Phi, right.Phi), (left.g, right.g), (left.Q, right.Q)):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * float(np.abs(b).max()))
    # applying the composition equals applying the pieces one after another
    e0 = rng.normal(size=6)
    M = rng.normal(size=(6, 6))
    S0 = M @ M.T
    e, S = e0, S0
    for p in (p1, p2, p3):
        e, S = p.Phi @ e + p.g, p.Phi @ S @ p.Phi.T + p.Q
    np.testing.assert_allclose(left.Phi @ e0 + left.g, e, rtol=1e-12, atol=1e-12 * float(np.abs(e).max()))
    np.testing.assert_allclose(left.Phi @ S0 @ left.Phi.T + left.Q, S, rtol=1e-12, atol=1e-12 * float(np.abs(S).max()))
    np.testing.assert_array_equal(left.Q, left.Q.T)
    # and the order matters: p2 after p1 is not p1 after p2
    assert np.abs(p2.then(p1).Phi - p1.then(p2).Phi).max() > 1e-3


def test_then_of_the_same_model_equals_the_longer_piece(lib: TrimLibrary) -> None:
    A, c, GWG = _affine_trim(lib["c"])
    two = van_loan(A, c, GWG, 1.5).then(van_loan(A, c, GWG, 2.0))
    one = van_loan(A, c, GWG, 3.5)
    assert rel_err(two.Phi, one.Phi) < 1e-12
    assert rel_err(two.g, one.g) < 1e-12
    assert rel_err(two.Q, one.Q) < 1e-12


def test_a_single_20_s_van_loan_piece_is_not_accurate_which_is_why_spans_are_composed(lib: TrimLibrary) -> None:
    """analytic-risk.md 2.6 numerics: one exponential over 20 s loses ~1e-3 of Q (measured 9e-4 on trim a)."""
    trim = lib["a"]
    _, _, Q = moments_ode(trim.A, trim.c, trim.GWG, 20.0)
    assert rel_err(van_loan(trim.A, trim.c, trim.GWG, 20.0).Q, Q) > 1e-5
    assert rel_err(trim.discrete(20.0).Q, Q) < 1e-9
