"""The A* search tree's data (planner.search): evaluated partial plans, children queued unbuilt, and the
per-(map, goal) tables kept across replans. Pure."""

from __future__ import annotations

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


@dataclass
class Tables:
    """Per (map, goal), kept across replans: heuristic, waypoints (also as lists), the heuristic at
    every waypoint and at other points asked for (trim ends, starts), and the children of the poses
    expanded (Planner._extensions)."""

    heur: Heuristic
    wps: FloatArray
    wx: list[float]
    wy: list[float]
    h_wp: list[float]
    h_at: dict[tuple[float, float], float] = field(default_factory=dict)
    children: dict[tuple[float, float, float], list[tuple[float, float, Child]]] = field(default_factory=dict)
    n_children: int = 0

    def h(self, p: Pose) -> float:
        """heur(p.xy()), cached."""
        key = (p.x_m, p.y_m)
        hit = self.h_at.get(key)
        if hit is None:
            if len(self.h_at) > 50000:
                self.h_at.clear()
            hit = self.h_at[key] = self.heur(p.xy())
        return hit
