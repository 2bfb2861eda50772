"""Failsafe policy as data: debounce, clear, the active set, the most severe action wins, the fallback chain."""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from autopilot.failsafe import (
    CAUSES,
    FAILSAFE_FIELDS,
    Action,
    FailsafeConfig,
    FailsafeMonitor,
    FailsafePolicy,
    Rule,
    decide,
    default_policy,
    failsafe_config_from_dict,
)
from autopilot.failsafe_conditions import AzimuthFollow, MissWindow, cycle_conditions, link_conditions, risk_condition
from autopilot.messages import NavState
from planner.errors import ConfigError

MS = 1_000_000
S = 1_000_000_000


def test_actions_are_ordered_by_severity() -> None:
    assert [a.value for a in sorted(Action, key=lambda a: a.severity)] == [
        "none", "refuse_plan", "slow", "hold", "zero_thrust", "disarm"]
    assert Action.HOLD == "hold"  # a str too, for logs


def test_default_policy_has_one_rule_per_cause_with_the_documented_numbers() -> None:
    p = default_policy(None)
    assert set(p.causes) == set(CAUSES)
    assert p.rule("stale_state") == Rule("stale_state", 0, Action.ZERO_THRUST, S)
    assert p.rule("gcs_lost").action == Action.HOLD
    assert p.rule("thruster_fault").debounce_ns == 200 * MS
    assert p.rule("out_of_bounds").debounce_ns == S
    assert p.rule("risk_over_budget").action == Action.REFUSE_PLAN
    assert p.rule("planner_timeout").action == Action.SLOW
    cfg = failsafe_config_from_dict({})
    assert (cfg.stale_state_s, cfg.gcs_lost_s, cfg.risk_budget) == (0.3, 5.0, 0.05)


def test_policy_from_a_toml_section_and_its_errors() -> None:
    section = tomllib.loads('[failsafe]\nstale_state_s = 0.2\nrisk_action = "hold"\nclear_s = 2.5\n')["failsafe"]
    p = default_policy(section, "boat.toml")
    assert p.rule("risk_over_budget").action == Action.HOLD
    assert p.rule("gcs_lost").clear_debounce_ns == 2_500 * MS
    with pytest.raises(ConfigError, match=r"boat.toml: 'failsafe.gcs_lost_s' = 0.1 is out of range"):
        default_policy({"gcs_lost_s": 0.1}, "boat.toml")
    with pytest.raises(ConfigError, match="unknown key 'failsafe.stale_s'"):
        default_policy({"stale_s": 1.0}, "boat.toml")
    with pytest.raises(ConfigError, match="risk_action"):
        default_policy({"risk_action": "disarm"}, "boat.toml")
    with pytest.raises(ConfigError, match="holding needs a state estimate"):
        default_policy({"stale_state_action": "hold"}, "boat.toml")


def test_every_field_has_unit_range_doc_and_default() -> None:
    for f in FAILSAFE_FIELDS:
        assert f.unit and f.doc and f.default is not None, f.key
        assert f.describe_range()


def test_debounce_raise_and_clear_with_newly_raised_and_cleared() -> None:
    mon = FailsafeMonitor(default_policy(None))
    d = mon.update(0, {"out_of_bounds": True})
    assert d.action == Action.NONE and not d.active
    d = mon.update(999 * MS, {"out_of_bounds": True})
    assert d.action == Action.NONE
    d = mon.update(S, {"out_of_bounds": True})
    assert d.active == {"out_of_bounds"} and d.newly_raised == {"out_of_bounds"} and d.action == Action.HOLD
    assert d.reasons == ("out_of_bounds -> hold",)
    d = mon.update(1_100 * MS, {"out_of_bounds": False})
    assert d.active == {"out_of_bounds"} and not d.changed  # clears only after 1 s false
    d = mon.update(2_100 * MS, {})  # missing: unchanged (still false)
    assert d.newly_cleared == {"out_of_bounds"} and d.action == Action.NONE and d.reason == "no failsafe active"
    assert mon.raised_count["out_of_bounds"] == 1
    assert len(mon.history) == 2


def test_a_flickering_condition_restarts_its_debounce() -> None:
    mon = FailsafeMonitor(default_policy(None))
    for k in range(30):  # true 0.5 s, false one cycle, ...
        d = mon.update(k * 50 * MS, {"out_of_bounds": (k % 11) != 10})
        assert d.action == Action.NONE


def test_active_causes_are_a_set_and_the_most_severe_wins() -> None:
    mon = FailsafeMonitor(default_policy(None))
    d = mon.update(0, {"gcs_lost": True, "planner_timeout": True, "risk_over_budget": True})
    assert d.active == {"gcs_lost", "planner_timeout", "risk_over_budget"}
    assert d.action == Action.HOLD
    assert d.reasons[0] == "gcs_lost -> hold"
    d = mon.update(50 * MS, {"gcs_lost": False})
    assert d.action == Action.HOLD  # gcs_lost still debouncing its clear
    d = mon.update(1_050 * MS, {"gcs_lost": False})
    assert d.newly_cleared == {"gcs_lost"} and d.action == Action.SLOW


