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

from hil_sim.plant import Plant, saturate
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
    t_wall = time.perf_counter()
    rng = np.random.default_rng(seed)
    cfg = trims.cfg
    ptrims = plant_trims or trims
    plant = Plant(ptrims.cfg.model, ptrims.cfg.noise.W(), runs, rng)
    start = world.start
    plant.reset(np.zeros(3) if nu0 is None else nu0, np.array([start.x_m, start.y_m]), np.array(start.psi_rad))

    M = len(maneuvers)
    letters = [m.letter if m.kind != "leg" else "b" for m in maneuvers]
    K = np.stack([trims[ch].K for ch in letters])              # (M, 2, 6)
    tau_ss = np.stack([trims[ch].tau_ss for ch in letters])    # (M, 2)
    e_off = np.stack([trims[ch].e_off for ch in letters])      # (M, 6)
    nu_r = np.array([m.nu_r for m in maneuvers])               # (M, 3)
    m_start = np.array([[m.start.x_m, m.start.y_m, m.start.psi_rad] for m in maneuvers])
    dur = np.array([m.duration_s for m in maneuvers])
    term = np.array([_TERM_CODE[m.termination] for m in maneuvers])
    end_psi = np.array([m.end.psi_rad for m in maneuvers])
    end_xy = np.array([[m.end.x_m, m.end.y_m] for m in maneuvers])
    leg_dir = np.stack([np.cos(m_start[:, 2]), np.sin(m_start[:, 2])], axis=1)
    turn_sign = np.sign(nu_r[:, 2])
    t_total = float(dur.sum())
    t_limit = 3.0 * t_total + 20.0

    # validation sample grid (maneuver-local times), global sample index per maneuver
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
    n_samp = len(sample_t)
    rec = np.full((runs, n_samp, 6), np.nan) if sample_dt is not None else None
    ptr = np.zeros(runs, dtype=np.int64)

    midx = np.zeros(runs, dtype=np.int64)
    tstart = np.zeros(runs)
    done = np.zeros(runs, dtype=bool)
    collided = np.zeros(runs, dtype=bool)
    t_col = np.full(runs, np.nan)
    t_done = np.full(runs, np.nan)
    st = plant.state

    def errors(idx: NDArray[np.int64], t: float) -> tuple[FloatArray, FloatArray]:
        mi = midx[idx]
        ref = _advance_many(m_start[mi], nu_r[mi], t - tstart[idx])
        c, s = np.cos(ref[:, 2]), np.sin(ref[:, 2])
        dp = st.pos[idx] - ref[:, 0:2]
        e = np.empty((len(idx), 6))
        e[:, 0:3] = st.nu[idx] - nu_r[mi]
        e[:, 3] = c * dp[:, 0] + s * dp[:, 1]
        e[:, 4] = -s * dp[:, 0] + c * dp[:, 1]
        e[:, 5] = st.psi[idx] - ref[:, 2]
        return e, ref

    def end_errors(idx: NDArray[np.int64]) -> FloatArray:
        # error in the frame of the planned end pose: the frame the next maneuver is anchored in
        mi = midx[idx]
        c, s = np.cos(end_psi[mi]), np.sin(end_psi[mi])
        dp = st.pos[idx] - end_xy[mi]
        e = np.empty((len(idx), 6))
        e[:, 0:3] = st.nu[idx] - nu_r[mi]
        e[:, 3] = c * dp[:, 0] + s * dp[:, 1]
        e[:, 4] = -s * dp[:, 0] + c * dp[:, 1]
        e[:, 5] = st.psi[idx] - end_psi[mi]
        return e

    t = 0.0
    step = 0
    while not done.all() and t < t_limit:
        # termination rules (possibly several maneuvers at once, e.g. zero-length turns)
        for _ in range(M):
            act = np.flatnonzero(~done)
            if act.size == 0:
                break
            mi = midx[act]
            local = t - tstart[act]
            tc = term[mi]
            fin = local >= dur[mi] - 1e-9
            hd = tc == 1
            if hd.any():
                fin[hd] = turn_sign[mi[hd]] * (st.psi[act[hd]] - end_psi[mi[hd]]) >= 0.0
            cr = tc == 2
            if cr.any():
                fin[cr] = np.einsum("ij,ij->i", st.pos[act[cr]] - end_xy[mi[cr]], leg_dir[mi[cr]]) >= 0.0
            fin |= local >= 3.0 * dur[mi] + 10.0          # a maneuver that never terminates gives up
            if not fin.any():
                break
            idx = act[fin]
            if rec is not None:
                e = end_errors(idx)
                gi = np.array([sample_base[k] + len(sample_taus[k]) for k in midx[idx]])
                rec[idx, gi] = e
            midx[idx] += 1
            tstart[idx] = t
            ptr[idx] = 0
            fin_plan = midx[idx] >= M
            if fin_plan.any():
                j = idx[fin_plan]
                done[j] = True
                t_done[j] = t
                midx[j] = M - 1
        act = np.flatnonzero(~done)
        if act.size == 0:
            break
        e, _ = errors(act, t)
        if rec is not None:
            mi = midx[act]
            local = t - tstart[act]
            nt = np.array([len(sample_taus[k]) for k in range(M)])[mi]
            has = ptr[act] < nt
            if has.any():
                a2 = act[has]
                target = np.array([sample_taus[k][p] for k, p in zip(midx[a2], ptr[a2], strict=True)])
                hit = (t - tstart[a2]) >= target - 1e-9
                if hit.any():
                    a3 = a2[hit]
                    gi = np.array([sample_base[k] for k in midx[a3]]) + ptr[a3]
                    rec[a3, gi] = e[has][hit]
                    ptr[a3] += 1
            del local
        mi = midx[act]
        e[:, 5] = (e[:, 5] + np.pi) % (2 * np.pi) - np.pi        # wrap heading error in the controller only
        tau = tau_ss[mi] - np.einsum("nij,nj->ni", K[mi], e - e_off[mi])
        if saturation:
            tau = saturate(tau, cfg.thruster.max_thrust_n)
        force = np.zeros((runs, 2))
        force[act] = tau
        plant.step(force, dt)
        t = (step + 1) * dt
        step += 1
        clear = world.clearance(st.pos[act], t)
        hit_now = clear <= 0.0
        if hit_now.any():
            j = act[hit_now]
            new = ~collided[j]
            collided[j[new]] = True
            t_col[j[new]] = t
            if stop_on_collision:
                done[j] = True
    samples = rec
    return McResult(runs, collided, t_col, t_done, samples,
                    np.array(sample_t) if sample_dt is not None else None, time.perf_counter() - t_wall)
