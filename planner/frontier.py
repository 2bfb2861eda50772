"""The A* search tree's data (planner.search): evaluated partial plans, children queued unbuilt, and the
per-(map, goal) tables kept across replans. Pure."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from planner.heuristic import Heuristic
from planner.maneuvers import Maneuver, WaypointFan, make_trim, waypoint_pair
from planner.risk import StatState
from planner.trims import TrimDesign, TrimLibrary
from planner.world import Pose

FloatArray = NDArray[np.float64]

__all__ = ["Node", "Child", "Tables", "MAX_CACHED_CHILDREN"]


class Node:
    """An evaluated partial plan: its last extension's maneuvers, end pose, duration, error statistics
    and cost.  (Children wait in the queue unbuilt, as their parent and a Child.)"""

    __slots__ = ("parent", "maneuvers", "end", "T", "stats", "g", "depth")

    def __init__(self, parent: Node | None, maneuvers: tuple[Maneuver, ...], end: Pose, T: float,
                 stats: StatState, g: float = 0.0, depth: int = 0) -> None:
        self.parent = parent
        self.maneuvers = maneuvers
        self.end = end
        self.T = T
        self.stats = stats
        self.g = g
        self.depth = depth

    def plan_maneuvers(self) -> list[Maneuver]:
        out: list[Maneuver] = []
        node: Node | None = self
        while node is not None:
            out[:0] = node.maneuvers
            node = node.parent
        return out


class Child:
    """An extension of a pose, queued unbuilt: a fixed trim (`letter`), the arrival alignment with the
    turn in place `letter` for `align_s` seconds onto the goal heading, or entry `i` of the pose's
    waypoint fan (waypoint `wp` at (wx, wy), aligning turn `turn`).  Once popped it keeps its maneuvers
    and whether their reference is clear of the static map, so that a replan reaching the same pose
    (children are cached per pose, Tables.children) does not redo them."""

    __slots__ = ("letter", "fan", "i", "wp", "wx", "wy", "turn", "ms", "clear", "align_s")

    def __init__(self, letter: str | None, fan: WaypointFan | None = None, i: int = 0, wp: int = -1,
                 wx: float = 0.0, wy: float = 0.0, turn: TrimDesign | None = None,
                 align_s: float | None = None) -> None:
        self.letter = letter
        self.fan = fan
        self.i = i
        self.wp = wp
        self.wx = wx
        self.wy = wy
        self.turn = turn
        self.align_s = align_s
        self.ms: tuple[Maneuver, ...] | None = None
        self.clear: bool | None = None

    def maneuvers(self, trims: TrimLibrary, start: Pose, T_trim: float) -> tuple[Maneuver, ...]:
        if self.ms is None:
            if self.letter is not None and self.align_s is not None:
                # the arrival alignment: make_alignment's maneuver, its duration computed when it was queued
                self.ms = (make_trim(trims[self.letter], start, self.align_s, kind="align"),)
            elif self.letter is not None:
                self.ms = (make_trim(trims[self.letter], start, T_trim),)
            else:
                assert self.fan is not None and self.turn is not None
                self.ms = waypoint_pair(self.turn, trims["b"], start, self.fan, self.i, (self.wx, self.wy), self.wp)
        return self.ms


MAX_CACHED_CHILDREN = 10000  # per map: several replans' worth (under 1 kB each once built)


@dataclass(frozen=True)
class FrameworkBound:
    """What the maneuver framework adds to a geometric lower bound h_geo(p) on the time to reach the goal
    circle from p (Tables.h): every completion of a plan ending at p either

    (i)  has no waypoint maneuver: fixed trims of trim_s each (and, in the circle, an arrival alignment), so its
         trims alone reach the circle and it lasts at least trim_s * ceil(h_geo(p) / trim_s); or
    (ii) has a first waypoint maneuver, to waypoint k: its reference then passes through w_k (a leg ends on it),
         at least progress.time_s(|p - w_k|) from now (the progress lemma on the chord p -> w_k), and needs at
         least h(w_k) from there (any admissible h at w_k, the tables' h_wp).

    So  h(p) = max(h_geo(p), min((i), min over k of (ii)))  is admissible (k over the waypoints not at p: a
    pose's fan leaves out those within 1e-6 m).  (i) needs every fixed trim to last trim_s, as
    Planner._extensions makes them; its rounding has a 1e-6 relative margin for h_geo's rounding."""

    trim_s: float
    speed_mps: float
    slack_m: float

    def trims_only(self, h_geo: float) -> float:
        return self.trim_s * math.ceil(h_geo / self.trim_s - 1e-6)

    def raised(self, h_geo: float, via: float) -> float:
        """h_geo raised by the bound, given (ii)'s minimum `via` there; a zero or infinite h_geo stays."""
        if not 0.0 < h_geo < math.inf:
            return h_geo
        return max(h_geo, min(self.trims_only(h_geo), via))

    def via(self, x: float, y: float, wps: FloatArray, h_wp: FloatArray) -> float:
        """min over the waypoints k not at (x, y) of time_s(|p - w_k|) + h(w_k)."""
        d = np.hypot(wps[:, 0] - x, wps[:, 1] - y)
        t = np.maximum(d - self.slack_m, 0.0) / self.speed_mps + h_wp
        t = t[d >= 1e-6]
        return float(t.min()) if len(t) else math.inf

    def raise_many(self, xs: list[float], ys: list[float], h_geo: list[float], wps: FloatArray,
                   h_wp: FloatArray) -> list[float]:
        """The bound at many points at once, from geometric bounds h_geo there (Planner._extensions: the fixed
        trims' ends and their straight-line bounds)."""
        d = np.hypot(wps[None, :, 0] - np.array(xs)[:, None], wps[None, :, 1] - np.array(ys)[:, None])
        t = np.where(d >= 1e-6, np.maximum(d - self.slack_m, 0.0) / self.speed_mps + h_wp[None, :], np.inf)
        via = t.min(axis=1).tolist() if t.shape[1] else [math.inf] * len(xs)
        return [self.raised(h, v) for h, v in zip(h_geo, via, strict=True)]

    def raise_waypoints(self, wps: FloatArray, h_wp: list[float], rounds: int = 8) -> list[float]:
        """The waypoints' own h raised by the bound, using each other's (an admissible h at w_k keeps the
        bound at w_j admissible, so the rounds may use the raised values), `rounds` times or until none
        changes.  The goal's waypoint (last row) stays: its leg ends the plan."""
        h = np.array(h_wp, dtype=float)
        if len(h) < 2:
            return list(h_wp)
        d = np.hypot(wps[:, 0:1] - wps[None, :, 0], wps[:, 1:2] - wps[None, :, 1])
        chord = np.where(d >= 1e-6, np.maximum(d - self.slack_m, 0.0) / self.speed_mps, np.inf)
        geo = np.array(h_wp, dtype=float)
        trims = np.array([self.trims_only(v) if math.isfinite(v) else math.inf for v in geo])
        for _ in range(rounds):
            via = (chord + h[None, :]).min(axis=1)
            new = np.maximum(geo, np.minimum(trims, via))
            new[-1] = h[-1]
            if np.array_equal(new, h):
                break
            h = new
        return [float(v) for v in h]


@dataclass
class Tables:
    """Per (map, goal), kept across replans: heuristic, waypoints (also as lists), the heuristic at
    every waypoint and at other points asked for (trim ends, starts), and the children of the poses
    expanded (Planner._extensions).  With `framework`, h_wp and h are raised by FrameworkBound."""

    heur: Heuristic
    wps: FloatArray
    wx: list[float]
    wy: list[float]
    h_wp: list[float]
    h_at: dict[tuple[float, float], float] = field(default_factory=dict)
    children: dict[tuple[float, float, float], list[tuple[float, float, Child]]] = field(default_factory=dict)
    n_children: int = 0
    framework: FrameworkBound | None = None
    h_wp_arr: FloatArray = field(default_factory=lambda: np.zeros(0))

    def __post_init__(self) -> None:
        if self.framework is not None:
            self.h_wp = self.framework.raise_waypoints(self.wps, self.h_wp)
        self.h_wp_arr = np.array(self.h_wp, dtype=float)

    def h(self, p: Pose) -> float:
        """heur(p.xy()), raised by the framework bound when there is one; cached."""
        key = (p.x_m, p.y_m)
        hit = self.h_at.get(key)
        if hit is None:
            if len(self.h_at) > 50000:
                self.h_at.clear()
            hit = self.heur(p.xy())
            fw = self.framework
            if fw is not None and 0.0 < hit < math.inf:
                hit = fw.raised(hit, fw.via(p.x_m, p.y_m, self.wps, self.h_wp_arr))
            self.h_at[key] = hit
        return hit