def test_fallback_chain_when_the_action_is_impossible() -> None:
    p = default_policy(None)
    assert decide(p, {"gcs_lost", "stale_state"})[0] == Action.ZERO_THRUST
    action, reasons = decide(p, {"planner_timeout", "thruster_fault"})
    assert action == Action.ZERO_THRUST
    action, reasons = decide(p, {"gcs_lost", "thruster_lost"})
    assert action == Action.DISARM  # hold -> zero thrust -> disarm: no link to carry a zero
    assert reasons == ("thruster_lost -> zero_thrust", "gcs_lost -> hold",
                       "zero_thrust impossible with thruster_lost -> disarm")
    slow_only = FailsafePolicy((Rule("planner_timeout", 0, Action.SLOW, 0), Rule("stale_state", 0, Action.NONE, 0)))
    action, reasons = decide(slow_only, {"planner_timeout", "stale_state"})
    assert action == Action.ZERO_THRUST  # two steps: slow -> hold -> zero thrust
    assert reasons[-2:] == ("slow impossible with stale_state -> hold", "hold impossible with stale_state -> zero_thrust")


def test_policy_validation() -> None:
    with pytest.raises(ValueError):
        FailsafePolicy((Rule("a", 0, Action.HOLD, 0), Rule("a", 0, Action.SLOW, 0)))
    with pytest.raises(ValueError):
        FailsafePolicy((Rule("a", 0, Action.HOLD, 0),), fallback={Action.HOLD: Action.SLOW})
    with pytest.raises(ValueError):
        Rule("a", -1, Action.HOLD, 0)
    with pytest.raises(KeyError):
        FailsafeMonitor(default_policy(None)).update(0, {"stale_stat": True})


def test_stale_state_zeroes_thrust_within_half_a_second() -> None:
    cfg = FailsafeConfig()
    mon = FailsafeMonitor(cfg.policy())
    period = 50 * MS
    last_state = 0
    acted_at = None
    for k in range(60):
        t = k * period
        if t <= S:
            last_state = t  # state arrives every cycle until t = 1 s, then stops
        cond = link_conditions(cfg, t, last_state, t, t, last_state)
        d = mon.update(t, cond)
        if d.action == Action.ZERO_THRUST and acted_at is None:
            acted_at = t
    assert acted_at is not None
    assert 0.3 < (acted_at - S) / 1e9 <= 0.5
    assert (acted_at - S) == 350 * MS  # first cycle with age > 0.3 s


def test_link_risk_and_overrun_conditions() -> None:
    cfg = FailsafeConfig()
    c = link_conditions(cfg, 10 * S, None, 10 * S - 5 * S, 10 * S - 500 * MS, 10 * S - 2 * S)
    assert c == {"stale_state": True, "position_lost": False, "gcs_lost": False, "thruster_lost": False}
    assert link_conditions(cfg, 10 * S, 10 * S, 4 * S, 9 * S, 10 * S)["gcs_lost"] and \
        link_conditions(cfg, 10 * S, 10 * S, 4 * S, 9 * S, 10 * S)["thruster_lost"]
    # the position: lost 2 s after the last fix or ODOMETRY (before the first one arming is refused instead)
    assert link_conditions(cfg, 10 * S, 10 * S, 10 * S, 10 * S, 8 * S - 1)["position_lost"]
    assert not link_conditions(cfg, 10 * S, 10 * S, 10 * S, 10 * S, 8 * S)["position_lost"]
    assert not link_conditions(cfg, 10 * S, 10 * S, 10 * S, 10 * S, None)["position_lost"]   # none yet: pre-arm
    assert not risk_condition(cfg, 0.05) and risk_condition(cfg, 0.0501) and risk_condition(cfg, math.nan)
    mw = MissWindow(cfg)  # 5 misses within 1 s
    assert not mw.update(0, 0)
    assert not mw.update(500 * MS, 4)
    assert mw.update(900 * MS, 5)
    assert not mw.update(2_500 * MS, 6)  # only one new miss in the last second


@settings(max_examples=200, deadline=None)
@given(debounce_ms=st.integers(0, 1000),
       steps=st.lists(st.tuples(st.integers(1, 400), st.booleans()), min_size=1, max_size=60))
