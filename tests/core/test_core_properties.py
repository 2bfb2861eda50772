"""Property tests: every covariance the predictor produces stays symmetric and positive semidefinite
through propagation, obstacle conditioning and termination, and survival is a non-increasing
probability along any plan."""

from __future__ import annotations

import math

import numpy as np
from _core_helpers import psd_floor
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from planner.maneuvers import CROSSING, Maneuver, advance, make_trim
from planner.risk import StatState, condition_on_obstacles, initial_state, propagate_maneuver, terminate
from planner.trims import GRID, TrimLibrary
from planner.world import Goal, Pose, World

PROPS = settings(max_examples=40, deadline=None, database=None,
                 suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])

# obstacles close enough to the start that random plans graze them
WORLD = World(
    "props", Pose(0.0, 0.0, 0.0), Goal(5.0, 0.0, 0.2),
    (np.array([[0.6, 0.35], [1.6, 0.35], [1.6, 1.2], [0.6, 1.2]]),
     np.array([[-0.8, -0.45], [0.9, -0.45], [0.9, -1.0], [-0.8, -1.0]]),
     np.array([[-1.2, 0.2], [-0.7, 0.6], [-1.1, 0.9]])),
    np.array([[-3.0, -3.0], [4.0, -3.0], [4.0, 3.0], [-3.0, 3.0]]), (), 0.15,
)


def assert_cov_ok(S: np.ndarray, where: str) -> None:
    assert np.all(np.isfinite(S)), where
    scale = max(1.0, float(np.abs(S).max()))
    assert float(np.abs(S - S.T).max()) <= 1e-14 * scale, where
    assert float(np.linalg.eigvalsh(0.5 * (S + S.T)).min()) > psd_floor(S), where


@st.composite
def covariances(draw: st.DrawFn, scale: float = 0.1) -> np.ndarray:
    """Random PSD 6x6 covariances, including rank-deficient ones (zero rows, as after a termination)."""
    rank = draw(st.integers(1, 6))
    L = np.array(draw(st.lists(st.floats(-1.0, 1.0), min_size=6 * rank, max_size=6 * rank))).reshape(6, rank)
    sd = np.array(draw(st.lists(st.floats(1e-4, scale), min_size=6, max_size=6)))
    S = (sd[:, None] * L) @ (sd[:, None] * L).T
    zero = draw(st.sampled_from([None, 3, 5]))
    if zero is not None:
        S[zero, :] = 0.0
        S[:, zero] = 0.0
    return 0.5 * (S + S.T)


def _maneuver(lib: TrimLibrary, kind: str, letter: str, start: Pose, duration: float) -> Maneuver:
    if kind == "leg":
        b = lib["b"]
        end = advance(start, b.nu_r, duration)
        return Maneuver("leg", "w", duration, start, end, CROSSING, tuple(float(x) for x in b.nu_r), waypoint=0)
    return make_trim(lib[letter], start, duration)


plans = st.lists(
    st.tuples(st.sampled_from(["trim", "trim", "leg"]), st.sampled_from(list(GRID)), st.floats(0.1, 8.0)),
    min_size=1, max_size=5,
)
initial_errors = st.tuples(
    st.lists(st.floats(-0.1, 0.1), min_size=3, max_size=3),     # measured velocity
    st.lists(st.floats(-0.1, 0.1), min_size=3, max_size=3),     # pose error in the first frame
)


