"""Error statistics and collision probability along a plan (paper II-D, III-C, IV-B). Pure.

Propagation of the mean and covariance through each maneuver (analytic-risk.md 2), obstacle tests
once per dt_obs interval (planner.collision), termination transforms (section 3); the plan
survives with prod (1 - P_kj) (eq 7) and costs g = T / (1 - P_hit) (eq 5).
"""

from __future__ import annotations

import bisect
import functools
import math
from dataclasses import dataclass
from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

from planner.collision import ALPHA_SKIP, SIGMA_EPS, beyond_reach, bvn_cdf, condition_on_obstacles, truncate_gaussian
from planner.maneuvers import HEADING, TIME, Maneuver, displacement_arrays
from planner.trims import TrimDesign, TrimLibrary, point_velocity_rows
from planner.world import World

FloatArray = NDArray[np.float64]
# a RiskMemo table's value: _advance_keyed's (mean, covariance, settled cell) or condition_on_obstacles' (..., survival)
_Hit = TypeVar("_Hit", tuple[FloatArray, FloatArray, tuple[int, ...] | None], tuple[FloatArray, FloatArray, float])

__all__ = ["ALPHA_SKIP", "SIGMA_EPS", "bvn_cdf", "condition_on_obstacles", "truncate_gaussian",  # re-exported
           "StatState", "Sample", "PlanRisk", "RiskMemo", "propagate_maneuver", "terminate", "initial_state",
           "evaluate_plan"]

MEAN_DELAY_S = 0.05     # a termination lagging more than this on average is flown on first (terminate)
DELAY_STEP_S = 0.01     # ... for its mean delay rounded to this (the transform takes the rest; pieces repeat)
CLOSEST_STEP_S = 0.25   # resolution of the search for an interval's closest approach (sample_at = "closest")
_SCALAR_BOUNDS = 60     # up to this many search-grid points their clearance bounds are read in scalar code


@dataclass(frozen=True)
class StatState:
    """Predicted error statistics at a point of the plan (reference-frame error, analytic-risk.md 2.1).

    `nu_ref` is the reference velocity just before this point (the velocity error jumps by
    nu_ref - nu_r(next) when the next maneuver starts, 2.7); `surv` = prod (1 - P_kj) so far.
    """

    t_s: float
    ebar: FloatArray
    Sigma: FloatArray
    nu_ref: FloatArray
    surv: float

    @property
    def p_hit(self) -> float:
        return 1.0 - self.surv


@dataclass(frozen=True)
class Sample:
    """One predicted point: time, reference pose, mean error and covariance (for envelopes and bands)."""

    t_s: float
    ref: FloatArray          # [x, y, psi]
    ebar: FloatArray
    Sigma: FloatArray

class RiskMemo:
    """The propagation steps and obstacle tests of one search, keyed by their exact inputs: children of one
    node share their first steps (a turn towards either of two waypoints, a trim end and its longer
    versions), and the final evaluation of the plan found repeats every step of it, with its samples.

    `advance` holds _advance_keyed's results by (trim letter, the trim's piece-cache clears, h, settled,
    the bytes of ebar and Sigma), `condition` condition_on_obstacles' by (t_abs, ref, the bytes of ebar
    and Sigma).  Both are pure functions of those inputs for one TrimLibrary and one World (the piece cache
    keeps the first h of a microsecond: its clears are part of the key), so a hit is the result a new call
    would compute, bit for bit; its arrays are made read-only, since every later caller shares them.
    A memo serves one (TrimLibrary, World) pair only; full, it starts over (MAX_ENTRIES, bounded memory)."""

    MAX_ENTRIES = 20_000

    def __init__(self) -> None:
        self._advance: dict[tuple[object, ...], tuple[FloatArray, FloatArray, tuple[int, ...] | None]] = {}
        self._condition: dict[tuple[object, ...], tuple[FloatArray, FloatArray, float]] = {}

    def advance(self, trims: TrimLibrary, trim: TrimDesign, ebar: FloatArray, Sigma: FloatArray, h: float,
                settled: tuple[int, ...] | None) -> tuple[FloatArray, FloatArray, tuple[int, ...] | None]:
        """_advance_keyed, memoised."""
        key = (trim.letter, trim.piece_clears, h, settled, ebar.tobytes(), Sigma.tobytes())
        hit = self._advance.get(key)
        if hit is None:
            hit = self._keep(self._advance, key, _advance_keyed(trims, trim, ebar, Sigma, h, settled))
        return hit

    def condition(self, world: World, t_abs: float, ref: tuple[float, float, float], ebar: FloatArray,
                  Sigma: FloatArray) -> tuple[FloatArray, FloatArray, float]:
        """condition_on_obstacles, memoised."""
        key = (t_abs, ref, ebar.tobytes(), Sigma.tobytes())
        hit = self._condition.get(key)
        if hit is None:
            hit = self._keep(self._condition, key, condition_on_obstacles(world, t_abs, ref, ebar, Sigma))
        return hit

    def _keep(self, table: dict[tuple[object, ...], _Hit], key: tuple[object, ...], hit: _Hit) -> _Hit:
        """Store a new result under `key`: its mean and covariance made read-only (every later caller shares them),
        the table started over when full (MAX_ENTRIES)."""
        hit[0].flags.writeable = False
        hit[1].flags.writeable = False
        if len(table) >= self.MAX_ENTRIES:
            table.clear()
        table[key] = hit
        return hit


