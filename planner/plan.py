"""Plan representation (paper III): maneuver list plus the code string, e.g. 'c(cw)c(aw)'. Pure.

Grammar:

    plan      = { trim | waypoint } [ alignment ]
    trim      = 'a' .. 'i'                    a fixed trim of the library's duration
    waypoint  = '(' T 'w' [ N ] ')'           an aligning turn with trim T (a, c, d, f, g or i), then a
                                              straight leg at U to waypoint N of the waypoint library
                                              (N omitted: the goal)
    alignment = '[' ( 'd' | 'f' ) ']'         the arrival alignment: a turn in place with d or f onto the
                                              goal heading (its duration follows from the pose and the
                                              heading, so parsing it needs the goal heading)

`Plan.code()` writes indices except for the goal, so that the string parses back to the same plan;
`Plan.paper_code()` drops them, as the paper prints plans (an alignment prints as in the code).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from planner.errors import PlanParseError
from planner.maneuvers import ALIGN_TRIMS, Maneuver, make_alignment, make_trim, make_waypoint_maneuver
from planner.trims import TrimLibrary
from planner.vessel import TRIM_LETTERS
from planner.world import Pose

FloatArray = NDArray[np.float64]

_TOKEN = re.compile(r"\s*(?:(?P<trim>[a-i])|\((?P<turn>[a-i])w(?P<idx>\d*)\)|\[(?P<align>[a-i])\])")


@dataclass(frozen=True)
class Plan:
    maneuvers: tuple[Maneuver, ...]
    goal_index: int

    @property
    def duration_s(self) -> float:
        return float(sum(m.duration_s for m in self.maneuvers))

    def code(self) -> str:
        out = []
        for m in self.maneuvers:
            if m.kind == "trim":
                out.append(m.letter)
            elif m.kind == "align":
                out.append("[" + m.letter + "]")
            elif m.kind == "turn":
                out.append("(" + m.letter)
            else:
                idx = "" if m.waypoint == self.goal_index else str(m.waypoint)
                out.append("w" + idx + ")")
        return "".join(out)

    def paper_code(self) -> str:
        return re.sub(r"w\d+\)", "w)", self.code())

    def reference(self, dt_s: float = 0.5) -> FloatArray:
        """Reference trajectory rows [t_s, x_m, y_m, psi_rad] every dt_s and at every maneuver end."""
        rows: list[list[float]] = []
        t0 = 0.0
        for m in self.maneuvers:
            if m.duration_s <= 1e-12:
                if not rows:  # a zero-length aligning turn adds no row of its own (only the start)
                    rows.append([t0, m.start.x_m, m.start.y_m, m.start.psi_rad])
                continue
            n = max(1, int(np.ceil(m.duration_s / dt_s - 1e-9)))
            taus = np.linspace(0.0, m.duration_s, n + 1)
            ref = m.reference(taus)
            start = 0 if not rows else 1
            for k in range(start, len(taus)):
                rows.append([t0 + taus[k], ref[k, 0], ref[k, 1], ref[k, 2]])
            t0 += m.duration_s
        if not rows:
            return np.zeros((0, 4))
        return np.array(rows)


def parse_plan(code: str, trims: TrimLibrary, start: Pose, waypoints: FloatArray | None = None,
               goal_index: int | None = None, trim_duration_s: float | None = None,
               goal_heading_rad: float = math.nan) -> Plan:
    """Build the maneuvers of `code` from `start`; raise PlanParseError naming what is wrong.
    `goal_heading_rad` (NaN: the goal has none) is what an arrival alignment '[d]' / '[f]' turns onto."""
    text = code.strip()
    if not text:
        raise PlanParseError("the plan code is empty (expected letters a-i and waypoint maneuvers like '(cw)')")
    T = trims.cfg.planner.trim_duration_s if trim_duration_s is None else trim_duration_s
    wps = np.zeros((0, 2)) if waypoints is None else np.asarray(waypoints, dtype=float)
    gi = len(wps) - 1 if goal_index is None else goal_index
    pos = 0
    pose = start
    ms: list[Maneuver] = []
    while pos < len(text):
        match = _TOKEN.match(text, pos)
        if match is None:
            bad = text[pos:].strip()[:12]
            raise PlanParseError(
                f"plan code {code!r}: cannot read {bad!r} at position {pos} "
                f"(expected a trim letter from '{TRIM_LETTERS}', a waypoint maneuver like '(cw)' or '(aw3)', "
                f"or an arrival alignment '[d]' or '[f]')")
        pos = match.end()
        if match.group("align"):
            letter = match.group("align")
            if letter not in ALIGN_TRIMS:
                raise PlanParseError(f"plan code {code!r}: '[{letter}]' is not an arrival alignment "
                                     f"(only the turns in place '[d]' and '[f]' are)")
            if math.isnan(goal_heading_rad):
                raise PlanParseError(f"plan code {code!r}: '[{letter}]' turns onto the goal heading, "
                                     "and this goal has no heading")
            if pos < len(text.rstrip()):
                raise PlanParseError(f"plan code {code!r}: the arrival alignment '[{letter}]' must end the plan")
            al = make_alignment(trims[letter], pose, goal_heading_rad)
            if al is None:
                raise PlanParseError(f"plan code {code!r}: '[{letter}]' has nothing to turn, the heading "
                                     f"{math.degrees(pose.psi_rad):.1f} deg is already the goal's")
            ms.append(al)
            pose = al.end
            continue
        if match.group("trim"):
            m = make_trim(trims[match.group("trim")], pose, T)
            ms.append(m)
            pose = m.end
            continue
        turn = match.group("turn")
        if turn in "beh":
            raise PlanParseError(f"plan code {code!r}: '{turn}' does not turn, so it cannot align a waypoint maneuver")
        idx = gi if match.group("idx") == "" else int(match.group("idx"))
        if not 0 <= idx < len(wps):
            raise PlanParseError(f"plan code {code!r}: waypoint {idx} does not exist (the library has {len(wps)})")
        pair = make_waypoint_maneuver(trims[turn], trims["b"], pose, wps[idx], idx)
        if pair is None:
            raise PlanParseError(
                f"plan code {code!r}: waypoint {idx} at ({wps[idx][0]:.2f}, {wps[idx][1]:.2f}) m cannot be "
                f"reached by turning with '{turn}' from ({pose.x_m:.2f}, {pose.y_m:.2f}) m")
        ms.extend(pair)
        pose = pair[1].end
    return Plan(tuple(ms), gi)
