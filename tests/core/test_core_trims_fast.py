"""The scalar per-cell path of TrimDesign.piece (stat_linearize_point, VesselModel.expected_point,
expected_abs_moments, scipy's Pade steps without expm's checks) against the vectorised functions it stands in
for: equal to rounding (1e-12 relative), and the exponential bit for bit."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner.discretize import van_loan
from planner.model import VesselModel, expected_abs_moments, expected_abs_slope, expected_abs_square
from planner.trims import GRID, TrimDesign, TrimLibrary, stat_linearize, stat_linearize_point

LETTERS = list(GRID)
RTOL = 1e-12


def rel_err(x: np.ndarray, ref: np.ndarray) -> float:
    """max |x - ref| over max |ref|: the relative error of the array as a whole."""
    return float(np.abs(x - ref).max()) / max(1e-300, float(np.abs(ref).max()))


def _cells(trim: TrimDesign, n: int, seed: int) -> list[tuple[int, ...]]:
    """Grid cells of lin_key around the trim's steady state, some with zero or tiny spread."""
    rng = np.random.default_rng(seed)
    keys = []
    for k in range(n):
        ebar = trim.e_off + rng.normal(0.0, [0.05, 0.03, 0.08, 0.5, 0.5, 0.4])
        sd = np.abs(rng.normal(0.0, [0.03, 0.02, 0.05]))
        if k % 5 == 0:
            sd[:] = 0.0
        elif k % 5 == 1:
            sd[k % 3] = 0.0
        keys.append(TrimDesign.lin_key(ebar, np.diag(np.concatenate([sd * sd, np.ones(3)]))))
    return keys