def propagate_maneuver(
    trims: TrimLibrary, world: World, state: StatState, m: Maneuver, dt_obs: float,
    t0_abs: float = 0.0, samples: list[Sample] | None = None, with_risk: bool = True,
    memo: RiskMemo | None = None,
) -> StatState:
    """Carry the statistics through maneuver m: velocity jump, propagation with obstacle samples
    every dt_obs (grid restarted at the maneuver start, plus its end, 6.14), then the termination
    projection (3).  `t0_abs` is the plan's start on the moving-obstacle clock.

    With sample_at = "closest" each interval is tested at its closest approach; the statistics are
    carried straight from one test to the next (and from the last to the end).  `samples` gets the
    start, the state after each interval's test at the test's time, and for the last interval the end.
    `memo` (one search's RiskMemo, for this TrimLibrary and World) keeps the steps and tests already made.
    """
    advance = _advance_keyed if memo is None else memo.advance
    condition = condition_on_obstacles if memo is None else memo.condition
    trim = trims[m.letter if m.kind != "leg" else "b"]
    ebar = state.ebar.copy()
    ebar[0:3] += state.nu_ref - trim.nu_r          # velocity jump at the switch (2.7)
    Sigma = state.Sigma
    surv = state.surv
    T = m.duration_s
    lay = _layout(m.nu_r, T, dt_obs)
    steps = lay.steps
    tau = 0.0
    if samples is not None:
        samples.append(Sample(state.t_s, m.reference(np.array([0.0]))[0], ebar.copy(), Sigma.copy()))
    worst_point = with_risk and trims.cfg.planner.sample_at == "closest"
    last_sample = -math.inf
    refs, grid_ref, c_list = _reference_points(world, m, lay, t0_abs + state.t_s, worst_point)
    static = not world.moving_edges.n_poly
    g_list = lay.g_list
    t_at = 0.0          # local time the statistics (ebar, Sigma) are at
    settled: tuple[int, ...] | None = None   # cell the linearisation point has settled in (_advance_keyed)
    for k, h in enumerate(steps):
        tau_a = tau
        tau += h
        t_sample = tau
        ref_s = refs[k]
        clear_s = -math.inf      # a lower bound on the static clearance at the test's reference position
        if worst_point and surv > 0.0:
            # sample this interval where the reference comes closest to an obstacle (not at its end),
            # so that a brief close pass between two grid points is not missed (analytic-risk.md 4.7)
            j = _closest_point(g_list, c_list, tau_a, tau, last_sample, dt_obs)
            if j is not None:
                t_sample = g_list[j]
                ref_s = grid_ref[j]
                clear_s = c_list[j] if static else -math.inf
        last_sample = t_sample
        # straight from the previous test to this one: the statistics change only at the tests
        ebar, Sigma, settled = advance(trims, trim, ebar, Sigma, t_sample - t_at, settled)
        t_at = t_sample
        if with_risk and surv > 0.0 and not beyond_reach(clear_s, ebar, Sigma):
            ebar, Sigma, sv = condition(world, t0_abs + state.t_s + t_sample, ref_s, ebar, Sigma)
            surv *= sv
        if k == len(steps) - 1 and t_at < T - 1e-9:
            ebar, Sigma, settled = advance(trims, trim, ebar, Sigma, T - t_at, settled)  # on to the end
            t_at, t_sample, ref_s = T, T, refs[k]
        if samples is not None:
            samples.append(Sample(state.t_s + t_sample, np.array(ref_s), ebar.copy(), Sigma.copy()))
    if m.termination != TIME:
        ebar, Sigma = terminate(trims, m, ebar, Sigma, memo)
    return StatState(state.t_s + T, ebar, 0.5 * (Sigma + Sigma.T), trim.nu_r.copy(), surv)


