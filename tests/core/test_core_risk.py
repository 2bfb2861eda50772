"""Analytic risk (analytic-risk.md 3-4): truncated-normal moments, exact Gaussian conditioning on an
obstacle mapped back to the 6-D error, and the termination transform."""

from __future__ import annotations

import math

import numpy as np
import pytest
from _core_helpers import open_world, wall_world
from scipy import stats

from planner.maneuvers import CROSSING, HEADING, Maneuver, make_trim
from planner.risk import condition_on_obstacles, terminate, truncate_gaussian
from planner.trims import TrimLibrary, error_jacobian, error_rhs
from planner.world import Goal, MovingObstacle, Pose, World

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


# ----------------------------------------------------------------------------------------------
# 4.5 conditioning the 6-D error on one obstacle: exact truncation, checked by Monte Carlo
# ----------------------------------------------------------------------------------------------


def _random_cov(rng: np.random.Generator, sd: np.ndarray) -> np.ndarray:
    L = rng.normal(size=(6, 6))
    C = L @ L.T + 0.5 * np.eye(6)
    D = np.sqrt(np.diag(C))
    corr = C / np.outer(D, D)
    return corr * np.outer(sd, sd)


def _mc_truncated(ebar: np.ndarray, Sigma: np.ndarray, keep, n: int, seed: int) -> tuple[float, np.ndarray, np.ndarray, int]:  # noqa: ANN001
    """Survival fraction, mean and covariance of N(ebar, Sigma) samples with keep(e) true."""
    rng = np.random.default_rng(seed)
    L = np.linalg.cholesky(Sigma)
    s1 = np.zeros(6)
    s2 = np.zeros((6, 6))
    kept = 0
    chunk = 250_000
    for _ in range(n // chunk):
        e = ebar + rng.standard_normal((chunk, 6)) @ L.T
        e = e[keep(e)]
        kept += len(e)
        s1 += e.sum(axis=0)
        s2 += e.T @ e
    mean = s1 / kept
    cov = s2 / kept - np.outer(mean, mean)
    return kept / (n // chunk * chunk), mean, cov, kept


WALL_CASES = [
    # (psi of the reference, cross-track offset of the mean, distance of the wall, footprint radius)
    (0.7, 0.02, 0.12, 0.0),
    (0.0, -0.03, 0.05, 0.1),
    (-2.0, 0.0, 0.08, 0.15),
    (math.pi / 2, 0.05, 0.02, 0.2),
]


@pytest.mark.parametrize(("psi", "offset", "gap", "radius"), WALL_CASES)
def test_conditioning_on_a_wall_is_the_exact_truncated_gaussian(psi: float, offset: float, gap: float,
                                                                 radius: float) -> None:
    rng = np.random.default_rng(int(1000 * (psi + 3)))
    sd = np.array([0.02, 0.015, 0.03, 0.08, 0.1, 0.12])
    Sigma = _random_cov(rng, sd)
    ebar = np.array([0.01, -0.02, 0.005, -0.05, offset, 0.03])
    ref = np.array([1.0, -2.0, psi])
    c, s = math.cos(psi), math.sin(psi)
    y_mean = ref[1] + s * ebar[3] + c * ebar[4]                 # global east of the mean position
    y_wall = y_mean + radius + gap
    world = wall_world(y_wall, radius)
    e_new, S_new, surv = condition_on_obstacles(world, 0.0, ref, ebar, Sigma)

    def keep(e: np.ndarray) -> np.ndarray:
        return ref[1] + s * e[:, 3] + c * e[:, 4] < y_wall - radius

    N = 1_000_000
    frac, m_mc, C_mc, kept = _mc_truncated(ebar, Sigma, keep, N, seed=5)
    p = 1.0 - frac
    assert 0.05 < p < 0.7                                       # a real test: the wall matters
    assert abs(surv - frac) < 5.0 * math.sqrt(p * (1 - p) / N)
    sd_new = np.sqrt(np.diag(C_mc))
    np.testing.assert_array_less(np.abs(e_new - m_mc), 5.0 * sd_new / math.sqrt(kept) + 1e-12)
    assert np.all(np.abs(e_new - m_mc) < 3e-3 * sd)
    np.testing.assert_allclose(S_new, C_mc, rtol=0, atol=0.01 * float(np.outer(sd, sd).max()))
    assert np.all(np.abs(S_new - C_mc) <= 0.02 * np.outer(sd_new, sd_new) + 1e-12)
    np.testing.assert_array_equal(S_new, S_new.T)
    assert np.linalg.eigvalsh(S_new).min() > 0.0


def test_conditioning_shrinks_only_along_the_tested_direction() -> None:
    """Sigma+ = Sigma + k k' (Sigma_y+ - Sigma_y): components uncorrelated with y are untouched."""
    Sigma = np.diag([1e-4, 2e-4, 3e-4, 0.01, 0.01, 0.02])
    Sigma[1, 4] = Sigma[4, 1] = 0.5 * math.sqrt(2e-4 * 0.01)
    ebar = np.zeros(6)
    world = wall_world(0.15)                                    # wall north of ... east at y = 0.15
    e_new, S_new, surv = condition_on_obstacles(world, 0.0, np.array([0.0, 0.0, 0.0]), ebar, Sigma)
    P, y_new, Sy_new = truncate_gaussian(0.0, 0.01, 0.15)
    assert surv == pytest.approx(1.0 - P, rel=1e-14)
    assert e_new[4] == pytest.approx(y_new, rel=1e-14)
    assert S_new[4, 4] == pytest.approx(Sy_new, rel=1e-14)
    for i in (0, 2, 3, 5):
        assert e_new[i] == 0.0
        np.testing.assert_array_equal(S_new[i, [0, 2, 3, 5]], Sigma[i, [0, 2, 3, 5]])
    k = Sigma[:, 4] / 0.01
    assert e_new[1] == pytest.approx(k[1] * y_new, rel=1e-13)
    assert S_new[1, 1] == pytest.approx(Sigma[1, 1] + k[1] ** 2 * (Sy_new - 0.01), rel=1e-13)


def test_a_mean_inside_an_obstacle_has_zero_survival() -> None:
    world = wall_world(0.1, radius=0.15)
    Sigma = np.diag([1e-4] * 3 + [0.01, 0.01, 0.01])
    for y in (0.2, 0.0, -0.04):                                 # inside the polygon / inside its C-space rim
        ebar = np.array([0, 0, 0, 0.0, y, 0])
        e_new, S_new, surv = condition_on_obstacles(world, 0.0, np.zeros(3), ebar, Sigma)
        assert surv == 0.0
        assert e_new is ebar and S_new is Sigma
    # just outside the rim: a positive, small survival ... and far away: certain survival
    _, _, surv = condition_on_obstacles(world, 0.0, np.zeros(3), np.array([0, 0, 0, 0, -0.06, 0.0]), Sigma)
    assert 0.0 < surv < 0.6
    _, _, surv = condition_on_obstacles(world, 0.0, np.zeros(3), np.array([0, 0, 0, 0, -5.0, 0.0]), Sigma)
    assert surv == 1.0


def test_a_deterministic_position_is_handled() -> None:
    world = wall_world(0.3, radius=0.1)
    Sigma = np.zeros((6, 6))
    e_new, S_new, surv = condition_on_obstacles(world, 0.0, np.zeros(3), np.zeros(6), Sigma)
    assert surv == 1.0 and np.all(e_new == 0.0) and np.all(S_new == 0.0)
    _, _, surv = condition_on_obstacles(world, 0.0, np.zeros(3), np.array([0, 0, 0, 0, 0.25, 0.0]), Sigma)
    assert surv == 0.0
    # spread only along the wall (Sigma_y = 0 along n): no test, no NaN
    Sigma_x = np.zeros((6, 6))
    Sigma_x[3, 3] = 0.04
    Sigma_x[0, 0] = 1e-4
    e_new, S_new, surv = condition_on_obstacles(world, 0.0, np.zeros(3), np.zeros(6), Sigma_x)
    assert surv == 1.0 and np.all(np.isfinite(e_new)) and np.array_equal(S_new, Sigma_x)


def _bounded_world(radius: float = 0.1) -> World:
    box = np.array([[-1.0, -1.0], [3.0, -1.0], [3.0, 1.0], [-1.0, 1.0]])
    return World("box", Pose(0, 0, 0), Goal(2, 0, 0.2), (), box, (), radius)


def test_leaving_the_bounds_has_zero_survival() -> None:
    world = _bounded_world()
    Sigma = np.diag([1e-4] * 3 + [0.01, 0.01, 0.01])
    for x, y in ((4.0, 0.0), (0.0, 1.2), (-0.95, 0.0), (2.95, 0.95)):
        _, _, surv = condition_on_obstacles(world, 0.0, np.array([x, y, 0.3]), np.zeros(6), Sigma)
        assert surv == 0.0, (x, y)
    _, _, surv = condition_on_obstacles(world, 0.0, np.array([1.0, 0.0, 0.3]), np.zeros(6), Sigma)
    assert surv == 1.0


def test_the_bound_is_a_half_plane_test_like_a_wall() -> None:
    """Near the north edge of the bounds the conditioning equals that on a wall at the same place."""
    radius = 0.1
    bworld = _bounded_world(radius)
    wworld = wall_world(1.0, radius)
    Sigma = _random_cov(np.random.default_rng(3), np.array([0.02, 0.02, 0.03, 0.08, 0.1, 0.1]))
    ebar = np.array([0.0, 0.01, 0.0, 0.02, -0.03, 0.05])
    ref = np.array([0.5, 0.8, 0.4])
    a = condition_on_obstacles(bworld, 0.0, ref, ebar, Sigma)
    b = condition_on_obstacles(wworld, 0.0, ref, ebar, Sigma)
    assert 0.05 < 1 - a[2] < 0.95
    assert a[2] == pytest.approx(b[2], rel=1e-12)
    np.testing.assert_allclose(a[0], b[0], atol=1e-14)
    np.testing.assert_allclose(a[1], b[1], atol=1e-14)


def test_a_moving_obstacle_is_tested_where_it_is_at_the_sample_time() -> None:
    poly = np.array([[-20.0, 0.5], [20.0, 0.5], [20.0, 5.0], [-20.0, 5.0]])
    moving = World("m", Pose(0, 0, 0), Goal(9, 0, 1), (), None, (MovingObstacle(poly, (0.0, -0.1)),), 0.05)
    Sigma = np.diag([1e-4] * 3 + [0.01, 0.02, 0.01])
    for t in (0.0, 2.0, 3.0):
        static = wall_world(0.5 - 0.1 * (10.0 + t), 0.05)
        a = condition_on_obstacles(moving, 10.0 + t, np.array([0.0, -1.0, 0.0]), np.zeros(6), Sigma)
        b = condition_on_obstacles(static, 0.0, np.array([0.0, -1.0, 0.0]), np.zeros(6), Sigma)
        assert a[2] == pytest.approx(b[2], rel=1e-12, abs=1e-300), t
    # t_abs is on the moving-obstacle clock: 10 s later the wall has come 1 m closer
    assert condition_on_obstacles(moving, 10.0, np.array([0.0, -1.0, 0.0]), np.zeros(6), Sigma)[2] < 1.0
    assert condition_on_obstacles(moving, 0.0, np.array([0.0, -1.0, 0.0]), np.zeros(6), Sigma)[2] == 1.0


def test_two_walls_are_conditioned_one_after_the_other_nearest_first() -> None:
    """Sequential conditioning (4.6): the far wall is tested on the statistics left by the near one."""
    near = np.array([[-10.0, 0.2], [10.0, 0.2], [10.0, 3.0], [-10.0, 3.0]])
    far = np.array([[-10.0, -0.3], [10.0, -0.3], [10.0, -3.0], [-10.0, -3.0]])
    world = World("corridor", Pose(0, 0, 0), Goal(9, 0, 1), (near, far), None, (), 0.0)
    Sigma = np.diag([1e-4] * 3 + [0.01, 0.02, 0.01])
    e, S, surv = condition_on_obstacles(world, 0.0, np.zeros(3), np.zeros(6), Sigma)
    P1, y1, S1 = truncate_gaussian(0.0, 0.02, 0.2)
    P2, _, S2 = truncate_gaussian(-y1, S1, 0.3)                 # the far wall looks along -y
    assert surv == pytest.approx((1 - P1) * (1 - P2), rel=1e-12)
    assert S[4, 4] == pytest.approx(S2, rel=1e-12)


def test_no_obstacles_means_certain_survival() -> None:
    Sigma = np.eye(6)
    e, S, surv = condition_on_obstacles(open_world(), 0.0, np.zeros(3), np.ones(6), Sigma)
    assert surv == 1.0 and np.array_equal(e, np.ones(6)) and np.array_equal(S, Sigma)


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


# ----------------------------------------------------------------------------------------------
# initial state and whole-plan evaluation
# ----------------------------------------------------------------------------------------------


def test_the_initial_velocity_becomes_the_first_velocity_error(lib: TrimLibrary) -> None:
    from planner.risk import evaluate_plan, initial_state, propagate_maneuver

    nu0 = np.array([0.1, 0.02, -0.01])
    s0 = initial_state(nu0, np.array([0.01, -0.02, 0.03]), np.eye(6) * 1e-4)
    assert s0.t_s == 0.0 and s0.surv == 1.0 and s0.p_hit == 0.0
    np.testing.assert_array_equal(s0.ebar, [0, 0, 0, 0.01, -0.02, 0.03])
    m = make_trim(lib["b"], Pose(0.0, 0.0, 0.0), 5.0)
    samples: list = []
    s1 = propagate_maneuver(lib, open_world(), s0, m, 1.0, samples=samples)
    np.testing.assert_allclose(samples[0].ebar[0:3], nu0 - lib["b"].nu_r, atol=1e-15)   # the jump of 2.7
    np.testing.assert_allclose(samples[0].ebar[3:6], [0.01, -0.02, 0.03], atol=0)
    # a sample at the start, then one at each interval's test (open water: every grid point ties, the first one
    # at least dt_obs / 2 after the previous test wins), the last one at the end
    assert [round(s.t_s, 9) for s in samples] == [0.0, 0.25, 1.25, 2.25, 3.25, 5.0]
    assert s1.t_s == 5.0 and np.array_equal(s1.nu_ref, lib["b"].nu_r) and s1.surv == 1.0
    # the closed loop pulls the velocity error back towards zero
    assert np.abs(s1.ebar[0:3]).max() < 0.3 * np.abs(nu0 - lib["b"].nu_r).max()
    # evaluate_plan chains the same propagation
    m2 = make_trim(lib["a"], m.end, 5.0)
    s2 = propagate_maneuver(lib, open_world(), s1, m2, 1.0)
    risk = evaluate_plan(lib, open_world(), [m, m2], 1.0, start=s0)
    np.testing.assert_allclose(risk.final.ebar, s2.ebar, atol=1e-15)
    np.testing.assert_allclose(risk.final.Sigma, s2.Sigma, atol=1e-15)
    assert risk.duration_s == 10.0 and risk.p_hit == 0.0 and risk.cost_s == 10.0
    assert len(risk.samples) == 12


@pytest.mark.parametrize(("h", "k", "rho"), [(0.0, 0.0, 0.5), (1.0, -0.5, -0.7), (-2.0, 1.5, 0.95), (0.3, 0.2, -0.98),
                                             (2.0, 2.0, 0.3), (-1.0, -1.0, 0.0), (3.0, -3.0, 0.6)])
def test_the_bivariate_normal_cdf_matches_scipy(h: float, k: float, rho: float) -> None:
    from scipy.stats import multivariate_normal

    from planner.risk import bvn_cdf

    exact = multivariate_normal(mean=[0.0, 0.0], cov=[[1.0, rho], [rho, 1.0]]).cdf([h, k])
    assert bvn_cdf(h, k, rho) == pytest.approx(exact, abs=1e-7)


def test_a_corner_is_less_likely_to_be_hit_than_its_tangent_half_plane(lib: TrimLibrary) -> None:
    """Passing a square's corner diagonally: the wedge probability is below the half-plane one."""
    from planner.risk import condition_on_obstacles
    from planner.world import Goal, Pose, World

    sq = np.array([[1.0, 0.3], [1.6, 0.3], [1.6, 0.9], [1.0, 0.9]])
    world = World("corner", Pose(0.0, 0.0, 0.0), Goal(5.0, 0.0, 0.2), (sq,), None, (), 0.15)
    wall = np.array([[-5.0, 0.3], [5.0, 0.3], [5.0, 0.9], [-5.0, 0.9]])   # same face, no corner nearby
    flat = World("flat", Pose(0.0, 0.0, 0.0), Goal(5.0, 0.0, 0.2), (wall,), None, (), 0.15)
    Sigma = np.diag([1e-4, 1e-4, 1e-4, 4e-3, 4e-3, 1e-3])
    ref = np.array([0.9, 0.0, 0.0])           # just before the corner (1.0, 0.3): nearest point is the vertex
    _, _, s_corner = condition_on_obstacles(world, 0.0, ref, np.zeros(6), Sigma)
    _, _, s_flat = condition_on_obstacles(flat, 0.0, np.array([1.3, 0.0, 0.0]), np.zeros(6), Sigma)
    assert 0.0 < 1.0 - s_corner < 1.0 - s_flat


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
