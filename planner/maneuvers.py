"""Maneuvers of the maneuver automaton (paper III): fixed trims, aligning turns, waypoint legs, and the
arrival alignment onto a goal heading. Pure.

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


def displacement(nu: FloatArray | tuple[float, float, float], tau: float) -> tuple[float, float, float]:
    """Motion over `tau` seconds of constant body velocity `nu` = [u, v, r] in the start body frame:
    (bx, by, heading change).  advance rotates it onto the start pose."""
    u, v, r = float(nu[0]), float(nu[1]), float(nu[2])
    if abs(r) < 1e-12:
        return u * tau, v * tau, r * tau
    th = r * tau
    s, c = math.sin(th), math.cos(th)
    return (s * u + (c - 1.0) * v) / r, ((1.0 - c) * u + s * v) / r, r * tau


def advance(pose: Pose, nu: FloatArray | tuple[float, float, float], tau: float) -> Pose:
    """Reference pose after `tau` seconds of constant body velocity `nu` = [u, v, r] (scalar math)."""
    bx, by, dpsi = displacement(nu, tau)
    cp, sp = math.cos(pose.psi_rad), math.sin(pose.psi_rad)
    return Pose(pose.x_m + cp * bx - sp * by, pose.y_m + sp * bx + cp * by, pose.psi_rad + dpsi)


def displacement_arrays(nu: FloatArray | tuple[float, float, float],
                        tau: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """displacement at many times tau: the motion (bx, by, heading change) in the start body frame."""
    u, v, r = float(nu[0]), float(nu[1]), float(nu[2])
    if abs(r) < 1e-12:
        bx, by = u * tau, v * tau
    else:
        th = r * tau
        s, c = np.sin(th), np.cos(th)
        bx = (s * u + (c - 1.0) * v) / r
        by = ((1.0 - c) * u + s * v) / r
    return bx, by, r * tau


def _advance_arrays(pose: Pose, nu: FloatArray, tau: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    bx, by, dpsi = displacement_arrays(nu, tau)
    cp, sp = math.cos(pose.psi_rad), math.sin(pose.psi_rad)
    return pose.x_m + cp * bx - sp * by, pose.y_m + sp * bx + cp * by, pose.psi_rad + dpsi


@dataclass(frozen=True)
class Maneuver:
    """One maneuver of a plan: a trim flown for `duration_s` from `start`, ending by `termination`.

    kind: 'trim' (fixed duration from the library), 'turn' (aligning turn of computed duration
    before a waypoint leg), 'leg' (straight at U to a waypoint's crossing line), 'align' (turn in
    place of computed duration onto the goal heading on arrival, make_alignment).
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

    def reference_xy(self, tau: FloatArray) -> FloatArray:
        """The reference positions [x, y] at local times tau (k,) -> (k, 2): reference's first two columns."""
        x, y, _ = _advance_arrays(self.start, np.asarray(self.nu_r), np.asarray(tau, dtype=float))
        return np.stack([x, y], axis=-1)


def make_trim(trim: TrimDesign, start: Pose, duration_s: float, kind: str = "trim") -> Maneuver:
    """A trim maneuver; turns in place (u_r = 0, r_r != 0) end on heading (paper III-C)."""
    nu = (float(trim.nu_r[0]), float(trim.nu_r[1]), float(trim.nu_r[2]))
    end = advance(start, nu, duration_s)
    term = HEADING if nu[0] == 0.0 and nu[2] != 0.0 else TIME
    return Maneuver(kind, trim.letter, duration_s, start, end, term, nu)


ALIGN_TRIMS = ("d", "f")   # the turns in place that align on the goal heading on arrival
MIN_ALIGN_S = 1e-6         # an alignment shorter than this is not made (the heading is already there)


def alignment_duration(trim: TrimDesign, psi0_rad: float, heading_rad: float) -> float:
    """Time for the turn in place `trim` (r_r != 0) to turn from psi0 onto `heading` (mod 2 pi), in
    [0, 2 pi / |r_r|)."""
    r = float(trim.nu_r[2])
    period = 2.0 * math.pi / abs(r)
    tau = ((heading_rad - psi0_rad) / r) % period
    return 0.0 if tau >= period - MIN_ALIGN_S else tau


