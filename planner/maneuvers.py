"""Maneuvers of the maneuver automaton (paper III): fixed trims, aligning turns, waypoint legs. Pure.

Reference kinematics inside a trim with constant body velocity (u, v, r), from pose (p, psi):
    theta = r tau,  p(tau) = p + R(psi) (1/r) [[sin th, cos th - 1], [1 - cos th, sin th]] [u, v]
(T [u, v] when r = 0), psi(tau) = psi + theta  (analytic-risk.md 6.3).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from planner.trims import TrimDesign
from planner.world import Pose

FloatArray = NDArray[np.float64]

TIME, HEADING, CROSSING = "time", "heading", "crossing"

# Which error coordinate each termination rule zeroes (analytic-risk.md 3): x_e = 3, psi_e = 5.
PROJECTED_INDEX = {TIME: None, HEADING: 5, CROSSING: 3}

LEG_TRIM = "b"  # waypoint legs are driven at (U, 0)


def advance(pose: Pose, nu: FloatArray | tuple[float, float, float], tau: float) -> Pose:
    """Reference pose after `tau` seconds of constant body velocity `nu` = [u, v, r] (scalar math)."""
    u, v, r = float(nu[0]), float(nu[1]), float(nu[2])
    if abs(r) < 1e-12:
        bx, by = u * tau, v * tau
    else:
        th = r * tau
        s, c = math.sin(th), math.cos(th)
        bx = (s * u + (c - 1.0) * v) / r
        by = ((1.0 - c) * u + s * v) / r
    cp, sp = math.cos(pose.psi_rad), math.sin(pose.psi_rad)
    return Pose(pose.x_m + cp * bx - sp * by, pose.y_m + sp * bx + cp * by, pose.psi_rad + r * tau)


def _advance_arrays(pose: Pose, nu: FloatArray, tau: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    u, v, r = float(nu[0]), float(nu[1]), float(nu[2])
    if abs(r) < 1e-12:
        bx, by = u * tau, v * tau
    else:
        th = r * tau
        s, c = np.sin(th), np.cos(th)
        bx = (s * u + (c - 1.0) * v) / r
        by = ((1.0 - c) * u + s * v) / r
    cp, sp = math.cos(pose.psi_rad), math.sin(pose.psi_rad)
    return pose.x_m + cp * bx - sp * by, pose.y_m + sp * bx + cp * by, pose.psi_rad + r * tau


@dataclass(frozen=True)
class Maneuver:
    """One maneuver of a plan: a trim flown for `duration_s` from `start`, ending by `termination`.

    kind: 'trim' (fixed duration from the library), 'turn' (aligning turn of computed duration
    before a waypoint leg), 'leg' (straight at U to a waypoint's crossing line).
    """

    kind: str
    letter: str
    duration_s: float
    start: Pose
    end: Pose
    termination: str
    nu_r: tuple[float, float, float]
    waypoint: int | None = None

    def reference(self, tau: FloatArray) -> FloatArray:
        """Reference poses [x, y, psi] at local times tau (k,) -> (k, 3)."""
        x, y, psi = _advance_arrays(self.start, np.asarray(self.nu_r), np.asarray(tau, dtype=float))
        return np.stack([x, y, psi], axis=-1)


def make_trim(trim: TrimDesign, start: Pose, duration_s: float, kind: str = "trim") -> Maneuver:
    """A trim maneuver; turns in place (u_r = 0, r_r != 0) end on heading (paper III-C)."""
    nu = (float(trim.nu_r[0]), float(trim.nu_r[1]), float(trim.nu_r[2]))
    end = advance(start, nu, duration_s)
    term = HEADING if nu[0] == 0.0 and nu[2] != 0.0 else TIME
    return Maneuver(kind, trim.letter, duration_s, start, end, term, nu)


def align_duration(trim: TrimDesign, start: Pose, target: FloatArray) -> float | None:
    """Shortest tau >= 0 after which the heading of the turn `trim` points at `target` (paper III-B).

    Closed form: in a trim the vessel runs on a circle about C = p0 + R(psi0) [-v/r, u/r] with
    p - C = R(psi) [v/r, -u/r] = rho e(psi + gamma).  With D = W - C = |D| e(delta), the heading
    psi points at W iff |D| sin(delta - psi) = rho sin(gamma) and |D| cos(delta - psi) > rho cos(gamma).
    Returns None if no heading does (the target is inside the turning circle).
    """
    u, v, r = float(trim.nu_r[0]), float(trim.nu_r[1]), float(trim.nu_r[2])
    if r == 0.0:
        return None
    c0, s0 = math.cos(start.psi_rad), math.sin(start.psi_rad)
    bx, by = -v / r, u / r                                   # centre in the start body frame
    cx, cy = start.x_m + c0 * bx - s0 * by, start.y_m + s0 * bx + c0 * by
    rho = math.hypot(u, v) / abs(r)
    gamma = math.atan2(-u / r, v / r)
    dx, dy = float(target[0]) - cx, float(target[1]) - cy
    dist = math.hypot(dx, dy)
    if dist < 1e-12:
        return None
    ratio = rho * math.sin(gamma) / dist
    if abs(ratio) > 1.0:
        return None
    delta = math.atan2(dy, dx)
    a = math.asin(ratio)
    period = 2.0 * math.pi / abs(r)
    best: float | None = None
    for psi in (delta - a, delta - math.pi + a):
        if dist * math.cos(delta - psi) <= rho * math.cos(gamma) + 1e-9:
            continue  # the target would be behind the vessel
        tau = ((psi - start.psi_rad) / r) % period
        if tau > period - 1e-9:
            tau = 0.0
        if best is None or tau < best:
            best = tau
    return best


def make_waypoint_maneuver(turn: TrimDesign, leg: TrimDesign, start: Pose, target: FloatArray,
                           index: int) -> tuple[Maneuver, Maneuver] | None:
    """Aligning turn with `turn` then a straight leg at U ending on the waypoint's crossing line."""
    tau = align_duration(turn, start, target)
    if tau is None:
        return None
    m_turn = make_trim(turn, start, tau, kind="turn")
    p = m_turn.end
    dist = float(np.hypot(target[0] - p.x_m, target[1] - p.y_m))
    if dist < 1e-6:
        return None
    leg_time = dist / leg.u_r
    end = Pose(float(target[0]), float(target[1]), p.psi_rad)
    m_leg = Maneuver("leg", "w", leg_time, p, end, CROSSING,
                     (float(leg.nu_r[0]), float(leg.nu_r[1]), float(leg.nu_r[2])), waypoint=index)
    return m_turn, m_leg