def _fly(lib: TrimLibrary, plan: list[tuple[str, str, float]], init: tuple[list[float], list[float]], S0: np.ndarray,
         dt_obs: float) -> list[StatState]:
    state = initial_state(np.array(init[0]), np.array(init[1]), S0)
    pose = Pose(0.0, -0.1, 0.2)
    states = [state]
    for kind, letter, dur in plan:
        m = _maneuver(lib, kind, letter, pose, dur)
        samples: list = []
        state = propagate_maneuver(lib, WORLD, state, m, dt_obs, samples=samples)
        for smp in samples:
            assert_cov_ok(smp.Sigma, f"sample at {smp.t_s:.2f} s of {kind} {letter}")
            assert np.all(np.isfinite(smp.ebar))
        assert_cov_ok(state.Sigma, f"end of {kind} {letter}")
        np.testing.assert_array_equal(state.Sigma, state.Sigma.T)
        if m.termination != "time":
            idx = 5 if m.termination == "heading" else 3
            assert state.ebar[idx] == 0.0 and np.all(state.Sigma[idx] == 0.0)
        states.append(state)
        pose = m.end
    return states


@settings(PROPS, max_examples=30)
@given(plan=plans, init=initial_errors, S0=covariances(0.05), dt_obs=st.sampled_from([0.5, 1.0, 2.0, 3.0]))
def test_propagation_keeps_covariances_psd_and_survival_monotone(lib: TrimLibrary, plan: list[tuple[str, str, float]],
                                                                  init: tuple[list[float], list[float]],
                                                                  S0: np.ndarray, dt_obs: float) -> None:
    states = _fly(lib, plan, init, S0, dt_obs)
    surv = [s.surv for s in states]
    assert all(0.0 <= p <= 1.0 for p in surv)
    assert all(b <= a for a, b in zip(surv, surv[1:])), surv
    assert math.isclose(states[-1].t_s, sum(d for _, _, d in plan), rel_tol=1e-12)


@PROPS
@given(plan=plans, init=initial_errors, dt_obs=st.sampled_from([1.0, 2.5]))
def test_the_fixed_linearisation_has_the_same_properties(fixed_lib: TrimLibrary, plan: list[tuple[str, str, float]],
                                                         init: tuple[list[float], list[float]], dt_obs: float) -> None:
    states = _fly(fixed_lib, plan, init, np.zeros((6, 6)), dt_obs)
    surv = [s.surv for s in states]
    assert all(0.0 <= p <= 1.0 for p in surv) and all(b <= a for a, b in zip(surv, surv[1:]))


@PROPS
@given(S=covariances(0.2), ex=st.floats(-0.5, 0.5), ey=st.floats(-0.5, 0.5), psi=st.floats(-math.pi, math.pi),
       x=st.floats(-1.5, 2.0), y=st.floats(-1.0, 1.2))
def test_conditioning_keeps_psd_and_never_adds_variance(S: np.ndarray, ex: float, ey: float, psi: float,
                                                        x: float, y: float) -> None:
    ebar = np.array([0.01, 0.0, -0.02, ex, ey, 0.05])
    e2, S2, surv = condition_on_obstacles(WORLD, 0.0, np.array([x, y, psi]), ebar, S)
    assert 0.0 <= surv <= 1.0
    assert np.all(np.isfinite(e2))
    assert_cov_ok(S2, "conditioned")
    # Sigma - Sigma+ = sum k k' (Sigma_y - Sigma_y+) >= 0: truncation only removes spread
    assert float(np.linalg.eigvalsh(S - S2).min()) > psd_floor(S)


@PROPS
@given(S=covariances(0.1), ebar=st.lists(st.floats(-0.05, 0.05), min_size=6, max_size=6),
       letter=st.sampled_from(["d", "f", "leg"]))
def test_termination_keeps_psd(lib: TrimLibrary, S: np.ndarray, ebar: list[float], letter: str) -> None:
    m = _maneuver(lib, "leg" if letter == "leg" else "trim", letter, Pose(0.0, 0.0, 0.3), 5.0)
    e2, S2 = terminate(lib, m, np.array(ebar), S)
    assert np.all(np.isfinite(e2))
    assert_cov_ok(S2, f"terminated {letter}")
    idx = 3 if letter == "leg" else 5
    assert e2[idx] == 0.0 and np.all(S2[idx] == 0.0) and np.all(S2[:, idx] == 0.0)