def make_alignment(trim: TrimDesign, start: Pose, heading_rad: float) -> Maneuver | None:
    """The arrival alignment: the turn in place `trim` ('d' or 'f') from `start` for the time that ends
    it on `heading_rad`, as make_trim builds it (kind 'align', HEADING termination); None when that
    time is below MIN_ALIGN_S."""
    tau = alignment_duration(trim, start.psi_rad, heading_rad)
    if tau < MIN_ALIGN_S:
        return None
    return make_trim(trim, start, tau, kind="align")


@dataclass(frozen=True)
class TurnCircle:
    """Constants of a turning trim's circle for aligning turns (align_duration), computed once per trim:
    the centre (bx, by) in the start body frame, rho sin(gamma), rho cos(gamma) and the period."""

    letter: str
    nu: tuple[float, float, float]
    bx: float
    by: float
    rho_sin: float
    rho_cos: float
    period: float

    @staticmethod
    def of(trim: TrimDesign) -> TurnCircle | None:
        """None for a trim that does not turn (r = 0: it never aligns)."""
        u, v, r = float(trim.nu_r[0]), float(trim.nu_r[1]), float(trim.nu_r[2])
        if r == 0.0:
            return None
        rho = math.hypot(u, v) / abs(r)
        gamma = math.atan2(-u / r, v / r)
        return TurnCircle(trim.letter, (u, v, r), -v / r, u / r, rho * math.sin(gamma), rho * math.cos(gamma),
                          2.0 * math.pi / abs(r))


@dataclass(frozen=True)
class WaypointFan:
    """Aligning turns from one start pose (waypoint_fan), ordered by target and then by turn: target
    index, turn index, turn duration tau, turn end pose (x1, y1, psi1), the legs from there as
    arrays (starts, ends: (k, 2)) and their lengths."""

    target: list[int]
    turn: list[int]
    tau: list[float]
    x1: list[float]
    y1: list[float]
    psi1: list[float]
    starts: FloatArray
    ends: FloatArray
    leg_m: list[float]


def waypoint_fan(turns: list[TurnCircle], start: Pose, targets: FloatArray,
                 skip_within_m: float | None = None) -> WaypointFan:
    """The aligning turn with each of `turns` from `start` towards each target (rows of `targets`) that
    can be aligned, its end pose and the leg from there to the target; targets within `skip_within_m`
    of the start are left out.

    Scalar arithmetic in one loop (the closed form of align_duration, the kinematics of advance), the leg
    lengths in one vectorised call.  This is the implementation of align_duration and
    make_waypoint_maneuver, so the search's children and parsed plans are the same numbers.
    """
    x0, y0, psi0 = start.x_m, start.y_m, start.psi_rad
    c0, s0 = math.cos(psi0), math.sin(psi0)
    cos, atan2, asin, hypot, pi = math.cos, math.atan2, math.asin, math.hypot, math.pi
    # per turn: its index, circle centre and constants (unpacked once per call)
    circles = [(j, x0 + c0 * t.bx - s0 * t.by, y0 + s0 * t.bx + c0 * t.by, t.rho_sin, t.rho_cos + 1e-9, t.nu[0], t.nu[1],
                t.nu[2], t.period, t.period - 1e-9) for j, t in enumerate(turns)]
    out_k: list[int] = []
    out_j: list[int] = []
    out_tau: list[float] = []
    out_x: list[float] = []
    out_y: list[float] = []
    out_psi: list[float] = []
    for k, (wx, wy) in enumerate(targets.tolist()):
        if skip_within_m is not None and hypot(wx - x0, wy - y0) < skip_within_m:
            continue
        for j, cx, cy, rho_sin, ahead, u, v, r, period, wrap in circles:
            dx, dy = wx - cx, wy - cy
            dist = hypot(dx, dy)
            if dist < 1e-12:
                continue
            ratio = rho_sin / dist
            if abs(ratio) > 1.0:
                continue  # the target is inside the turning circle
            delta = atan2(dy, dx)
            a = asin(ratio)
            best: float | None = None
            for psi in (delta - a, delta - pi + a):      # the two headings pointing the vessel's line at it
                if dist * cos(delta - psi) <= ahead:
                    continue  # the target would be behind the vessel
                tau = ((psi - psi0) / r) % period
                if tau > wrap:
                    tau = 0.0
                if best is None or tau < best:
                    best = tau
            if best is None:
                continue
            bx, by, dpsi = displacement((u, v, r), best)  # the turn's end pose, as advance(start, nu, best)
            out_k.append(k)
            out_j.append(j)
            out_tau.append(best)
            out_x.append(x0 + c0 * bx - s0 * by)
            out_y.append(y0 + s0 * bx + c0 * by)
            out_psi.append(psi0 + dpsi)
    starts = np.array([out_x, out_y]).T.reshape(-1, 2)
    ends = np.asarray(targets, dtype=float)[out_k].reshape(-1, 2)
    legs: list[float] = np.hypot(ends[:, 0] - starts[:, 0], ends[:, 1] - starts[:, 1]).tolist()
    return WaypointFan(out_k, out_j, out_tau, out_x, out_y, out_psi, starts, ends, legs)


