"""Failsafe policy as data (cause -> debounce -> action, with a fallback chain) and the monitor that applies it.

Each control cycle the loop evaluates one boolean *condition* per cause (autopilot.failsafe_conditions turns
ages, the plan's P(hit), the thruster's azimuth reports and the loop's miss count into conditions with the
[failsafe] thresholds) and passes them to `FailsafeMonitor.update`.  A cause is *raised* once its condition has been true
continuously for `debounce_ns` and *cleared* once it has been false continuously for
`clear_debounce_ns`; the raised causes form a set (`active`).  Each active cause asks for its
rule's action; the most severe one wins.  If the winner is *blocked* by an active cause (HOLD needs
a state estimate and a working thruster; ZERO_THRUST needs a thruster link to carry the zero) its
fallback is taken instead, along the chain SLOW -> HOLD -> ZERO_THRUST -> DISARM.  Every decision
carries its reasons, so every resulting mode change can be logged with one.

For the link timeouts (stale_state, gcs_lost, thruster_lost) the timeout *is* the debounce: the
condition is "the last message is older than the timeout", raised at once (debounce 0), so stale
state acts within stale_state_s plus one control period.
"""

from __future__ import annotations

import enum
from collections import deque
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

from autopilot.messages import Severity
from planner.errors import ConfigError
from planner.schema import Field, parse_table


class Action(enum.StrEnum):
    """Failsafe actions in increasing severity (the order of definition is the order of severity)."""

    NONE = "none"  # fly on
    REFUSE_PLAN = "refuse_plan"  # do not adopt the new plan: keep flying the current one, or hold without one
    SLOW = "slow"  # fly the same path at loop.slow_speed_fraction of the plan's speed (time-dilated reference)
    HOLD = "hold"  # station-keep at the current position, loop.hold_* (needs state and thruster)
    ZERO_THRUST = "zero_thrust"  # command zero thrust, stay armed
    DISARM = "disarm"  # zero thrust and disarm: only the operator re-arms

    @property
    def severity(self) -> int:
        return _SEVERITY[self]


_SEVERITY = {a: i for i, a in enumerate(Action)}


def text_severity(action: Action) -> Severity:
    """The STATUSTEXT severity of a raised failsafe that takes `action` (after the fallback chain), as ArduPilot Rover
    says its failsafes: CRITICAL when the vessel stops under way or disarms (zero_thrust, disarm; Rover's "EKF
    failsafe!"), WARNING when it holds, slows or keeps its plan (Rover's "GCS Failsafe", whose action is hold or RTL).
    A failsafe's clearing is INFO ("... Failsafe Cleared")."""
    return Severity.CRITICAL if action in (Action.ZERO_THRUST, Action.DISARM) else Severity.WARNING

CAUSES: tuple[str, ...] = ("stale_state", "position_lost", "gcs_lost", "thruster_lost", "thruster_fault", "azimuth_stuck",
                           "planner_failed", "planner_timeout", "risk_over_budget", "out_of_bounds", "loop_overrun")

# The condition the loop evaluates for each cause (docs/onboard.md's failsafe table is generated from this).
CAUSE_CONDITIONS: dict[str, str] = {
    "stale_state": "newest accepted estimator input older than stale_state_s",
    "position_lost": "newest accepted position (GNSS fix or ODOMETRY) older than position_lost_s, once there was one "
                     "(heading and yaw rate alone keep the estimate fresh but dead-reckoned; before the first position "
                     "the pre-arm check position_fresh refuses arming)",
    "gcs_lost": "no ground-station heartbeat for gcs_lost_s",
    "thruster_lost": "no thruster status for thruster_lost_s",
    "thruster_fault": "thruster status reports a fault code (not OK); the reason names it, e.g. `thruster_fault "
                      "OVERTEMP (code 1) -> zero_thrust`",
    "azimuth_stuck": "the reported azimuth is more than azimuth_stuck_tolerance_deg from where a thruster slewing at "
                     "[thruster] azimuth_rate_deg_s towards the commanded azimuth would be (AzimuthFollow), for "
                     "azimuth_stuck_s",
    "planner_failed": "the planner returned no plan (infeasible, invalid start or goal)",
    "planner_timeout": "the planner missed its deadline (loop.planner_deadline_s)",
    "risk_over_budget": "the plan's predicted P(collision) exceeds risk_budget (unknown counts as over)",
    "out_of_bounds": "the estimated position is outside the scenario's operating bounds",
    "loop_overrun": "at least loop_overrun_misses deadline misses within loop_overrun_window_s",
}

