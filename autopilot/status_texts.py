"""The failsafe status texts for the ground station: each transition queued in the cycle it happens, taken by telemetry.

A transition is a change of the failsafe status text: while failsafes are active it is the decision's reason, at the
severity of the action taken (failsafe.text_severity; WARNING at most while disarmed: nothing under way is stopped,
and ArduPilot keeps its EKF failsafe quiet when disarmed); once they have all cleared it is "failsafe cleared:
CAUSES" at INFO (as Rover's "... Failsafe Cleared").  The same text twice in a row is one transition.  Telemetry
carries every transition since the previous telemetry, oldest first (Telemetry.status_texts), so a failsafe raised
and cleared between two telemetry messages is still said.  At most `capacity` wait: when more do, the oldest are
dropped and counted in `dropped` (Telemetry.status_texts_dropped), never silently.  Pure: no I/O.
"""

from __future__ import annotations

from collections import deque

from autopilot.failsafe import FailsafeDecision, text_severity
from autopilot.messages import Severity, StatusText

STATUS_TEXTS_KEPT = 16      # transitions one telemetry message carries at most (the newest)


class StatusTexts:
    """The queue of failsafe status transitions (module doc)."""

    def __init__(self, capacity: int = STATUS_TEXTS_KEPT) -> None:
        if capacity < 1:
            raise ValueError(f"status text capacity must be >= 1, got {capacity}")
        self.capacity = capacity
        self.dropped = 0                    # transitions dropped since start (more than `capacity` waited)
        self._pending: deque[StatusText] = deque()
        self._current = ""                  # the last text queued ("": none yet)

    def update(self, d: FailsafeDecision, armed: bool) -> None:
        """This cycle's decision `d`, made while the vessel was `armed` (before the failsafe's own action: a
        failsafe that disarms is said as one that stops the vessel): its transition queued, if any."""
        if d.active:
            sev = text_severity(d.action)
            self.push(d.reason, sev if armed else max(sev, Severity.WARNING))
        elif d.newly_cleared:
            self.push("failsafe cleared: " + ", ".join(sorted(d.newly_cleared)), Severity.INFO)

    def push(self, text: str, severity: Severity) -> None:
        """Queue `text` unless it is the current one; the oldest waiting is dropped (and counted) when full."""
        if not text or text == self._current:
            return
        self._current = text
        if len(self._pending) >= self.capacity:
            self._pending.popleft()
            self.dropped += 1
        self._pending.append(StatusText(text, severity))

    def take(self) -> tuple[StatusText, ...]:
        """The transitions queued since the last take, oldest first; the queue is empty after."""
        out = tuple(self._pending)
        self._pending.clear()
        return out

    @property
    def current(self) -> str:
        """The last text queued ("" before the first failsafe)."""
        return self._current