def test_debounce_never_raises_before_the_condition_held_for_debounce_ns(
        debounce_ms: int, steps: list[tuple[int, bool]]) -> None:
    debounce = debounce_ms * MS
    mon = FailsafeMonitor(FailsafePolicy((Rule("c", debounce, Action.HOLD, 10 * S),)))
    t = 0
    true_since: int | None = None
    raised = False
    for dt_ms, cond in steps:
        t += dt_ms * MS
        true_since = (true_since if true_since is not None else t) if cond else None
        d = mon.update(t, {"c": cond})
        if "c" in d.newly_raised:
            raised = True
            assert true_since is not None and t - true_since >= debounce
        if not raised:  # and raised at the first update at which it had held long enough
            assert not (true_since is not None and t - true_since >= debounce)


@settings(max_examples=300, deadline=None)
@given(st.dictionaries(st.sampled_from(CAUSES), st.sampled_from([a for a in Action]), min_size=1),
       st.sets(st.sampled_from(CAUSES)))
def test_the_most_severe_requested_action_always_wins(actions: dict[str, Action], active: set[str]) -> None:
    rules = tuple(Rule(c, 0, a, 0) for c, a in actions.items())
    policy = FailsafePolicy(rules)
    mon = FailsafeMonitor(policy)
    d = mon.update(0, {c: c in active for c in actions})
    assert d.active == active & set(actions)
    requested = [actions[c].severity for c in d.active]
    top = max(requested, default=0)
    assert d.action.severity >= top  # a fallback only ever escalates
    blocked = policy.blocked_by.get(Action(list(Action)[top]), frozenset()) & d.active
    if not blocked:
        assert d.action.severity == top


def test_a_detail_names_the_cause_in_its_reason_until_it_clears() -> None:
    """The thruster's fault code is given with the condition: the reason names it ('thruster_fault OVERTEMP (code 1)
    -> zero_thrust'), a new code while active renames it, the last one stays through the clear debounce, and a
    cause raised again later without a detail has none."""
    mon = FailsafeMonitor(default_policy(None))
    ok = {"thruster_fault": False}
    mon.update(0, ok)
    d = mon.update(1 * MS, {"thruster_fault": True}, {"thruster_fault": "OVERTEMP (code 1)"})
    assert d.reason == "no failsafe active"               # within the 0.2 s debounce
    d = mon.update(201 * MS, {"thruster_fault": True}, {"thruster_fault": "OVERTEMP (code 1)"})
    assert d.newly_raised == {"thruster_fault"}
    assert d.reasons == ("thruster_fault OVERTEMP (code 1) -> zero_thrust",)
    d = mon.update(250 * MS, {"thruster_fault": True}, {"thruster_fault": "STALL (code 3)"})
    assert d.reasons == ("thruster_fault STALL (code 3) -> zero_thrust",)
    d = mon.update(300 * MS, ok, {"thruster_fault": "ignored: the condition is false"})
    assert d.active == {"thruster_fault"} and d.reasons == ("thruster_fault STALL (code 3) -> zero_thrust",)
    d = mon.update(1300 * MS, ok)
    assert d.newly_cleared == {"thruster_fault"} and d.reason == "no failsafe active"
    mon.update(1400 * MS, {"thruster_fault": True})
    d = mon.update(1600 * MS, {"thruster_fault": True})
    assert d.newly_raised == {"thruster_fault"} and d.reasons == ("thruster_fault -> zero_thrust",)
    with pytest.raises(KeyError, match="unknown failsafe cause 'thruster_fualt'"):
        mon.update(1700 * MS, {}, {"thruster_fualt": "x"})


def test_decide_names_a_detailed_cause_in_the_fallback_chain_too() -> None:
    p = default_policy(None)
    action, reasons = decide(p, {"thruster_fault", "gcs_lost"}, {"thruster_fault": "UNDERVOLTAGE (code 7)"})
    assert action == Action.ZERO_THRUST
    assert reasons == ("thruster_fault UNDERVOLTAGE (code 7) -> zero_thrust", "gcs_lost -> hold")


def _deg(a: float) -> float:
    return math.radians(a)


def test_azimuth_follow_gives_a_command_jump_the_time_the_slew_needs() -> None:
    """180 deg/s, tolerance 15 deg, reports every 50 ms: a jump of the command from 0 to 90 deg moves the expected
    azimuth 9 deg per report; a thruster at the limit is never off, one stuck at 0 is off once 15 deg is passed
    (the second report, 18 deg)."""
    fol = AzimuthFollow(15.0, 180.0, 180.0)
    assert fol.update(0, 0.0, math.nan) is False          # seeded from the first report
    assert fol.update(0, 0.0, 0.0) is None                # the same report again: no news
    healthy, stuck = [], []
    other = AzimuthFollow(15.0, 180.0, 180.0)
    other.update(0, 0.0, math.nan)
    for k in range(1, 12):
        t = k * 50 * MS
        healthy.append(fol.update(t, min(_deg(9.0 * k), _deg(90.0)), _deg(90.0)))
        stuck.append(other.update(t, 0.0, _deg(90.0)))
    assert healthy == [False] * 11 and fol.expected_rad == pytest.approx(_deg(90.0))
    assert stuck == [False, True] + [True] * 9 and other.error_rad == pytest.approx(_deg(90.0))


