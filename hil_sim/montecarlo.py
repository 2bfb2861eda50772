"""Monte Carlo ground truth: fly a plan N times in the nonlinear plant with the per-trim LQR and the
paper's termination rules, vectorised over runs, detecting footprint collisions at every step.

Termination (paper III-C): timed trims end at their duration; turns in place end when the heading
reaches the maneuver's end heading; waypoint legs end when the vessel crosses the line through the
waypoint perpendicular to the leg.  A lagging vessel's reference keeps extending along its
maneuver; a leading one does not wait.  The next maneuver's reference is anchored at the planned
end pose at the actual termination time (so the terminated error coordinate restarts at zero).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from hil_sim.plant import Plant, PlantState, saturate
from planner.maneuvers import CROSSING, HEADING, TIME, Maneuver
from planner.trims import TrimLibrary
from planner.world import World

FloatArray = NDArray[np.float64]

_TERM_CODE = {TIME: 0, HEADING: 1, CROSSING: 2}


@dataclass(frozen=True)
class McResult:
    runs: int
    collided: NDArray[np.bool_]
    t_collision_s: FloatArray          # nan where no collision
    t_complete_s: FloatArray           # nan where the plan did not complete
    samples: FloatArray | None         # (runs, n_samples, 6) errors at the validation samples (nan if missed)
    sample_t_s: FloatArray | None      # nominal plan time of each validation sample
    elapsed_s: float

    @property
    def p_hit(self) -> float:
        return float(self.collided.mean())

    def ci95(self) -> tuple[float, float]:
        """Wilson score interval for the collision probability."""
        n = self.runs
        k = int(self.collided.sum())
        z = 1.959963984540054
        p = k / n
        den = 1 + z * z / n
        centre = (p + z * z / (2 * n)) / den
        half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
        lo = 0.0 if k == 0 else max(0.0, centre - half)
        hi = 1.0 if k == n else min(1.0, centre + half)
        return lo, hi


def _advance_many(start: FloatArray, nu: FloatArray, tau: FloatArray) -> FloatArray:
    """Vectorised reference pose: start (n, 3) advanced by tau (n,) with body velocity nu (n, 3)."""
    u, v, r = nu[:, 0], nu[:, 1], nu[:, 2]
    small = np.abs(r) < 1e-12
    r_safe = np.where(small, 1.0, r)
    th = r * tau
    s, c = np.sin(th), np.cos(th)
    bx = np.where(small, u * tau, (s * u + (c - 1.0) * v) / r_safe)
    by = np.where(small, v * tau, ((1.0 - c) * u + s * v) / r_safe)
    cp, sp = np.cos(start[:, 2]), np.sin(start[:, 2])
    return np.stack([start[:, 0] + cp * bx - sp * by, start[:, 1] + sp * bx + cp * by, start[:, 2] + th], axis=1)


@dataclass(frozen=True)
class _PlanArrays:
    """A plan as per-maneuver arrays (row k: maneuver k) for vectorised lookups by maneuver index."""

    K: FloatArray                      # (M, 2, 6) LQR gains of the maneuvers' trims
    tau_ss: FloatArray                 # (M, 2) steady-state thrust
    e_off: FloatArray                  # (M, 6) error offsets
    nu_r: FloatArray                   # (M, 3) reference body velocities
    start: FloatArray                  # (M, 3) planned start poses (x, y, psi)
    dur: FloatArray                    # (M,) nominal durations
    term: NDArray[np.int64]            # (M,) termination codes (_TERM_CODE)
    end_psi: FloatArray                # (M,) planned end headings
    end_xy: FloatArray                 # (M, 2) planned end positions
    leg_dir: FloatArray                # (M, 2) unit direction of each maneuver's start heading
    turn_sign: FloatArray              # (M,) sign of the reference yaw rate
    t_limit: float                     # the whole flight gives up after this time

    @property
    def M(self) -> int:
        return len(self.dur)


def _plan_arrays(trims: TrimLibrary, maneuvers: list[Maneuver]) -> _PlanArrays:
    """The plan's arrays; a waypoint leg is controlled with trim b's gains."""
    letters = [m.letter if m.kind != "leg" else "b" for m in maneuvers]
    m_start = np.array([[m.start.x_m, m.start.y_m, m.start.psi_rad] for m in maneuvers])
    nu_r = np.array([m.nu_r for m in maneuvers])
    dur = np.array([m.duration_s for m in maneuvers])
    return _PlanArrays(
        K=np.stack([trims[ch].K for ch in letters]),
        tau_ss=np.stack([trims[ch].tau_ss for ch in letters]),
        e_off=np.stack([trims[ch].e_off for ch in letters]),
        nu_r=nu_r,
        start=m_start,
        dur=dur,
        term=np.array([_TERM_CODE[m.termination] for m in maneuvers]),
        end_psi=np.array([m.end.psi_rad for m in maneuvers]),
        end_xy=np.array([[m.end.x_m, m.end.y_m] for m in maneuvers]),
        leg_dir=np.stack([np.cos(m_start[:, 2]), np.sin(m_start[:, 2])], axis=1),
        turn_sign=np.sign(nu_r[:, 2]),
        t_limit=3.0 * float(dur.sum()) + 20.0,
    )


@dataclass(frozen=True)
class _SampleGrid:
    """Validation samples: per maneuver its interior samples, then its termination sample."""

    taus: list[FloatArray]             # per maneuver: the interior samples' maneuver-local times
    base: list[int]                    # per maneuver: global index of its first sample
    t: list[float]                     # nominal plan time of every sample
    n_interior: NDArray[np.int64]      # per maneuver: len(taus[k])


def _sample_grid(maneuvers: list[Maneuver], sample_dt: float | None) -> _SampleGrid:
    """The grid at maneuver-local times k * sample_dt (planner.risk's); empty without `sample_dt`."""
    sample_taus: list[FloatArray] = []
    sample_base: list[int] = []
    sample_t: list[float] = []
    if sample_dt is not None:
        t_acc = 0.0
        for m in maneuvers:
            n_full = int(math.floor(m.duration_s / sample_dt + 1e-9))
            taus = [sample_dt * (k + 1) for k in range(n_full) if sample_dt * (k + 1) < m.duration_s - 1e-9]
            sample_base.append(len(sample_t))
            sample_taus.append(np.array(taus))
            sample_t.extend(t_acc + np.array(taus))
            sample_t.append(t_acc + m.duration_s)  # the termination sample
            t_acc += m.duration_s
    return _SampleGrid(sample_taus, sample_base, sample_t, np.array([len(x) for x in sample_taus], dtype=np.int64))


class _Flight:
    """The runs' progress through the plan: current maneuver and its start time, outcomes, samples."""

    def __init__(self, plan: _PlanArrays, grid: _SampleGrid, st: PlantState, record: bool) -> None:
        runs = len(st.psi)
        self.plan, self.grid, self.st = plan, grid, st
        self.rec = np.full((runs, len(grid.t), 6), np.nan) if record else None
        self.ptr = np.zeros(runs, dtype=np.int64)          # next interior sample of the current maneuver
        self.midx = np.zeros(runs, dtype=np.int64)
        self.tstart = np.zeros(runs)
        self.done = np.zeros(runs, dtype=bool)
        self.collided = np.zeros(runs, dtype=bool)
        self.t_col = np.full(runs, np.nan)
        self.t_done = np.full(runs, np.nan)

    def errors(self, idx: NDArray[np.int64], t: float) -> FloatArray:
        """Errors of runs `idx` at t in their current maneuver's reference frame."""
        p, st = self.plan, self.st
        mi = self.midx[idx]
        ref = _advance_many(p.start[mi], p.nu_r[mi], t - self.tstart[idx])
        c, s = np.cos(ref[:, 2]), np.sin(ref[:, 2])
        dp = st.pos[idx] - ref[:, 0:2]
        e = np.empty((len(idx), 6))
        e[:, 0:3] = st.nu[idx] - p.nu_r[mi]
        e[:, 3] = c * dp[:, 0] + s * dp[:, 1]
        e[:, 4] = -s * dp[:, 0] + c * dp[:, 1]
        e[:, 5] = st.psi[idx] - ref[:, 2]
        return e

    def end_errors(self, idx: NDArray[np.int64]) -> FloatArray:
        """Errors in the frame of the planned end pose: the frame the next maneuver is anchored in."""
        p, st = self.plan, self.st
        mi = self.midx[idx]
        c, s = np.cos(p.end_psi[mi]), np.sin(p.end_psi[mi])
        dp = st.pos[idx] - p.end_xy[mi]
        e = np.empty((len(idx), 6))
        e[:, 0:3] = st.nu[idx] - p.nu_r[mi]
        e[:, 3] = c * dp[:, 0] + s * dp[:, 1]
        e[:, 4] = -s * dp[:, 0] + c * dp[:, 1]
        e[:, 5] = st.psi[idx] - p.end_psi[mi]
        return e

    def _finished(self, act: NDArray[np.int64], t: float) -> NDArray[np.bool_]:
        """Which of the active runs `act` end their current maneuver at t (the termination rules)."""
        p, st = self.plan, self.st
        mi = self.midx[act]
        local = t - self.tstart[act]
        tc = p.term[mi]
        fin = local >= p.dur[mi] - 1e-9
        hd = tc == _TERM_CODE[HEADING]
        if hd.any():
            fin[hd] = p.turn_sign[mi[hd]] * (st.psi[act[hd]] - p.end_psi[mi[hd]]) >= 0.0
        cr = tc == _TERM_CODE[CROSSING]
        if cr.any():
            fin[cr] = np.einsum("ij,ij->i", st.pos[act[cr]] - p.end_xy[mi[cr]], p.leg_dir[mi[cr]]) >= 0.0
        fin |= local >= 3.0 * p.dur[mi] + 10.0          # a maneuver that never terminates gives up
        return fin

    def _next_maneuver(self, idx: NDArray[np.int64], t: float) -> None:
        """Runs `idx` end their maneuver at t: record the termination sample, start the next or complete."""
        if self.rec is not None:
            e = self.end_errors(idx)
            gi = np.array([self.grid.base[k] + len(self.grid.taus[k]) for k in self.midx[idx]])
            self.rec[idx, gi] = e
        self.midx[idx] += 1
        self.tstart[idx] = t
        self.ptr[idx] = 0
        fin_plan = self.midx[idx] >= self.plan.M
        if fin_plan.any():
            j = idx[fin_plan]
            self.done[j] = True
            self.t_done[j] = t
            self.midx[j] = self.plan.M - 1

    def terminate(self, t: float) -> None:
        """Apply the termination rules at t, possibly several maneuvers at once (e.g. zero-length turns)."""
        for _ in range(self.plan.M):
            act = np.flatnonzero(~self.done)
            if act.size == 0:
                break
            fin = self._finished(act, t)
            if not fin.any():
                break
            self._next_maneuver(act[fin], t)

    def record_samples(self, act: NDArray[np.int64], e: FloatArray, t: float) -> None:
        """Record the errors `e` of the active runs `act` that have reached their next interior sample."""
        if self.rec is None:
            return
        has = self.ptr[act] < self.grid.n_interior[self.midx[act]]
        if has.any():
            a2 = act[has]
            target = np.array([self.grid.taus[k][p] for k, p in zip(self.midx[a2], self.ptr[a2], strict=True)])
            hit = (t - self.tstart[a2]) >= target - 1e-9
            if hit.any():
                a3 = a2[hit]
                gi = np.array([self.grid.base[k] for k in self.midx[a3]]) + self.ptr[a3]
                self.rec[a3, gi] = e[has][hit]
                self.ptr[a3] += 1

    def force(self, act: NDArray[np.int64], e: FloatArray, max_thrust_n: float | None) -> FloatArray:
        """The per-trim LQR body force for every run (zero for runs no longer flying); wraps e's heading."""
        p = self.plan
        mi = self.midx[act]
        e[:, 5] = (e[:, 5] + np.pi) % (2 * np.pi) - np.pi        # wrap heading error in the controller only
        tau = p.tau_ss[mi] - np.einsum("nij,nj->ni", p.K[mi], e - p.e_off[mi])
        if max_thrust_n is not None:
            tau = saturate(tau, max_thrust_n)
        force = np.zeros((len(self.done), 2))
        force[act] = tau
        return force

    def check_collisions(self, act: NDArray[np.int64], clear: FloatArray, t: float, stop: bool) -> None:
        """Mark runs `act` with clearance `clear` <= 0 as collided (first time only); with `stop`, done."""
        hit_now = clear <= 0.0
        if hit_now.any():
            j = act[hit_now]
            new = ~self.collided[j]
            self.collided[j[new]] = True
            self.t_col[j[new]] = t
            if stop:
                self.done[j] = True


def fly_plan(
    trims: TrimLibrary, world: World, maneuvers: list[Maneuver], runs: int, seed: int,
    dt: float = 0.01, nu0: FloatArray | None = None, sample_dt: float | None = None,
    plant_trims: TrimLibrary | None = None, saturation: bool = True, stop_on_collision: bool = True,
) -> McResult:
    """Fly `maneuvers` from the world's start `runs` times with independent noise (seeded).

    `plant_trims` (default: `trims`) supplies the plant's model and noise, for model-mismatch tests.
    With `sample_dt`, errors are recorded at maneuver-local times k * sample_dt and at each
    maneuver's termination, matching planner.risk's sample grid.
    """
    if not maneuvers:
        raise ValueError("fly_plan needs at least one maneuver (the plan is empty)")
    if runs < 1:
        raise ValueError(f"fly_plan needs at least one run, got {runs}")
    t_wall = time.perf_counter()
    rng = np.random.default_rng(seed)
    ptrims = plant_trims or trims
    plant = Plant(ptrims.cfg.model, ptrims.cfg.noise.W(), runs, rng)
    start = world.start
    plant.reset(np.zeros(3) if nu0 is None else nu0, np.array([start.x_m, start.y_m]), np.array(start.psi_rad))
    plan = _plan_arrays(trims, maneuvers)
    fl = _Flight(plan, _sample_grid(maneuvers, sample_dt), plant.state, record=sample_dt is not None)
    max_thrust_n = trims.cfg.thruster.max_thrust_n if saturation else None
    st = plant.state
    t = 0.0
    step = 0
    while not fl.done.all() and t < plan.t_limit:
        fl.terminate(t)
        act = np.flatnonzero(~fl.done)
        if act.size == 0:
            break
        e = fl.errors(act, t)
        fl.record_samples(act, e, t)
        plant.step(fl.force(act, e, max_thrust_n), dt)
        step += 1
        t = step * dt
        fl.check_collisions(act, world.clearance(st.pos[act], t), t, stop_on_collision)
    return McResult(runs, fl.collided, fl.t_col, fl.t_done, fl.rec,
                    np.array(fl.grid.t) if sample_dt is not None else None, time.perf_counter() - t_wall)