# What an action needs, as the causes that make it impossible, and where it falls back to.
DEFAULT_BLOCKED_BY: dict[Action, frozenset[str]] = {
    Action.SLOW: frozenset({"stale_state", "position_lost", "thruster_lost", "thruster_fault", "azimuth_stuck"}),
    Action.HOLD: frozenset({"stale_state", "position_lost", "thruster_lost", "thruster_fault", "azimuth_stuck"}),
    Action.ZERO_THRUST: frozenset({"thruster_lost"}),
}
DEFAULT_FALLBACK: dict[Action, Action] = {
    Action.REFUSE_PLAN: Action.HOLD,
    Action.SLOW: Action.HOLD,
    Action.HOLD: Action.ZERO_THRUST,
    Action.ZERO_THRUST: Action.DISARM,
}


@dataclass(frozen=True)
class Rule:
    """One row of the failsafe table: a cause, its raise and clear debounces, and the action it asks for."""

    cause: str
    debounce_ns: int
    action: Action
    clear_debounce_ns: int

    def __post_init__(self) -> None:
        object.__setattr__(self, "action", Action(self.action))
        if self.debounce_ns < 0 or self.clear_debounce_ns < 0:
            raise ValueError(f"rule {self.cause!r}: debounces must be >= 0")


@dataclass(frozen=True)
class FailsafePolicy:
    """The table of rules and the fallback chain (what blocks an action, and what replaces it)."""

    rules: tuple[Rule, ...]
    blocked_by: Mapping[Action, frozenset[str]] = field(default_factory=lambda: dict(DEFAULT_BLOCKED_BY))
    fallback: Mapping[Action, Action] = field(default_factory=lambda: dict(DEFAULT_FALLBACK))

    def __post_init__(self) -> None:
        causes = [r.cause for r in self.rules]
        if len(set(causes)) != len(causes):
            raise ValueError(f"one rule per cause, got {causes}")
        # the fallback chain must end: each step strictly more severe
        for a, b in self.fallback.items():
            if Action(b).severity <= Action(a).severity:
                raise ValueError(f"fallback of {a} must be more severe, got {b}")

    def rule(self, cause: str) -> Rule:
        for r in self.rules:
            if r.cause == cause:
                return r
        raise KeyError(cause)

    @property
    def causes(self) -> tuple[str, ...]:
        return tuple(r.cause for r in self.rules)


@dataclass(frozen=True)
class FailsafeDecision:
    """The outcome of one update: the active causes, the winning action and why."""

    t_ns: int
    active: frozenset[str]
    action: Action
    reasons: tuple[str, ...]
    newly_raised: frozenset[str] = frozenset()
    newly_cleared: frozenset[str] = frozenset()

    @property
    def changed(self) -> bool:
        return bool(self.newly_raised or self.newly_cleared)

    @property
    def reason(self) -> str:
        """One line for a mode change or a status text."""
        return "; ".join(self.reasons) if self.reasons else "no failsafe active"


class _CauseState:
    __slots__ = ("raw", "since_ns", "active")

    def __init__(self) -> None:
        self.raw = False
        self.since_ns = 0  # when `raw` last changed
        self.active = False