def test_azimuth_follow_turns_the_short_way_round_or_within_the_range() -> None:
    full = AzimuthFollow(15.0, 180.0, 180.0)
    full.update(0, _deg(170.0), math.nan)
    assert full.update(50 * MS, _deg(179.0), _deg(-170.0)) is False     # through 180 deg: 9 deg on
    assert full.expected_rad == pytest.approx(_deg(179.0))
    limited = AzimuthFollow(15.0, 180.0, 150.0)                          # +-150 deg: no way through 180 deg
    limited.update(0, _deg(140.0), math.nan)
    assert limited.update(50 * MS, _deg(149.0), _deg(-140.0)) is True   # it must go back through 0: 131 deg
    assert limited.expected_rad == pytest.approx(_deg(131.0))
    never = AzimuthFollow(180.0, 180.0, 180.0)                           # tolerance 180 deg: never
    never.update(0, 0.0, math.nan)
    assert never.update(10 * S, _deg(-179.9), _deg(0.0)) is False
    assert never.update(11 * S, math.nan, 0.0) is False                  # a report without an azimuth: not judged


def test_azimuth_stuck_config_defaults_rule_and_errors() -> None:
    p = default_policy(None)
    assert p.rule("azimuth_stuck") == Rule("azimuth_stuck", S, Action.ZERO_THRUST, S)
    assert p.rule("azimuth_stuck").action == p.rule("thruster_fault").action
    cfg = failsafe_config_from_dict({"azimuth_stuck_tolerance_deg": 25, "azimuth_stuck_s": 0.4,
                                     "azimuth_stuck_action": "disarm"}, "boat.toml")
    assert (cfg.azimuth_stuck_tolerance_deg, cfg.azimuth_stuck_s) == (25.0, 0.4)
    assert cfg.policy().rule("azimuth_stuck") == Rule("azimuth_stuck", 400 * MS, Action.DISARM, S)
    # hold and slow need a thruster that steers: a stuck azimuth falls back to zero_thrust
    assert decide(p, {"azimuth_stuck", "gcs_lost"})[0] == Action.ZERO_THRUST
    for section, match in (
            ({"azimuth_stuck_tolerance_deg": 0.5}, r"^boat.toml: 'failsafe.azimuth_stuck_tolerance_deg' = 0.5 is out "
                                                   r"of range"),
            ({"azimuth_stuck_tolerance_deg": 200.0}, r"'failsafe.azimuth_stuck_tolerance_deg' = 200 is out of range"),
            ({"azimuth_stuck_s": 0.0}, r"'failsafe.azimuth_stuck_s' = 0 is out of range"),
            ({"azimuth_stuck_s": "1 s"}, r"'failsafe.azimuth_stuck_s' must be a number"),
            ({"azimuth_stuck_action": "stop"}, r"'failsafe.azimuth_stuck_action'")):
        with pytest.raises(ConfigError, match=match) as exc:
            failsafe_config_from_dict(section, "boat.toml")
        assert "\n" not in str(exc.value) and str(exc.value).count(". ") == 0, str(exc.value)


def test_cycle_conditions_out_of_bounds_is_the_estimate_outside_the_bounds_polygon() -> None:
    """out_of_bounds from the estimate and the mission bounds (a non-convex L, even-odd rule): inside and on
    the notch's near side False, in the notch and beyond True, no estimate or no bounds False."""
    ell = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 4.0], [4.0, 4.0], [4.0, 10.0], [0.0, 10.0]])

    def oob(x: float | None, y: float = 0.0, bounds: np.ndarray | None = ell) -> bool:
        nav = None if x is None else NavState(0, x, y, 0.0, 0.0, 0.0, 0.0)
        conds = cycle_conditions(FailsafeConfig(), 0, nav=nav, state_ns=0, position_ns=0, gcs_ns=0, status=None,
                                 azimuth=AzimuthFollow(15.0, 90.0, 180.0), az_on_wire=0.0, planner={},
                                 bounds=bounds, overrun=False, details={})
        return conds["out_of_bounds"]

    assert [oob(2.0, 2.0), oob(8.0, 2.0), oob(2.0, 8.0), oob(3.9, 9.9)] == [False] * 4
    assert [oob(8.0, 8.0), oob(11.0, 2.0), oob(-0.1, 5.0), oob(2.0, 10.5)] == [True] * 4
    assert not oob(None) and not oob(50.0, 50.0, bounds=None)
