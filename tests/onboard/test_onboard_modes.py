"""Modes and arming: allowed transitions, arming rules, every change in the history with its reason."""

from __future__ import annotations

import pytest

from autopilot.messages import VehicleMode as M
from autopilot.modes import TRANSITIONS, ModeManager

OK = {"state_fresh": True}


def test_starts_disarmed_in_hold_with_a_reason() -> None:
    mm = ModeManager(t_ns=5)
    assert mm.mode == M.HOLD and not mm.armed
    assert len(mm.history) == 1 and mm.history[0].reason and mm.history[0].t_ns == 5


def test_arming_needs_hold_and_fresh_state() -> None:
    mm = ModeManager()
    assert not mm.arm("operator", 1, {"state_fresh": False})
    assert "state_fresh" in mm.last_refusal and not mm.armed
    assert not mm.arm("operator", 2, {})  # a required check that is missing fails
    assert mm.arm("operator", 3, OK)
    assert mm.armed and mm.mode == M.HOLD
    entry = mm.history[-1]
    assert (entry.t_ns, entry.old_armed, entry.new_armed, entry.reason) == (3, False, True, "operator")
    assert [r.t_ns for r in mm.refusals] == [1, 2]


def test_supplied_extra_checks_must_pass_too() -> None:
    mm = ModeManager(required_checks=("state_fresh", "thruster_ok"))
    assert not mm.arm("gcs", 1, {"state_fresh": True, "thruster_ok": True, "no_failsafe": False})
    assert mm.last_refusal.endswith("no_failsafe")
    assert mm.arm("gcs", 2, {"state_fresh": True, "thruster_ok": True, "no_failsafe": True})


def test_force_skips_the_checks_but_not_hold() -> None:
    mm = ModeManager()
    assert mm.arm("operator force", 1, {"state_fresh": False}, force=True)
    assert mm.history[-1].reason.endswith("(forced)")
    assert mm.request(M.AUTO, "mission start", 2)
    assert mm.disarm("operator", 3)
    assert mm.mode == M.HOLD and not mm.armed
    mm2 = ModeManager()
    mm2._mode = M.AUTO  # not reachable through the API while disarmed; checks the rule itself
    assert not mm2.arm("x", 1, OK, force=True)
    assert "HOLD" in mm2.last_refusal


def test_modes_other_than_hold_need_arming_and_hold_is_always_allowed() -> None:
    mm = ModeManager()
    for mode in (M.AUTO, M.GUIDED, M.RTL):
        assert not mm.request(mode, "try", 1)
        assert "armed" in mm.last_refusal
    assert mm.request(M.HOLD, "already there", 1)
    assert len(mm.history) == 1  # the same mode is accepted, not logged
    mm.arm("op", 2, OK)
    for mode in (M.AUTO, M.GUIDED, M.RTL, M.AUTO, M.HOLD):
        assert mm.request(mode, f"to {mode.name}", 3)
    assert [h.new for h in mm.history[2:]] == [M.AUTO, M.GUIDED, M.RTL, M.AUTO, M.HOLD]
    assert all(h.reason for h in mm.history)


def test_manual_is_never_entered_and_reasons_are_mandatory() -> None:
    mm = ModeManager()
    mm.arm("op", 1, OK)
    assert not mm.request(M.MANUAL, "try", 2)
    assert "MANUAL" in mm.last_refusal
    with pytest.raises(ValueError):
        mm.request(M.AUTO, "", 3)
    with pytest.raises(ValueError):
        mm.disarm("", 3)


def test_guards_refuse_with_their_reason() -> None:
    plan = {"ready": False}
    mm = ModeManager(guards={M.AUTO: lambda: None if plan["ready"] else "no goal or plan"})
    mm.arm("op", 1, OK)
    assert not mm.request(M.AUTO, "gcs", 2, source="gcs")
    assert mm.refusals[-1].refused_because == "no goal or plan" and mm.refusals[-1].source == "gcs"
    plan["ready"] = True
    assert mm.request(M.AUTO, "gcs", 3, source="gcs")
    assert mm.history[-1].source == "gcs"


def test_failsafe_hold_and_disarm_from_any_mode() -> None:
    mm = ModeManager()
    mm.arm("op", 1, OK)
    mm.request(M.AUTO, "mission", 2)
    assert mm.request(M.HOLD, "failsafe: gcs_lost -> hold", 3, source="failsafe")
    mm.request(M.RTL, "operator", 4)
    assert mm.disarm("failsafe: thruster_lost -> disarm", 5, source="failsafe")
    last = mm.history[-1]
    assert (last.old, last.new, last.old_armed, last.new_armed) == (M.RTL, M.HOLD, True, False)
    n = len(mm.history)
    assert mm.disarm("again", 6) and len(mm.history) == n  # nothing changed: no entry


def test_transition_table_covers_every_mode_and_hold_is_reachable_from_all() -> None:
    assert set(TRANSITIONS) == set(M)
    assert all(M.HOLD in targets for mode, targets in TRANSITIONS.items() if mode != M.HOLD)
    assert all(M.MANUAL not in targets for targets in TRANSITIONS.values())