class FailsafeMonitor:
    """Debounces the conditions of every cause and picks the most severe action (see module docstring)."""

    def __init__(self, policy: FailsafePolicy) -> None:
        self.policy = policy
        self._state = {c: _CauseState() for c in policy.causes}
        self._started = False
        self.raised_count: dict[str, int] = dict.fromkeys(policy.causes, 0)
        self.history: deque[FailsafeDecision] = deque(maxlen=256)  # decisions that changed the active set
        self._withdrawn: set[str] = set()
        self._details: dict[str, str] = {}     # what an active cause's condition is (update's details)

    def withdraw(self, causes: Iterable[str]) -> None:
        """At the next update, clear these causes at once (no clear debounce) if their condition is false then:
        the loop withdraws a planner failure when the operator asks again (ReplanManager.retry)."""
        self._withdrawn.update(causes)

    @property
    def active(self) -> frozenset[str]:
        return frozenset(c for c, s in self._state.items() if s.active)

    def update(self, t_ns: int, conditions: Mapping[str, bool],
               details: Mapping[str, str] | None = None) -> FailsafeDecision:
        """Feed this cycle's conditions (missing causes keep their last value; unknown ones are a KeyError).

        `details` names what a true condition is, per cause (the thruster's fault: 'OVERTEMP (code 1)'); an active
        cause's reason carries the last detail given for it until it clears ('thruster_fault OVERTEMP (code 1) ->
        zero_thrust')."""
        for c in (*conditions, *(details or ())):
            if c not in self._state:
                raise KeyError(f"unknown failsafe cause {c!r} (known: {', '.join(self._state)})")
        for c, text in (details or {}).items():
            if conditions.get(c, self._state[c].raw):
                self._details[c] = text
        raised: set[str] = set()
        cleared: set[str] = set()
        for cause, st in self._state.items():
            raw = bool(conditions.get(cause, st.raw))
            if raw != st.raw or not self._started:
                st.raw, st.since_ns = raw, t_ns
            rule = self.policy.rule(cause)
            held = t_ns - st.since_ns
            if raw and not st.active and held >= rule.debounce_ns:
                st.active = True
                raised.add(cause)
                self.raised_count[cause] += 1
            elif not raw and st.active and (held >= rule.clear_debounce_ns or cause in self._withdrawn):
                st.active = False
                cleared.add(cause)
        self._withdrawn.clear()
        self._started = True
        active = self.active
        for c in cleared:
            self._details.pop(c, None)
        action, reasons = decide(self.policy, active, self._details)
        decision = FailsafeDecision(t_ns, active, action, reasons, frozenset(raised), frozenset(cleared))
        if decision.changed:
            self.history.append(decision)
        return decision


def decide(policy: FailsafePolicy, active: Iterable[str],
           details: Mapping[str, str] | None = None) -> tuple[Action, tuple[str, ...]]:
    """The most severe requested action of the `active` causes, after the fallback chain, with reasons (a cause
    with a detail is named with it: 'thruster_fault OVERTEMP (code 1) -> zero_thrust')."""
    active = frozenset(active)
    if not active:
        return Action.NONE, ()
    details = details or {}
    requests = sorted(((policy.rule(c).action, c) for c in active), key=lambda ac: (-ac[0].severity, ac[1]))
    reasons = [f"{c} {details[c]} -> {a}" if details.get(c) else f"{c} -> {a}" for a, c in requests]
    action = requests[0][0]
    while True:
        blockers = sorted(policy.blocked_by.get(action, frozenset()) & active)
        nxt = policy.fallback.get(action)
        if not blockers or nxt is None:
            break
        reasons.append(f"{action} impossible with {', '.join(blockers)} -> {nxt}")
        action = Action(nxt)
    return action, tuple(reasons)


# ----------------------------------------------------------------------------------------------
# The [failsafe] section
# ----------------------------------------------------------------------------------------------

_ACTIONS = tuple(a.value for a in Action if a is not Action.NONE)