def _cell_point(key: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    """(e_lin, sd_nu) of a cell, as TrimDesign.piece computed them with numpy."""
    cell = np.asarray(key, dtype=float) / np.array([1e3, 1e3, 500.0, 500.0, 500.0, 500.0, 200.0])
    e_lin = np.zeros(6)
    e_lin[0:3] = cell[0:3]
    e_lin[5] = cell[3]
    return e_lin, cell[4:7]


def test_expected_abs_moments_match_the_vectorised_square_and_slope() -> None:
    rng = np.random.default_rng(3)
    mu = rng.normal(0.0, 0.3, 600)
    sd = np.abs(rng.normal(0.0, 0.2, 600))
    sd[::7] = 0.0
    sd[1::7] = 1e-13                    # below the 1e-12 switch: the deterministic branch
    sd[2::7] = 2e-12                    # just above it: z large, erf = 1
    mu[3::7] = 0.0
    for k in range(0, 600, 3):
        sq, sl = expected_abs_moments(tuple(mu[k:k + 3]), tuple(sd[k:k + 3]))
        ref_sq = expected_abs_square(mu[k:k + 3], sd[k:k + 3])
        ref_sl = expected_abs_slope(mu[k:k + 3], sd[k:k + 3])
        np.testing.assert_allclose(sq, ref_sq, rtol=RTOL, atol=1e-300)
        np.testing.assert_allclose(sl, ref_sl, rtol=RTOL, atol=1e-300)
        zero = sd[k:k + 3] <= 1e-12
        np.testing.assert_array_equal(np.array(sq)[zero], ref_sq[zero])   # same formula, no rounding
        np.testing.assert_array_equal(np.array(sl)[zero], ref_sl[zero])


def test_expected_point_matches_forces_and_jac_nu_expected(model: VesselModel) -> None:
    rng = np.random.default_rng(5)
    for k in range(300):
        nu = rng.normal(0.0, [0.2, 0.08, 0.25])
        sd = np.abs(rng.normal(0.0, [0.03, 0.02, 0.05])) if k % 4 else np.zeros(3)
        F, J = model.expected_point(*nu.tolist(), *sd.tolist())
        assert rel_err(np.array(F), model.forces_expected(nu, sd)) < RTOL
        assert rel_err(np.array(J), model.jac_nu_expected(nu, sd)) < RTOL


@pytest.mark.parametrize("letter", LETTERS)
def test_stat_linearize_point_matches_stat_linearize(lib: TrimLibrary, letter: str) -> None:
    trim = lib[letter]
    rng = np.random.default_rng(ord(letter))
    for key in _cells(trim, 120, ord(letter)):
        e_lin, sd = _cell_point(key)
        if key[0] % 2:                  # off the cells' p_e = 0 too: the general affine model
            e_lin[3:5] = rng.normal(0.0, 0.5, 2)
        A0, c0 = stat_linearize(lib.model, trim, e_lin, sd)
        A1, c1 = stat_linearize_point(lib.model, trim, tuple(e_lin.tolist()), tuple(sd.tolist()))
        assert rel_err(np.array(A1), A0) < RTOL
        # c = f - A e cancels: relative to the terms it is the difference of
        scale = float(np.abs(A0).max()) * float(np.abs(e_lin).max()) + float(np.abs(c0).max())
        assert float(np.abs(np.array(c1) - c0).max()) < RTOL * scale


@pytest.mark.parametrize("letter", LETTERS)
def test_piece_is_van_loan_of_stat_linearize(lib: TrimLibrary, letter: str) -> None:
    """Against the code path it replaced; with the same (A, c) the exponential is van_loan's bit for bit
    (h up to 5 s: scipy's scaling and squaring too)."""
    fresh = TrimLibrary(lib.cfg)
    trim = fresh[letter]
    for i, key in enumerate(_cells(trim, 40, 100 + ord(letter))):
        h = (0.02, 0.1, 0.25, 1.0, 2.5, 5.0)[i % 6]
        d = trim.piece(fresh.model, key, h)
        e_lin, sd = _cell_point(key)
        ref = van_loan(*stat_linearize(fresh.model, trim, e_lin, sd), trim.GWG, h)
        assert d.h == h
        assert rel_err(d.Phi, ref.Phi) < RTOL
        assert rel_err(d.g, ref.g) < RTOL
        # Van Loan's Q = Phi F12 cancels e^{-A h} against e^{A h}: over 5 s a 1-ulp change of A moves it by
        # up to 7e-11 (2.5 s: 1e-13), so past 1 s compare to that conditioning, not to 1e-12
        assert rel_err(d.Q, ref.Q) < (RTOL if h <= 1.0 else 1e-10)
        np.testing.assert_array_equal(d.Q, d.Q.T)
        A, c = stat_linearize_point(fresh.model, trim, tuple(e_lin.tolist()), tuple(sd.tolist()))
        same = van_loan(np.array(A), np.array(c), trim.GWG, h)
        for x, y in ((d.Phi, same.Phi), (d.g, same.g), (d.Q, same.Q)):
            np.testing.assert_array_equal(x, y)
        assert d.Phi.strides == same.Phi.strides    # the same layout, so the same BLAS calls downstream
        assert trim.piece(fresh.model, key, h) is d  # cached
        assert trim.piece(fresh.model, key, h + 1e-8) is d


def test_a_cell_keeps_one_model_for_pieces_of_every_length(lib: TrimLibrary) -> None:
    fresh = TrimLibrary(lib.cfg)
    trim = fresh["a"]
    key = _cells(trim, 3, 1)[2]
    half = trim.piece(fresh.model, key, 0.125)
    whole = trim.piece(fresh.model, key, 0.25)
    assert len(trim._models) == 1 and len(trim._pieces) == 2
    # over twice the time the transition is the square of the half one (same model)
    assert rel_err(whole.Phi, half.Phi @ half.Phi) < 1e-13
    assert math.isclose(float(np.abs(half.then(half).Q - whole.Q).max()), 0.0, abs_tol=1e-13 * np.abs(whole.Q).max())


def test_a_piece_longer_than_h_max_is_composed_of_equal_pieces(lib: TrimLibrary) -> None:
    """Past h_max one exponential loses accuracy (Van Loan's Q cancels e^{-A h} against e^{A h}); the
    piece is then composed of ceil(h / h_max) equal pieces, as discrete() composes the trim's own."""
    fresh = TrimLibrary(lib.cfg)
    trim = fresh["c"]
    key = _cells(trim, 2, 5)[1]
    h = 2.5 * trim.h_max
    long = trim.piece(fresh.model, key, h)
    third = trim.piece(fresh.model, key, h / 3)
    ref = third.then(third).then(third)
    assert long.h == pytest.approx(h)
    for x, y in ((long.Phi, ref.Phi), (long.g, ref.g), (long.Q, ref.Q)):
        np.testing.assert_array_equal(x, y)
    # and it is the same model's transition over the whole time (one exponential of the cell's M)
    e_lin, sd = _cell_point(key)
    A, c = stat_linearize_point(fresh.model, trim, tuple(e_lin.tolist()), tuple(sd.tolist()))
    assert rel_err(long.Phi, van_loan(np.array(A), np.array(c), trim.GWG, h).Phi) < 1e-9
    assert trim.piece(fresh.model, key, h) is long


def test_the_piece_caches_are_bounded_and_keep_caching_when_full(lib: TrimLibrary, monkeypatch: pytest.MonkeyPatch) -> None:
    """A long mission keeps visiting new cells: the caches empty when full (memory bounded) instead of
    freezing (every later miss recomputed), and an emptied cache serves the same pieces again."""
    import planner.trims as trims_mod

    monkeypatch.setattr(trims_mod, "MAX_PIECES", 8)
    monkeypatch.setattr(trims_mod, "MAX_CELL_MODELS", 5)
    trim = lib["a"]
    trim._pieces.clear()
    trim._models.clear()
    keys = _cells(trim, 12, seed=3)
    first = [trim.piece(lib.model, k, 0.5) for k in keys]
    assert 0 < len(trim._pieces) <= 8 and 0 < len(trim._models) <= 5
    assert trim.piece(lib.model, keys[-1], 0.5) is first[-1]          # the newest is still cached
    again = trim.piece(lib.model, keys[0], 0.5)                        # evicted: computed anew, same values
    assert again is not first[0]
    np.testing.assert_array_equal(again.Phi, first[0].Phi)
    np.testing.assert_array_equal(again.Q, first[0].Q)


def test_the_private_pade_path_is_checked_at_import_and_the_public_expm_stands_in(
        lib: TrimLibrary, monkeypatch: pytest.MonkeyPatch) -> None:
    """On this scipy the import-time check accepts the private Pade steps; without them (FAST_EXPM off, as
    after a scipy whose private functions changed) a piece comes from scipy.linalg.expm, equal to rounding."""
    import planner.discretize as disc

    assert disc.FAST_EXPM and disc._fast_expm_works()
    trim = lib["c"]
    key = _cells(trim, 3, seed=11)[2]
    M1 = trim._models.get(key)
    if M1 is None:
        trim.piece(lib.model, key, 0.5)
        M1 = trim._models[key]
    fast = disc.van_loan_exp(M1, 0.75)
    monkeypatch.setattr(disc, "FAST_EXPM", False)
    slow = disc.van_loan_exp(M1, 0.75)
    assert rel_err(slow.Phi, fast.Phi) < RTOL and rel_err(slow.g, fast.g) < RTOL and rel_err(slow.Q, fast.Q) < RTOL