@dataclass(frozen=True)
class _Layout:
    """A maneuver's time layout, fixed by its reference velocity, duration and dt_obs: the obstacle test
    intervals (`steps`), the closest-approach search grid at whole multiples of CLOSEST_STEP_S from the
    start (and its end; the steps between tests then repeat across maneuvers of any duration and their
    discretisations stay cached), and the reference's motion in the start body frame at the interval
    ends followed by the grid (bx, by, dpsi: Maneuver.reference before rotation onto the start pose)."""

    steps: list[float]
    grid: FloatArray
    g_list: list[float]
    bx: FloatArray
    by: FloatArray
    dpsi: FloatArray


@functools.lru_cache(maxsize=4096)
def _layout(nu: tuple[float, float, float], T: float, dt_obs: float) -> _Layout:
    n_full = int(math.floor(T / dt_obs + 1e-9))
    steps = [dt_obs] * n_full
    rest = T - n_full * dt_obs
    if rest > 1e-9:
        steps.append(rest)
    n_grid = int(math.floor(T / CLOSEST_STEP_S + 1e-9))
    grid = np.arange(1, n_grid + 1, dtype=np.float64) * CLOSEST_STEP_S
    if n_grid == 0 or T - float(grid[-1]) > 1e-9:
        grid = np.append(grid, T)
    bx, by, dpsi = displacement_arrays(nu, np.concatenate([np.cumsum(steps), grid]))
    return _Layout(steps, grid, grid.tolist(), bx, by, dpsi)


_RefPose = tuple[float, float, float]   # (x_m, y_m, psi_rad) as floats (planner.world.Pose is the class)


def _reference_points(world: World, m: Maneuver, lay: _Layout, t0_abs: float, worst_point: bool
                      ) -> tuple[list[_RefPose], list[_RefPose], list[float]]:
    """The reference at the interval ends and on the whole closest-approach search grid (_layout), placed
    on the maneuver's start pose (Maneuver.reference's arithmetic), as (x, y, psi) tuples of floats, and
    (with `worst_point`) lower bounds on the clearance at the grid points (ClearanceField.value_bounds';
    with moving obstacles the exact clearance at each grid time, from `t0_abs` on their clock)."""
    st = m.start
    cp, sp = math.cos(st.psi_rad), math.sin(st.psi_rad)
    xs = st.x_m + cp * lay.bx - sp * lay.by
    ys = st.y_m + sp * lay.bx + cp * lay.by
    n = len(lay.steps)
    poses = list(zip(xs.tolist(), ys.tolist(), (st.psi_rad + lay.dpsi).tolist()))
    c_list: list[float] = []
    if worst_point and n:
        if world.moving_edges.n_poly:
            c_list = world.clearance(np.stack([xs[n:], ys[n:]], axis=-1), t0_abs + lay.grid).tolist()
        elif len(lay.g_list) <= _SCALAR_BOUNDS:
            c_list = world.clearance_field().value_bounds_lists(xs[n:].tolist(), ys[n:].tolist())[0]
        else:
            c_list = world.clearance_field().lower_bounds(np.stack([xs[n:], ys[n:]], axis=-1)).tolist()
    return poses[:n], poses[n:], c_list


def _closest_point(g_list: list[float], c_list: list[float], tau_a: float, tau: float, last_sample: float,
                   dt_obs: float) -> int | None:
    """Index of the grid point where interval (tau_a, tau] is tested, or None (test at its end): the least
    clearance among the grid points in (tau_a, tau] at least dt_obs / 2 after the previous sample (two
    tests of one close pass would count it twice); the grid is sorted, the first minimum wins."""
    lo = max(bisect.bisect_right(g_list, tau_a + 1e-9),
             bisect.bisect_left(g_list, last_sample + 0.5 * dt_obs - 1e-9))
    hi = bisect.bisect_right(g_list, tau + 1e-9)
    if lo >= hi:
        return None
    return min(range(lo, hi), key=c_list.__getitem__)


def _advance(trims: TrimLibrary, trim: TrimDesign, ebar: FloatArray, Sigma: FloatArray,
             h: float) -> tuple[FloatArray, FloatArray]:
    """Mean and covariance h seconds on inside one trim (2.5-2.7)."""
    e, S, _ = _advance_keyed(trims, trim, ebar, Sigma, h, None)
    return e, S


