"""Conditioning on obstacles (analytic-risk.md 4.5-4.6): exact Gaussian truncation on a wall mapped back
to the 6-D error (checked by Monte Carlo), only along the tested direction; a mean inside an obstacle,
a deterministic position, leaving the bounds (a half-plane test like a wall), a moving obstacle at
the sample time, two walls one after the other, open water, and a corner against its tangent half-plane."""

from __future__ import annotations

import math

import numpy as np
import pytest
from _core_helpers import open_world, wall_world
from _core_helpers import random_cov as _random_cov

from planner.risk import condition_on_obstacles, truncate_gaussian
from planner.trims import TrimLibrary
from planner.world import Goal, MovingObstacle, Pose, World

# ----------------------------------------------------------------------------------------------
# 4.5 conditioning the 6-D error on one obstacle: exact truncation, checked by Monte Carlo
# ----------------------------------------------------------------------------------------------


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

