"""The failsafe status transitions the loop queues for its telemetry (autopilot.status_texts): every one in order,
none repeated, at most 16 per telemetry message and the older ones counted, never dropped silently."""

from __future__ import annotations

import pytest

from autopilot.failsafe import Action, FailsafeConfig, FailsafeDecision, FailsafeMonitor
from autopilot.messages import Severity, StatusText
from autopilot.status_texts import STATUS_TEXTS_KEPT, StatusTexts

MS = 1_000_000


def _monitor() -> FailsafeMonitor:
    """The default policy with a thruster fault raised at once and every cause cleared at once."""
    return FailsafeMonitor(FailsafeConfig(thruster_fault_debounce_s=0.0, clear_s=0.0).policy())


def test_a_failsafe_raised_and_cleared_before_the_next_telemetry_is_both_transitions_in_order() -> None:
    mon, texts = _monitor(), StatusTexts()
    for k, fault in enumerate((False, True, True, False, False)):     # one cycle each, 50 ms apart
        texts.update(mon.update(k * 50 * MS, {"thruster_fault": fault}, {"thruster_fault": "OVERTEMP (code 1)"}),
                     armed=True)
    assert texts.take() == (StatusText("thruster_fault OVERTEMP (code 1) -> zero_thrust", Severity.CRITICAL),
                            StatusText("failsafe cleared: thruster_fault", Severity.INFO))
    assert texts.take() == () and texts.dropped == 0


def test_a_text_that_stays_is_one_transition_and_a_new_cause_another() -> None:
    mon, texts = _monitor(), StatusTexts()
    texts.update(mon.update(0, {"gcs_lost": True}), armed=True)
    assert texts.take() == (StatusText("gcs_lost -> hold", Severity.WARNING),)
    for k in range(1, 5):       # the same reason every cycle, telemetry between: said once
        texts.update(mon.update(k * 50 * MS, {"gcs_lost": True}), armed=True)
        assert texts.take() == ()
    texts.update(mon.update(300 * MS, {"gcs_lost": True, "thruster_fault": True}), armed=True)
    texts.update(mon.update(350 * MS, {"gcs_lost": True, "thruster_fault": False}), armed=True)
    assert texts.take() == (StatusText("thruster_fault -> zero_thrust; gcs_lost -> hold", Severity.CRITICAL),
                            StatusText("gcs_lost -> hold", Severity.WARNING))     # (the same text again after another)
    assert texts.current == "gcs_lost -> hold"


def test_while_disarmed_a_failsafe_is_a_warning_at_most_and_one_that_disarms_critical() -> None:
    """The loop passes the armed state before the failsafe's own action: a failsafe that disarms stops the vessel."""
    texts = StatusTexts()
    texts.update(FailsafeDecision(0, frozenset({"thruster_fault"}), Action.ZERO_THRUST,
                                  ("thruster_fault -> zero_thrust",), frozenset({"thruster_fault"})), armed=False)
    assert texts.take() == (StatusText("thruster_fault -> zero_thrust", Severity.WARNING),)
    texts.update(FailsafeDecision(0, frozenset({"thruster_lost"}), Action.DISARM,
                                  ("thruster_lost -> zero_thrust", "zero_thrust impossible with thruster_lost -> disarm"),
                                  frozenset({"thruster_lost"})), armed=True)
    assert texts.take() == (StatusText("thruster_lost -> zero_thrust; zero_thrust impossible with thruster_lost -> "
                                       "disarm", Severity.CRITICAL),)


def test_no_failsafe_yet_is_no_text() -> None:
    mon, texts = _monitor(), StatusTexts()
    texts.update(mon.update(0, {}), armed=True)
    assert texts.take() == () and texts.current == ""


def test_at_most_the_newest_16_wait_and_the_older_ones_are_counted() -> None:
    texts = StatusTexts()
    for i in range(STATUS_TEXTS_KEPT + 5):
        texts.push(f"text {i}", Severity.WARNING)
    got = texts.take()
    assert STATUS_TEXTS_KEPT == 16 and len(got) == 16
    assert [st.text for st in got] == [f"text {i}" for i in range(5, 21)]
    assert texts.dropped == 5
    for i in range(3):          # within the bound: nothing more dropped; the count runs from the start
        texts.push(f"again {i}", Severity.INFO)
    assert len(texts.take()) == 3 and texts.dropped == 5
    for i in range(40):
        texts.push(f"more {i}", Severity.INFO)
    assert len(texts.take()) == 16 and texts.dropped == 5 + 24


def test_a_capacity_below_one_is_refused() -> None:
    with pytest.raises(ValueError, match="capacity"):
        StatusTexts(0)