def _advance_keyed(trims: TrimLibrary, trim: TrimDesign, ebar: FloatArray, Sigma: FloatArray, h: float,
                   settled: tuple[int, ...] | None) -> tuple[FloatArray, FloatArray, tuple[int, ...] | None]:
    """_advance, also told and telling the cell the linearisation point has settled in: `settled` is the
    cell the previous advance of this maneuver ended settled in (or None); the result's third item is the
    cell this one ends settled in (its last step started and ended in it), else None."""
    if trims.cfg.planner.linearization != "mean":
        dsc = trim.discrete(h)
        return dsc.Phi @ ebar + dsc.g, dsc.Phi @ Sigma @ dsc.Phi.T + dsc.Q, None
    # relinearise every h_lin while the linearisation point moves; once it stays in its grid cell,
    # the rest of the interval is one piece of the same affine model (exact for it).  A cell the point
    # settled in before an obstacle test still holds it after the test if the test left it there.
    h_lin = trims.cfg.planner.relinearize_dt_s
    model = trims.model
    lin_key, piece = trim.lin_key, trim.piece
    left = h
    last_key = settled
    while left > 1e-9:
        key = lin_key(ebar, Sigma)
        if key == last_key:
            # the last step started and ended in this cell: the rest is one piece of this model
            dsc = piece(model, key, left)
            Phi = dsc.Phi
            return Phi @ ebar + dsc.g, Phi @ Sigma @ dsc.PhiT + dsc.Q, key
        hs = min(h_lin, left)
        # midpoint rule: predict the mean (and spread) half-way with the start model, then take the
        # whole step with the model linearised there (second order in hs)
        half = piece(model, key, 0.5 * hs)
        Phi = half.Phi
        mid_key = lin_key(Phi @ ebar + half.g, Phi @ Sigma @ half.PhiT + half.Q)
        dsc = piece(model, mid_key, hs)
        Phi = dsc.Phi
        ebar = Phi @ ebar + dsc.g
        Sigma = Phi @ Sigma @ dsc.PhiT + dsc.Q
        left -= hs
        last_key = key if mid_key == key else None
    return ebar, Sigma, None if last_key is None or lin_key(ebar, Sigma) != last_key else last_key


def terminate(trims: TrimLibrary, m: Maneuver, ebar: FloatArray, Sigma: FloatArray,
              memo: RiskMemo | None = None) -> tuple[FloatArray, FloatArray]:
    """Map the error statistics at the nominal end onto the termination event (analytic-risk.md 3).

    The event (crossing line: x_e = 0; heading reached: psi_e = 0) happens delta = -e_s / a_s after
    the nominal end, where F(e) is the rate of the error relative to the *fixed* end pose
    (velocity rows of the closed loop; R(psi_e) [u, v]; r) and a = F(ebar).  To second order,
    with F(e) ~ a + J (e - ebar) and z = e - ebar ~ N(0, Sigma):

        e' = e + F(e) delta = ebar - a ebar_s / a_s + L z - J z z_s / a_s,
        L  = I - (a s' + ebar_s J) / a_s,
        E[e']   = ebar - (a ebar_s + J Sigma_s) / a_s,
        Cov[e'] = L Sigma L' + J (Sigma_ss Sigma + Sigma_s Sigma_s') J' / a_s^2      (Isserlis)

    and e'_s = 0 exactly.  The first-order part is the marginal projection of section 3 (for a
    straight leg L = I - s s'); the second-order terms matter for turns in place, whose slow
    heading rate makes delta long enough for the sway drift and velocity errors to act.  Velocity
    errors relax faster than delta matters and are (nearly) stationary, so they keep their marginal.
    """
    idx = 5 if m.termination == HEADING else 3
    trim = trims[m.letter if m.kind != "leg" else "b"]
    F, J, a_s = _event_rates(trims, trim, m, idx, ebar)
    delay = -float(ebar[idx]) / a_s
    if delay > MEAN_DELAY_S:
        # on a 10-ms grid: the discretisations of the fly-on then repeat across maneuvers (cached), and the
        # event transform below handles the remaining +/- 5 ms of mean delay with the spread
        delay = round(delay / DELAY_STEP_S) * DELAY_STEP_S
        # lagging on average: fly on for the mean delay first (the reference keeps extending, the same
        # trim and gains act), then re-express the error in the planned end pose's frame; the
        # transform below then only handles the spread of the event time around its mean
        if memo is None:
            ebar, Sigma = _advance(trims, trim, ebar, Sigma, delay)
        else:
            ebar, Sigma, _ = memo.advance(trims, trim, ebar, Sigma, delay, None)
        ext = m.reference(np.array([m.duration_s + delay]))[0]
        dpsi = float(ext[2]) - m.end.psi_rad
        ce, se = math.cos(m.end.psi_rad), math.sin(m.end.psi_rad)
        dx, dy = float(ext[0]) - m.end.x_m, float(ext[1]) - m.end.y_m
        M = np.eye(6)
        M[3:5, 3:5] = [[math.cos(dpsi), -math.sin(dpsi)], [math.sin(dpsi), math.cos(dpsi)]]
        ebar = M @ ebar + np.array([0.0, 0.0, 0.0, ce * dx + se * dy, -se * dx + ce * dy, dpsi])
        Sigma = M @ Sigma @ M.T
        F, J, a_s = _event_rates(trims, trim, m, idx, ebar)
    sel = np.zeros(6)
    sel[idx] = 1.0
    Ss = Sigma[:, idx]
    mean = ebar - (F * ebar[idx] + J @ Ss) / a_s
    # velocity errors relax on the time scale of delta and are (nearly) stationary: their mean takes
    # the selection effect J Sigma_s above, their spread keeps its marginal; the pose errors, which
    # integrate the rates, take the whole transform
    F[0:3] = 0.0
    J[0:3, :] = 0.0
    L = np.eye(6) - (np.outer(F, sel) + ebar[idx] * J) / a_s
    JS = J @ Ss
    cov = L @ Sigma @ L.T + (Sigma[idx, idx] * (J @ Sigma @ J.T) + np.outer(JS, JS)) / (a_s * a_s)
    mean[idx] = 0.0
    cov[idx, :] = 0.0
    cov[:, idx] = 0.0
    return mean, 0.5 * (cov + cov.T)