FAILSAFE_FIELDS = (
    Field("stale_state_s", "s", "the state estimate is stale when its last accepted input is older than this",
          lo=0.02, hi=10.0, default=0.3),
    Field("stale_state_action", "-", "action on stale state", kind=str, choices=_ACTIONS, default="zero_thrust"),
    Field("position_lost_s", "s", "the position is lost when no GNSS fix or ODOMETRY position was accepted for this "
          "long (the estimate then runs on heading, yaw rate and the model alone)", lo=0.1, hi=60.0, default=2.0),
    Field("position_lost_action", "-", "action on a lost position (hold falls back to zero_thrust: station keeping "
          "needs a position)", kind=str, choices=_ACTIONS, default="zero_thrust"),
    Field("gcs_lost_s", "s", "the ground-station link is lost when no heartbeat arrived for this long",
          lo=0.5, hi=600.0, default=5.0),
    Field("gcs_lost_action", "-", "action on a lost ground-station link", kind=str, choices=_ACTIONS, default="hold"),
    Field("thruster_lost_s", "s", "the thruster link is lost when no status arrived for this long",
          lo=0.02, hi=10.0, default=0.5),
    Field("thruster_lost_action", "-", "action on a lost thruster link (zero_thrust falls back to disarm)",
          kind=str, choices=_ACTIONS, default="zero_thrust"),
    Field("thruster_fault_debounce_s", "s", "a thruster fault code must persist this long", lo=0.0, hi=10.0,
          default=0.2),
    Field("thruster_fault_action", "-", "action on a thruster fault", kind=str, choices=_ACTIONS,
          default="zero_thrust"),
    Field("azimuth_stuck_tolerance_deg", "deg", "azimuth_stuck: largest difference between the reported azimuth and "
          "where a thruster slewing at [thruster] azimuth_rate_deg_s towards the commands would be (180 with a "
          "full-circle thruster: never)",
          lo=1.0, hi=180.0, default=15.0),
    Field("azimuth_stuck_s", "s", "azimuth_stuck: the difference must stay above the tolerance this long",
          lo=0.05, hi=60.0, default=1.0),
    Field("azimuth_stuck_action", "-", "action on a stuck azimuth (as on a thruster fault)", kind=str,
          choices=_ACTIONS, default="zero_thrust"),
    Field("planner_failed_action", "-", "action when the planner finds no plan from where the vessel is",
          kind=str, choices=_ACTIONS, default="hold"),
    Field("planner_timeout_action", "-", "action when the planner misses its deadline (the old plan is kept)",
          kind=str, choices=_ACTIONS, default="slow"),
    Field("risk_budget", "-", "largest acceptable predicted P(collision) of a plan", lo=0.0, hi=1.0, default=0.05),
    Field("risk_action", "-", "action on a plan above the risk budget", kind=str,
          choices=("refuse_plan", "slow", "hold"), default="refuse_plan"),
    Field("out_of_bounds_debounce_s", "s", "the vessel must stay outside the operating bounds this long",
          lo=0.0, hi=60.0, default=1.0),
    Field("out_of_bounds_action", "-", "action on leaving the operating bounds", kind=str, choices=_ACTIONS,
          default="hold"),
    Field("loop_overrun_misses", "-", "deadline misses within loop_overrun_window_s that count as an overrun",
          kind=int, lo=1, hi=100_000, default=5),
    Field("loop_overrun_window_s", "s", "window over which loop deadline misses are counted", lo=0.1, hi=600.0,
          default=1.0),
    Field("loop_overrun_action", "-", "action on a loop overrun", kind=str, choices=_ACTIONS, default="hold"),
    Field("clear_s", "s", "a cause clears once its condition has been false this long", lo=0.0, hi=600.0,
          default=1.0),
)


def _ns(seconds: float) -> int:
    return round(seconds * 1e9)


