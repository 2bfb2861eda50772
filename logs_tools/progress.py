"""Progress of long jobs on stderr: only when stderr is a terminal or `--progress` was given."""

from __future__ import annotations

import sys
from typing import TextIO

from autopilot.clock import MonotonicClock

_CLOCK = MonotonicClock()


class Progress:
    """`update(done)` redraws at most every 0.2 s; `done()` ends the line. Silent when disabled."""

    def __init__(self, total: int, label: str, enabled: bool, stream: TextIO | None = None) -> None:
        self.total = total
        self.label = label
        self.enabled = enabled
        self.stream = stream or sys.stderr
        self._last = 0
        self._shown = False

    @staticmethod
    def wanted(flag: bool, stream: TextIO | None = None) -> bool:
        s = stream or sys.stderr
        return bool(flag) or bool(getattr(s, "isatty", lambda: False)())

    def update(self, done: int, note: str = "") -> None:
        if not self.enabled:
            return
        now = _CLOCK.now_ns()
        if now - self._last < 200_000_000:
            return
        self._last = now
        pct = f"{100.0 * done / self.total:5.1f} %" if self.total else ""
        self.stream.write(f"\r{self.label}: {pct} ({done}/{self.total or '?'}) {note}".rstrip() + " ")
        self.stream.flush()
        self._shown = True

    def done(self) -> None:
        if self.enabled and self._shown:
            self.stream.write("\n")
            self.stream.flush()
            self._shown = False
