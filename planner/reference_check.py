"""The A* search's collision check of a maneuver's nominal reference (footprint included) against the
static and moving obstacles and the operating bounds, with broad phases on the clearance grid. Pure."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from planner.maneuvers import Maneuver
from planner.world import World

FloatArray = NDArray[np.float64]

COLLISION_STEP_M = 0.02      # spacing of the nominal-reference collision check along the path
COLLISION_STEP_S = 0.25      # ... and in time (turns in place barely move)


def reference_clear(world: World, ms: tuple[Maneuver, ...], t0: float) -> bool:
    """Nominal reference of the maneuvers (footprint included) clear of obstacles and inside bounds.

    The reference is sampled every COLLISION_STEP_M / COLLISION_STEP_S and each sample's clearance
    must be positive.  Without moving obstacles, broad phases on the static clearance grid first
    (World.clearance_field; clearance is 1-Lipschitz): a maneuver is clear if the grid's lower bound
    at its chord's middle exceeds half its path length (the path stays that close to the middle)
    or if it is far from every obstacle box; it collides if a sample's upper bound is negative;
    otherwise only the samples whose lower bound is not positive get the exact clearance.  The
    outcome is the exact check's.
    """
    if world.moving_edges.n_poly:
        t = t0
        for m in ms:
            taus, pts = samples(m)
            if float(world.clearance(pts, t + taus).min()) <= 0.0:
                return False
            t += m.duration_s
        return True
    grid = world.clearance_field()
    for m in ms:
        half = 0.5 * math.hypot(m.nu_r[0], m.nu_r[1]) * m.duration_s
        if grid.lower_bound(0.5 * (m.start.x_m + m.end.x_m), 0.5 * (m.start.y_m + m.end.y_m)) > half + 1e-9:
            continue
        if far_from_everything(world, m):
            continue
        _, pts = samples(m)
        lo, hi = grid.value_bounds(pts)
        if float(hi.min()) < -1e-9:
            return False  # some sample is certainly in collision
        unsure = lo <= 0.0
        if unsure.any() and float(world.clearance(pts[unsure]).min()) <= 0.0:
            return False
    return True


def far_from_everything(world: World, m: Maneuver) -> bool:
    """Broad phase: the maneuver's path (within a disc around its chord) is clear of every
    obstacle's bounding box and well inside the bounds' half-planes, so the fine check can be skipped."""
    r = world.footprint_radius_m
    cx, cy = 0.5 * (m.start.x_m + m.end.x_m), 0.5 * (m.start.y_m + m.end.y_m)
    speed = math.hypot(m.nu_r[0], m.nu_r[1])
    reach = 0.5 * speed * m.duration_s + r + 1e-6  # the path lies within half its length of the chord's middle
    if world.edges.n_poly and world.edges.candidate_list(cx, cy, reach):
        return False
    if world.bound_edges.n_poly:
        hp = world.bound_halfplanes
        if hp is None:
            return False
        # (the numpy test only where the scalar broad phase cannot show every distance > reach)
        if not world.inside_bounds_by(cx, cy, reach) and float(np.min(hp[0] @ np.array([cx, cy]) - hp[1])) <= reach:
            return False
    return True


def samples(m: Maneuver) -> tuple[FloatArray, FloatArray]:
    """Local times and reference positions of a maneuver's collision-check samples (both ends included)."""
    speed = math.hypot(m.nu_r[0], m.nu_r[1])
    n = max(1, int(math.ceil(max(m.duration_s * speed / COLLISION_STEP_M, m.duration_s / COLLISION_STEP_S))))
    step = m.duration_s / n
    if not 0.0 < step < math.inf:
        taus = np.linspace(0.0, m.duration_s, n + 1)
    else:
        # np.linspace(0, T, n + 1)'s arithmetic (arange times the step, the last set to T) without its overhead
        taus = np.arange(n + 1, dtype=np.float64)
        taus *= step
        taus[-1] = m.duration_s
    return taus, m.reference_xy(taus)