def align_duration(trim: TrimDesign, start: Pose, target: FloatArray) -> float | None:
    """Shortest tau >= 0 after which the heading of the turn `trim` points at `target` (paper III-B).

    Closed form: in a trim the vessel runs on a circle about C = p0 + R(psi0) [-v/r, u/r] with
    p - C = R(psi) [v/r, -u/r] = rho e(psi + gamma).  With D = W - C = |D| e(delta), the heading
    psi points at W iff |D| sin(delta - psi) = rho sin(gamma) and |D| cos(delta - psi) > rho cos(gamma).
    Returns None if no heading does (the target is inside the turning circle).  (Computed by waypoint_fan.)
    """
    circle = TurnCircle.of(trim)
    if circle is None:
        return None
    fan = waypoint_fan([circle], start, np.array([[float(target[0]), float(target[1])]]))
    return fan.tau[0] if fan.tau else None


def waypoint_pair(turn: TrimDesign, leg: TrimDesign, start: Pose, fan: WaypointFan, i: int, target_xy: tuple[float, float],
                  index: int) -> tuple[Maneuver, Maneuver]:
    """The maneuvers of entry i of a waypoint fan from `start`: the aligning turn (as make_trim with its
    duration) and the straight leg at U to the target, waypoint `index`, ending on its crossing line."""
    nu = (float(turn.nu_r[0]), float(turn.nu_r[1]), float(turn.nu_r[2]))
    p = Pose(fan.x1[i], fan.y1[i], fan.psi1[i])
    term = HEADING if nu[0] == 0.0 and nu[2] != 0.0 else TIME
    m_turn = Maneuver("turn", turn.letter, fan.tau[i], start, p, term, nu)
    m_leg = Maneuver("leg", "w", fan.leg_m[i] / leg.u_r, p, Pose(target_xy[0], target_xy[1], p.psi_rad), CROSSING,
                     (float(leg.nu_r[0]), float(leg.nu_r[1]), float(leg.nu_r[2])), waypoint=index)
    return m_turn, m_leg


def make_waypoint_maneuver(turn: TrimDesign, leg: TrimDesign, start: Pose, target: FloatArray,
                           index: int) -> tuple[Maneuver, Maneuver] | None:
    """Aligning turn with `turn` then a straight leg at U ending on the waypoint's crossing line."""
    circle = TurnCircle.of(turn)
    if circle is None:
        return None
    xy = (float(target[0]), float(target[1]))
    fan = waypoint_fan([circle], start, np.array([xy]))
    if not fan.tau or fan.leg_m[0] < 1e-6:
        return None
    return waypoint_pair(turn, leg, start, fan, 0, xy, index)
