"""What a search returns and what bounds it: the typed status, the budget, the result. Pure."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from enum import Enum

from planner.maneuvers import Maneuver
from planner.plan import Plan
from planner.risk import PlanRisk


class Status(Enum):
    EXACT = "exact"
    TIMEOUT = "timeout"
    INFEASIBLE = "infeasible"
    INVALID_START = "invalid_start"
    INVALID_GOAL = "invalid_goal"

    @property
    def reason(self) -> str:
        """What the status means, in a sentence fragment for the command lines ('' for exact)."""
        return _REASONS.get(self.value, "")


_REASONS = {
    "invalid_start": "the start is inside an obstacle (with the hull's footprint) or outside the bounds",
    "invalid_goal": "no point of the goal region (its centre, or a point within 95 % of its radius) is clear of "
                    "the obstacles and the parked (zero-velocity) moving ones, with the hull's footprint, and inside "
                    "the bounds",
    "infeasible": "no plan of trims and waypoint maneuvers reaches the goal",
    "timeout": "the planning budget (deadline or max_expansions) ran out first",
}


@dataclass(frozen=True)
class Budget:
    """Search budget: node expansions, and optionally a deadline on an injected clock (ns)."""

    max_expansions: int = 20000
    deadline_ns: int | None = None
    clock_ns: Callable[[], int] | None = None

    def expired(self, expansions: int) -> bool:
        if expansions >= self.max_expansions:
            return True
        return self.deadline_ns is not None and self.clock_ns is not None and self.clock_ns() >= self.deadline_ns

    def share(self, frac: float) -> Budget:
        """The first `frac` of this budget: of its expansions, and of the time from now to its deadline."""
        deadline = self.deadline_ns
        if deadline is not None and self.clock_ns is not None:
            now = self.clock_ns()
            deadline = now + max(0, round(frac * (deadline - now)))
        # (dataclasses.replace: a caller's subclass, e.g. one that reports progress, carries over)
        return replace(self, max_expansions=max(1, math.floor(frac * self.max_expansions)), deadline_ns=deadline)

    def rest(self, used: int) -> Budget:
        """What is left after `used` expansions (the same deadline)."""
        return replace(self, max_expansions=max(0, self.max_expansions - used))


@dataclass(frozen=True)
class PlanResult:
    status: Status
    plan: Plan | None
    duration_s: float
    p_hit: float
    cost_s: float
    iterations: int            # expansions (paper: "iterations of the search algorithm")
    evaluations: int           # children whose risk was propagated
    generated: int             # children queued
    tree: tuple[tuple[Maneuver, ...], ...] = ()
    risk: PlanRisk | None = None
    # the heuristic weight of the search that ended it: an exact plan costs at most this times the optimum
    # within the framework (1: the optimum); cfg.fallback_weight when the fallback search found it
    heuristic_weight: float = 1.0