def _event_rates(trims: TrimLibrary, trim: TrimDesign, m: Maneuver, idx: int,
                 ebar: FloatArray) -> tuple[FloatArray, FloatArray, float]:
    """Rates F(ebar) of the error relative to the fixed end pose, their Jacobian J, and the event
    coordinate's rate a_s (the nominal rate where the mean rate is unreliable).

    F is error_rhs at ebar less the reference's own motion and the frame rotation; J is error_jacobian
    with r_r = 0 (the fixed end frame).  Scalar arithmetic (one point; numpy on 3-vectors costs more than
    the sums): the velocity rows of trims.point_velocity_rows at zero spread, the kinematic rows here."""
    e = tuple(ebar.tolist())
    rows, f_nu, u, v = point_velocity_rows(trims.model, trim, e, (0.0, 0.0, 0.0))
    cs, sn = math.cos(e[5]), math.sin(e[5])
    F = np.array([*f_nu, cs * u - sn * v, sn * u + cs * v, e[2] + trim.r_r])
    J = np.array(rows + [[cs, -sn, 0.0, 0.0, 0.0, -sn * u - cs * v],
                         [sn, cs, 0.0, 0.0, 0.0, cs * u - sn * v],
                         [0.0, 0.0, 1.0, 0.0, 0.0, 0.0]])
    a_s = float(F[idx])
    nominal = m.nu_r[2] if idx == 5 else m.nu_r[0]
    if abs(a_s) < 0.2 * abs(nominal) or a_s * nominal <= 0:
        a_s = float(nominal)
    return F, J, a_s


def initial_state(nu0: FloatArray | None = None, ebar_pose0: FloatArray | None = None,
                  Sigma0: FloatArray | None = None) -> StatState:
    """Statistics at the plan start: measured velocity nu0 (the first switch makes ebar_nu = nu0 - nu_r),
    measured pose error in the first reference frame, and its covariance (zero = perfect knowledge)."""
    ebar = np.zeros(6)
    if ebar_pose0 is not None:
        ebar[3:6] = ebar_pose0
    return StatState(0.0, ebar, np.zeros((6, 6)) if Sigma0 is None else np.asarray(Sigma0, dtype=float),
                     np.zeros(3) if nu0 is None else np.asarray(nu0, dtype=float), 1.0)


@dataclass(frozen=True)
class PlanRisk:
    duration_s: float
    p_hit: float
    cost_s: float
    samples: tuple[Sample, ...]
    final: StatState


def evaluate_plan(trims: TrimLibrary, world: World, maneuvers: list[Maneuver], dt_obs: float,
                  start: StatState | None = None, with_samples: bool = True, memo: RiskMemo | None = None
                  ) -> PlanRisk:
    """Whole-plan analytic evaluation: T, P_hit and g = T / (1 - P_hit) (`memo`: propagate_maneuver's)."""
    state = start if start is not None else initial_state()
    samples: list[Sample] | None = [] if with_samples else None
    for m in maneuvers:
        state = propagate_maneuver(trims, world, state, m, dt_obs, samples=samples, memo=memo)
    T = state.t_s - (start.t_s if start is not None else 0.0)
    cost = math.inf if state.surv <= 0.0 else T / state.surv
    return PlanRisk(T, 1.0 - state.surv, cost, tuple(samples or ()), state)
