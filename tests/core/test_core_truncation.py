"""Gaussian tail probabilities of the analytic risk (analytic-risk.md 4.4): truncated-normal moments
against scipy's truncnorm, the extreme tails, a deterministic position, the paper's Fig. 4 case (and the
OCR'd variant of eq (10) that would be wrong), and the bivariate normal CDF used at corners against scipy."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from planner.risk import truncate_gaussian

# ----------------------------------------------------------------------------------------------
# 4.4 truncated-normal moments
# ----------------------------------------------------------------------------------------------

ALPHAS = [-30.0, -20.0, -8.0, -3.0, -1.0, -0.1, 0.0, 0.5, 0.982, 2.0, 5.0, 8.0, 12.0, 30.0]


@pytest.mark.parametrize("alpha", ALPHAS)
@pytest.mark.parametrize(("ybar", "Sy"), [(0.0, 1.0), (0.3, 0.04), (-2.0, 1e-6), (5.0, 9.0), (-0.01, 1e-10)])
def test_truncated_moments_match_scipy_truncnorm(alpha: float, ybar: float, Sy: float) -> None:
    s = math.sqrt(Sy)
    d = ybar + alpha * s
    p_hit, mean, var = truncate_gaussian(ybar, Sy, d)
    ref = stats.truncnorm(-np.inf, alpha, loc=ybar, scale=s)
    m_ref, v_ref = (float(x) for x in ref.stats(moments="mv"))
    p_ref = float(stats.norm.sf(alpha))
    assert all(math.isfinite(x) for x in (p_hit, mean, var))
    assert p_hit == pytest.approx(p_ref, rel=1e-10, abs=1e-300)
    assert abs(mean - m_ref) <= 1e-10 * s
    # variance to 1e-10 of the prior variance; relative to the (tiny) truncated variance the deep tail is
    # only good to ~1e-7 (1 - alpha lam - lam^2 cancels 900-sized terms at alpha = -30): harmless, P = 1 there
    assert abs(var - v_ref) <= 1e-10 * Sy
    assert abs(var - v_ref) <= 1e-6 * v_ref
    assert mean <= d and 0.0 <= var <= Sy


@pytest.mark.parametrize("alpha", [-1e3, -200.0, -40.0, 40.0, 200.0, 1e3, 1e6])
def test_extreme_tails_stay_finite_and_inside_the_bounds(alpha: float) -> None:
    ybar, Sy = 0.2, 0.01
    d = ybar + alpha * 0.1
    p_hit, mean, var = truncate_gaussian(ybar, Sy, d)
    assert all(math.isfinite(x) for x in (p_hit, mean, var))
    assert 0.0 <= p_hit <= 1.0 and 0.0 <= var <= Sy and mean <= d
    if alpha < 0:
        assert p_hit == 1.0
        # survivors pile up just below d: E[d - y] ~ sigma / |alpha|
        assert 0.0 <= (d - mean) / 0.1 <= 1.01 / abs(alpha)
    else:
        assert p_hit < 1e-300 or p_hit == pytest.approx(stats.norm.sf(alpha), rel=1e-10)
        assert mean == pytest.approx(ybar, abs=1e-12) and var == pytest.approx(Sy, rel=1e-12)


@pytest.mark.parametrize("Sy", [0.0, 1e-16, 1e-14])
def test_a_deterministic_position_is_a_step_function(Sy: float) -> None:
    assert truncate_gaussian(0.5, Sy, 0.4) == (1.0, 0.5, Sy)
    assert truncate_gaussian(0.4, Sy, 0.4) == (1.0, 0.4, Sy)     # touching counts as a hit
    assert truncate_gaussian(0.3, Sy, 0.4) == (0.0, 0.3, Sy)


def test_the_fig4_case() -> None:
    """analytic-risk.md 4.4: ybar = 0, sd = 0.1018, d = 0.1: P = 16.3 %, mean+ -0.0300, sd+ 0.0805,
    and the moment-matched Gaussian still has 5.3 % of its mass beyond d."""
    p_hit, mean, var = truncate_gaussian(0.0, 0.1018**2, 0.1)
    assert p_hit == pytest.approx(0.163, abs=5e-4)
    assert mean == pytest.approx(-0.0300, abs=1e-4)               # -0.02995
    assert math.sqrt(var) == pytest.approx(0.0805, abs=1e-4)      # 0.080445: the note rounds up
    # pinned to 1e-6 (scipy.stats.truncnorm gives the same digits)
    assert (p_hit, mean, math.sqrt(var)) == pytest.approx((0.162972, -0.029949, 0.080445), abs=1e-6)
    assert stats.norm.sf((0.1 - mean) / math.sqrt(var)) == pytest.approx(0.053, abs=5e-4)


def test_the_literal_ocr_variant_would_be_wrong() -> None:
    """The OCR'd eq (10) with '(1 + P)' gives a different variance: we do not use it."""
    ybar, Sy, d = 0.0, 0.1018**2, 0.1
    P, _, var = truncate_gaussian(ybar, Sy, d)
    pd = stats.norm.pdf(d, ybar, math.sqrt(Sy))
    mean_ocr = ybar - Sy * pd / (1 + P)
    var_ocr = ((Sy + ybar**2) * (1 + P) - Sy * (d + ybar) * pd) / (1 + P) - mean_ocr**2
    assert abs(var_ocr - var) > 1e-3


@pytest.mark.parametrize(("h", "k", "rho"), [(0.0, 0.0, 0.5), (1.0, -0.5, -0.7), (-2.0, 1.5, 0.95), (0.3, 0.2, -0.98),
                                             (2.0, 2.0, 0.3), (-1.0, -1.0, 0.0), (3.0, -3.0, 0.6)])
def test_the_bivariate_normal_cdf_matches_scipy(h: float, k: float, rho: float) -> None:
    from scipy.stats import multivariate_normal

    from planner.risk import bvn_cdf

    exact = multivariate_normal(mean=[0.0, 0.0], cov=[[1.0, rho], [rho, 1.0]]).cdf([h, k])
    assert bvn_cdf(h, k, rho) == pytest.approx(exact, abs=1e-7)

