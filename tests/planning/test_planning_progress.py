"""The progress bound (planner.progress): no sequence of trims closes on a point faster than U for long.

The most progress any switching of the trims can make in a fixed direction over a horizon is found by
dynamic programming over the heading (the trims' progress integrated exactly over each step); the
lemma's U T + slack must cover it, and the slack must be needed (plain U T is beaten)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.heuristic import Heuristic
from planner.progress import progress_bound
from planner.trims import TrimLibrary
from planner.world import Goal, Pose, World


def best_progress(nus: np.ndarray, horizon_s: float, dt: float = 0.05, cells: int = 1440) -> np.ndarray:
    """Max over trim switchings (every dt) of the progress along a fixed direction after horizon_s, per
    start heading offset delta on a grid of `cells` (linear interpolation in delta, periodic)."""
    delta = np.arange(cells) * (2.0 * math.pi / cells)
    V = np.zeros(cells)
    gains, targets = [], []
    for u, v, r in nus:
        if abs(r) > 1e-12:
            end = delta + r * dt
            gain = (u * (np.sin(end) - np.sin(delta)) + v * (np.cos(end) - np.cos(delta))) / r
        else:
            end = delta.copy()
            gain = (u * np.cos(delta) - v * np.sin(delta)) * dt
        gains.append(gain)
        targets.append(np.mod(end, 2.0 * math.pi) / (2.0 * math.pi / cells))
    for _ in range(int(round(horizon_s / dt))):
        best = np.full(cells, -np.inf)
        for gain, pos in zip(gains, targets, strict=True):
            k0 = np.floor(pos).astype(int) % cells
            w = pos - np.floor(pos)
            best = np.maximum(best, gain + (1.0 - w) * V[k0] + w * V[(k0 + 1) % cells])
        V = best
    return V


@pytest.fixture(scope="module")
def library_nus(trims: TrimLibrary) -> np.ndarray:
    return np.array([t.nu_r for t in trims.trims.values()])


def test_builtin_vessel_bound_is_the_forward_speed_with_two_centimetres(library_nus: np.ndarray) -> None:
    pb = progress_bound(map(tuple, library_nus))
    assert 0.15 <= pb.speed_mps <= 0.15 * (1 + 3e-4)
    assert 0.015 <= pb.slack_m <= 0.025
    fastest = float(np.max(np.hypot(library_nus[:, 0], library_nus[:, 1])))
    assert fastest > 0.156          # what the visibility part divides by: the bound is 4 % tighter


@pytest.mark.parametrize("horizon_s", [5.0, 20.0, 60.0])
def test_no_switching_of_the_builtin_trims_beats_the_bound(library_nus: np.ndarray, horizon_s: float) -> None:
    pb = progress_bound(map(tuple, library_nus))
    V = best_progress(library_nus, horizon_s)
    assert float(V.max()) <= pb.speed_mps * horizon_s + pb.slack_m + 1e-4
    # and the slack is needed: sideslipping turns do beat the plain forward speed by about a centimetre
    assert float(V.max()) >= 0.15 * horizon_s + 0.005


def test_bound_limits_and_a_circling_trim() -> None:
    assert progress_bound([(0.15, 0.0, 0.0)]).speed_mps == 0.15
    assert progress_bound([(0.15, 0.0, 0.0)]).slack_m < 1e-6
    # a trim that only circles makes no lasting progress: U ~ 0, the slack is the circle's diameter
    u, v, r = 0.15, -0.045, 0.157
    pb = progress_bound([(u, v, r)])
    assert pb.speed_mps < 1e-3
    assert 2 * math.hypot(u, v) / r <= pb.slack_m <= 2 * math.hypot(u, v) / r * 1.01
    with pytest.raises(ValueError):
        progress_bound([])


trim = st.tuples(st.floats(-0.3, 0.3), st.floats(-0.1, 0.1), st.sampled_from([0.0, 0.1, -0.1, 0.2, -0.25]))


@settings(max_examples=15, deadline=None, database=None, derandomize=True)
@given(st.lists(trim, min_size=1, max_size=5))
def test_random_trim_sets_never_beat_their_bound(nus: list[tuple[float, float, float]]) -> None:
    pb = progress_bound(nus)
    V = best_progress(np.array(nus), 15.0, dt=0.1, cells=720)
    assert float(V.max()) <= pb.speed_mps * 15.0 + pb.slack_m + 2e-4, (nus, pb, float(V.max()))


def test_heuristic_takes_the_larger_of_its_two_bounds(library_nus: np.ndarray) -> None:
    pb = progress_bound(map(tuple, library_nus))
    u_max = float(np.max(np.hypot(library_nus[:, 0], library_nus[:, 1])))
    sq = np.array([[1.5, 1.0], [2.0, 1.0], [2.0, 1.5], [1.5, 1.5]])
    w = World("one", Pose(0.0, 0.0, 0.0), Goal(4.0, 0.0, 0.2), (sq,), footprint_radius_m=0.15)
    plain, both = Heuristic(w, u_max), Heuristic(w, u_max, pb)
    x = np.array([0.0, 0.0])       # the goal in plain sight: the progress bound is the larger
    assert both(x) == pytest.approx((4.0 - 0.2 - pb.slack_m) / pb.speed_mps, rel=1e-12)
    assert both(x) > plain(x) * 1.03
    y = np.array([1.75, 2.5])      # behind the square from the goal: the way round is longer than the line
    assert both(y) >= plain(y)
    assert both(w.goal.xy()) == 0.0