@dataclass(frozen=True)
class FailsafeConfig:
    """Validated [failsafe] values; `policy()` turns them into the rule table."""

    stale_state_s: float = 0.3
    stale_state_action: str = "zero_thrust"
    position_lost_s: float = 2.0
    position_lost_action: str = "zero_thrust"
    gcs_lost_s: float = 5.0
    gcs_lost_action: str = "hold"
    thruster_lost_s: float = 0.5
    thruster_lost_action: str = "zero_thrust"
    thruster_fault_debounce_s: float = 0.2
    thruster_fault_action: str = "zero_thrust"
    azimuth_stuck_tolerance_deg: float = 15.0
    azimuth_stuck_s: float = 1.0
    azimuth_stuck_action: str = "zero_thrust"
    planner_failed_action: str = "hold"
    planner_timeout_action: str = "slow"
    risk_budget: float = 0.05
    risk_action: str = "refuse_plan"
    out_of_bounds_debounce_s: float = 1.0
    out_of_bounds_action: str = "hold"
    loop_overrun_misses: int = 5
    loop_overrun_window_s: float = 1.0
    loop_overrun_action: str = "hold"
    clear_s: float = 1.0

    def policy(self) -> FailsafePolicy:
        clear = _ns(self.clear_s)
        rows: list[tuple[str, float, str]] = [
            ("stale_state", 0.0, self.stale_state_action),
            ("position_lost", 0.0, self.position_lost_action),
            ("gcs_lost", 0.0, self.gcs_lost_action),
            ("thruster_lost", 0.0, self.thruster_lost_action),
            ("thruster_fault", self.thruster_fault_debounce_s, self.thruster_fault_action),
            ("azimuth_stuck", self.azimuth_stuck_s, self.azimuth_stuck_action),
            ("planner_failed", 0.0, self.planner_failed_action),
            ("planner_timeout", 0.0, self.planner_timeout_action),
            ("risk_over_budget", 0.0, self.risk_action),
            ("out_of_bounds", self.out_of_bounds_debounce_s, self.out_of_bounds_action),
            ("loop_overrun", 0.0, self.loop_overrun_action),
        ]
        return FailsafePolicy(tuple(Rule(c, _ns(d), Action(a), clear) for c, d, a in rows))


def failsafe_config_from_dict(section: Any, source: str = "<config>") -> FailsafeConfig:
    """Validate a [failsafe] table (None or missing keys: defaults)."""
    vals = parse_table({} if section is None else section, FAILSAFE_FIELDS, source, "failsafe")
    cfg = FailsafeConfig(**vals)
    if cfg.stale_state_action == "hold":
        raise ConfigError(f"{source}: 'failsafe.stale_state_action' cannot be 'hold' (holding needs a state estimate)")
    return cfg


def default_policy(cfg_section: Any = None, source: str = "<config>") -> FailsafePolicy:
    """The failsafe table built from a [failsafe] TOML section (None: all defaults)."""
    return failsafe_config_from_dict(cfg_section, source).policy()


# ----------------------------------------------------------------------------------------------
# Conditions from measurements
# ----------------------------------------------------------------------------------------------


def policy_markdown(policy: FailsafePolicy) -> str:
    """The failsafe table (cause, condition, debounce, action, fallback, clear) as markdown, for docs/onboard.md."""
    lines = ["| cause | condition | debounce | action | fallback chain | clears after |",
             "|---|---|---|---|---|---|"]
    for r in policy.rules:
        chain = []
        a = r.action
        while a in policy.fallback and policy.blocked_by.get(a):
            nxt = Action(policy.fallback[a])
            blockers = sorted(policy.blocked_by[a])
            who = blockers[0] if len(blockers) == 1 else ", ".join(blockers[:-1]) + " or " + blockers[-1]
            chain.append(f"`{nxt}` if {who}")
            a = nxt
        lines.append(f"| `{r.cause}` | {CAUSE_CONDITIONS.get(r.cause, '')} | {r.debounce_ns / 1e9:g} s | "
                     f"`{r.action}` | {'; then '.join(chain) if chain else '-'} | {r.clear_debounce_ns / 1e9:g} s |")
    return "\n".join(lines) + "\n"
