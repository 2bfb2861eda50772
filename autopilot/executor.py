"""Plan execution: the active plan, the maneuver sequencer with the paper's termination rules, the
reference, the tracking error, the per-trim LQR, hold, safe-point adoption, and which maneuver's
predicted band applies (its samples and interpolation: autopilot.predicted_band).

Rules (paper III-C, the same as hil_sim.montecarlo.fly_plan, which a test holds us to):
  * timed trims end at their duration; turns in place end when the heading reaches the
    maneuver's end heading; waypoint legs end on the line through the waypoint perpendicular to
    the leg.  A lagging vessel's reference keeps extending along its maneuver; a leading one does
    not wait.  A maneuver that never terminates gives up after 3 T + 10 s.
  * the next maneuver's reference is anchored at its planned start pose (= the previous planned
    end pose) at the actual termination time.
  * error e = [nu - nu_r, R(psi_r)' (p - p_r), wrap(psi - psi_r)]   (analytic-risk.md 2.1)
  * control tau = tau_ss - K (e - e_off) with the trim's own LQR gain, the gain the planner
    predicted with (waypoint legs use trim 'b').
  * hold: trim 'e' (stop: velocity-only gain) plus, with a StationKeeper, station keeping
    (autopilot.station_keeping: a push towards the hold point latched on entry, from outside a
    radius); without one the vessel stops and drifts.

Slowed flight (failsafe SLOW, `step(..., slow=True)`): the same plan flown at s = SlowFlight.scale of its
speed by *time dilation* of the reference: the plan clock advances at rate s, the reference pose moves
along the same path at s times the speed, and the tracking uses the trims SlowFlight designed for the
scaled grid (autopilot.slow_flight says how and why).  `band()` is None while slowed.

A new plan is adopted only at a safe point: an AdoptionPoint on the active plan (a maneuver
boundary, or a point inside a maneuver, where the reference pose is the new plan's start pose,
so the reference stays continuous), or at once while holding.  A pending plan whose point was
passed without reaching it (the maneuver terminated early) is dropped.  Pure: no I/O, no clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from autopilot.predicted_band import BAND_FLOOR, Band, _Band, _group_samples, band_at, outside_band
from autopilot.slow_flight import SlowFlight, scaled_vessel
from autopilot.station_keeping import StationKeeper
from planner.geometry import wrap_pi
from planner.maneuvers import CROSSING, HEADING, LEG_TRIM, Maneuver
from planner.plan import Plan
from planner.risk import Sample
from planner.trims import TrimDesign, TrimLibrary
from planner.world import Pose

FloatArray = NDArray[np.float64]

# SlowFlight, the band and their helpers lived here before autopilot.slow_flight and autopilot.predicted_band
__all__ = ["AdoptionPoint", "BAND_FLOOR", "Band", "FloatArray", "HOLD_TRIM", "PendingPlan", "PlanExecutor",
           "SlowFlight", "Tracking", "scaled_vessel", "trim_of", "wrap_pi", "_Band", "_group_samples"]

HOLD_TRIM = "e"


def trim_of(trims: TrimLibrary, m: Maneuver) -> TrimDesign:
    return trims[m.letter if m.kind != "leg" else LEG_TRIM]


@dataclass(frozen=True)
class AdoptionPoint:
    """Where on plan `plan_id` a new plan may take over: maneuver `index` at local time `tau_s`
    (tau_s = duration: its termination).  `pose` is the reference pose there (the new plan's start)
    and `nu_r` the reference velocity; `eta_s` the nominal time until the vessel gets there."""

    plan_id: int
    index: int
    tau_s: float
    pose: Pose
    nu_r: tuple[float, float, float]
    boundary: bool
    eta_s: float


@dataclass(frozen=True)
class PendingPlan:
    plan: Plan
    plan_id: int
    samples: tuple[Sample, ...] = ()
    point: AdoptionPoint | None = None     # None: adopt at once (only while holding)
    sample_dt_s: float = 0.0               # the samples' step (autopilot.replan.plan_band); 0: the planner's dt_obs


@dataclass(frozen=True)
class Tracking:
    """One step of the executor."""

    plan_id: int                 # -1: no plan
    index: int                   # maneuver index, -1 while holding
    maneuver: Maneuver | None
    local_s: float               # time in the current maneuver
    plan_t_s: float              # time since the active plan was adopted
    ref: FloatArray              # reference pose [x, y, psi]
    nu_r: FloatArray
    e: FloatArray                # heading error wrapped
    tau: FloatArray              # LQR body force request [Fx, Fy] (before allocation limits)
    boundaries: int              # maneuvers that terminated at this step
    finished: bool               # the plan completed at this step
    adopted: int                 # id of a plan adopted at this step (-1: none)
    dropped: int                 # id of a pending plan dropped at this step (-1: none)
    speed_scale: float = 1.0     # rate of the plan clock at this step (SlowFlight.scale while slowed)


class PlanExecutor:
    """Flies one plan at a time for one vessel; `step` once per control cycle.

    `slow`: the scaled trims for failsafe SLOW (None: `step(slow=True)` is an error); `station`: the
    hold controller (None: hold is trim 'e', the vessel stops and drifts)."""

    def __init__(self, trims: TrimLibrary, slow: SlowFlight | None = None, station: StationKeeper | None = None) -> None:
        self.trims = trims
        self.slow = slow
        self.station = station
        self.dt_obs = trims.cfg.planner.dt_obs_s
        self.plan: Plan | None = None
        self.plan_id = -1
        self.index = -1
        self.pending: PendingPlan | None = None
        self._t0_ns = 0
        self._vstart_ns = 0               # plan clock at the start of the current maneuver
        self._vnow_ns = 0                 # plan clock now: advances at `_rate` per ns of t_ns
        self._last_t_ns: int | None = None
        self._rate = 1.0
        self._bands: list[_Band] = []
        self._hold_pose: FloatArray | None = None    # None: latch the next estimated pose
        self._hold_trim = trims[HOLD_TRIM]
        self._last_local = 0.0

    @property
    def slowed(self) -> bool:
        """True while the plan clock runs slow (the last step was made with slow=True)."""
        return self._rate != 1.0

    @property
    def hold_point(self) -> FloatArray | None:
        """The pose being held [x, y, psi] (None: not latched yet)."""
        return None if self._hold_pose is None else self._hold_pose.copy()

    # --- plan management -------------------------------------------------------------------
    @property
    def holding(self) -> bool:
        return self.plan is None or self.index < 0

    @property
    def maneuver(self) -> Maneuver | None:
        return None if self.holding or self.plan is None else self.plan.maneuvers[self.index]

    def hold(self, pose: FloatArray | None = None) -> None:
        """Stop flying the plan and hold at `pose`, or, when entering the hold without one, at the estimated pose
        of the next step (already holding without a pose: the hold point is kept).  Pending plans may adopt at once."""
        if pose is not None:
            self._hold_pose = np.asarray(pose, dtype=float).copy()
        elif not self.holding:
            self._hold_pose = None
        self.index = -1

    def hold_here(self) -> None:
        """Hold at the estimated pose of the next step, whatever hold point was latched before: on arming the
        vessel holds where it is, not where it was disarmed (it may have drifted, or been carried, since)."""
        self._hold_pose = None
        self.index = -1

    def offer(self, pending: PendingPlan) -> None:
        """Queue a plan for adoption at its point (replacing any earlier pending plan)."""
        self.pending = pending

    def _adopt(self, p: PendingPlan, t_ns: int) -> None:
        self.plan = p.plan
        self.plan_id = p.plan_id
        self.index = 0 if p.plan.maneuvers else -1
        self._t0_ns = t_ns
        self._vstart_ns = self._vnow_ns
        self._bands = _group_samples(p.plan, p.samples, p.sample_dt_s or self.dt_obs) if p.samples else []
        self._last_local = 0.0
        self.pending = None

    def adoption_point(self, lead_s: float, boundary: bool) -> AdoptionPoint | None:
        """The first point of the active plan at least `lead_s` ahead in nominal time: the next
        maneuver boundary that far ahead (boundary=True), else the point `lead_s` ahead."""
        if self.holding or self.plan is None:
            return None
        ms = self.plan.maneuvers
        ahead = -self._last_local
        for k in range(self.index, len(ms)):
            m = ms[k]
            end = ahead + m.duration_s
            if not boundary and end >= lead_s and m.termination != HEADING:
                tau = max(lead_s - ahead, 0.0)
                return AdoptionPoint(self.plan_id, k, tau, self._pose_at(m, tau), m.nu_r, tau >= m.duration_s - 1e-9,
                                     lead_s / self._rate)
            if end >= lead_s:
                return AdoptionPoint(self.plan_id, k, m.duration_s, m.end, m.nu_r, True, end / self._rate)
            ahead = end
        return None

    # --- one step --------------------------------------------------------------------------
    def _advance_clock(self, t_ns: int, slow: bool) -> None:
        """The plan clock to t_ns at the rate that held since the last step; then the rate for what follows."""
        if self._last_t_ns is None:
            self._vnow_ns = t_ns
        else:
            dt = t_ns - self._last_t_ns
            self._vnow_ns += dt if self._rate == 1.0 else round(self._rate * dt)
        self._last_t_ns = t_ns
        if slow and self.slow is None:
            raise ValueError("step(slow=True) on an executor built without SlowFlight")
        self._rate = self.slow.scale if (slow and self.slow is not None) else 1.0

    def step(self, t_ns: int, pos: FloatArray, psi: float, nu: FloatArray, slow: bool = False) -> Tracking:
        """Advance the sequencer to t_ns with the vessel's pose/velocity; error and LQR force there.  `slow`: fly
        at SlowFlight.scale of the plan's speed from now on (module docstring).  A non-finite pose (no estimate
        yet) latches no hold point."""
        self._advance_clock(t_ns, slow)
        adopted = dropped = -1
        boundaries = 0
        finished = False
        p = self.pending
        if p is not None and self.holding and p.point is None:
            self._adopt(p, t_ns)
            adopted = p.plan_id
        elif p is not None and p.point is not None and p.point.plan_id != self.plan_id:
            dropped, self.pending = p.plan_id, None
        if not self.holding and self.plan is not None:
            ms = self.plan.maneuvers
            for _ in range(len(ms) + 1):
                m = ms[self.index]
                local = (self._vnow_ns - self._vstart_ns) * 1e-9
                pt = self.pending.point if self.pending is not None else None
                if pt is not None and pt.index == self.index and not pt.boundary and local >= pt.tau_s - 1e-9:
                    assert self.pending is not None
                    adopted = self.pending.plan_id
                    self._adopt(self.pending, t_ns)
                    ms = self.plan.maneuvers
                    continue
                if not self._terminated(m, local, pos, psi):
                    break
                boundaries += 1
                if self.pending is not None and pt is not None and pt.index == self.index:
                    if pt.boundary:
                        adopted = self.pending.plan_id
                        self._adopt(self.pending, t_ns)
                        ms = self.plan.maneuvers
                        if self.index < 0:
                            break
                        continue
                    dropped, self.pending = self.pending.plan_id, None   # ended before its point
                self.index += 1
                self._vstart_ns = self._vnow_ns
                if self.index >= len(ms):
                    self.hold(np.array([m.end.x_m, m.end.y_m, m.end.psi_rad]))
                    finished = True
                    break
        return self._track(t_ns, pos, psi, nu, boundaries, finished, adopted, dropped)

    @staticmethod
    def _terminated(m: Maneuver, local: float, pos: FloatArray, psi: float) -> bool:
        if m.termination == HEADING:
            fin = math.copysign(1.0, m.nu_r[2]) * wrap_pi(psi - m.end.psi_rad) >= 0.0
        elif m.termination == CROSSING:
            c, s = math.cos(m.start.psi_rad), math.sin(m.start.psi_rad)
            fin = (pos[0] - m.end.x_m) * c + (pos[1] - m.end.y_m) * s >= 0.0
        else:
            fin = local >= m.duration_s - 1e-9
        return fin or local >= 3.0 * m.duration_s + 10.0

    @staticmethod
    def _pose_at(m: Maneuver, tau: float) -> Pose:
        r = m.reference(np.array([tau]))[0]
        return Pose(float(r[0]), float(r[1]), float(r[2]))

    @staticmethod
    def _ref_at(m: Maneuver, tau: float) -> FloatArray:
        out: FloatArray = m.reference(np.array([tau]))[0]
        return out

    def _track(self, t_ns: int, pos: FloatArray, psi: float, nu: FloatArray, boundaries: int, finished: bool,
               adopted: int, dropped: int) -> Tracking:
        m = self.maneuver
        e = np.empty(6)
        e_off: FloatArray | None = None
        if m is None:
            trim = self._hold_trim
            if self._hold_pose is None and math.isfinite(psi) and bool(np.all(np.isfinite(pos))):
                self._hold_pose = np.array([float(pos[0]), float(pos[1]), float(psi)])
            ref = self._hold_pose if self._hold_pose is not None else np.full(3, math.nan)
            nu_r = trim.nu_r
            local = 0.0
        else:
            local = (self._vnow_ns - self._vstart_ns) * 1e-9
            self._last_local = local
            ref = self._ref_at(m, local)
            if self.slowed and self.slow is not None:
                trim = trim_of(self.slow.trims, m)
                nu_r = self._rate * np.asarray(m.nu_r)
                e_off = trim.e_off.copy()
                e_off[0:3] = trim.nu_ss - nu_r        # the slow trim's steady state, against the dilated reference
            else:
                trim = trim_of(self.trims, m)
                nu_r = np.asarray(m.nu_r)
        e[0:3] = np.asarray(nu, dtype=float) - nu_r
        c, s = math.cos(ref[2]), math.sin(ref[2])
        dx, dy = float(pos[0]) - ref[0], float(pos[1]) - ref[1]
        e[3] = c * dx + s * dy
        e[4] = -s * dx + c * dy
        e[5] = wrap_pi(psi - ref[2])
        tau = trim.tau_ss - trim.K @ (e - (trim.e_off if e_off is None else e_off))
        if m is None and self.station is not None:
            tau = tau + self.station.force(pos, psi, nu, ref[0:2])
        plan_t = (t_ns - self._t0_ns) * 1e-9 if self.plan is not None else 0.0
        return Tracking(self.plan_id, self.index, m, local, plan_t, ref, np.asarray(nu_r, dtype=float), e, tau,
                        boundaries, finished, adopted, dropped, self._rate)

    # --- predicted band --------------------------------------------------------------------
    def band(self, local_s: float | None = None) -> Band | None:
        """Predicted mean and sd of e at maneuver-local time `local_s` (default: now) of the current
        maneuver, interpolated linearly (mean, variance) between the planner's samples.  None while holding, without
        samples, and while slowed (the prediction is for full-speed flight)."""
        if self.holding or not self._bands or self.slowed:
            return None
        return band_at(self._bands[self.index], self._last_local if local_s is None else local_s)

    def off_band(self, e: FloatArray, k: float, axes: tuple[int, ...] = (3, 4)) -> bool:
        """True when an error coordinate in `axes` (default along/cross track) lies outside the
        predicted mean +- k sd (sd floored by BAND_FLOOR, since terminations zero some variances)."""
        b = self.band()
        return b is not None and outside_band(b, e, k, axes)
