"""COMMAND_ACKs that wait for the loop's decision (drivers.mavlink_vehicle's module doc: acknowledgements)."""

from __future__ import annotations

import threading
from typing import Any

from autopilot.messages import GcsCommand

MAX_AWAITING = 64       # requests waiting for the loop's decision (a loop that stopped deciding loses the oldest)


class PendingAcks:
    """Who asked for each queued command and which command id to acknowledge, until the loop has decided.

    `expect` runs on the endpoint's rx thread, `take` on the loop's: one lock.  Keyed by id(command); the command
    is kept with its entry, so that its id stays its own until it is answered."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._awaiting: dict[int, tuple[GcsCommand, int, int, int]] = {}

    def expect(self, m: Any, command: GcsCommand, mav_cmd: int | None = None) -> None:
        """`command`, made from request `m`, will be acknowledged as `mav_cmd` (default m.command) to m's sender."""
        with self._lock:
            if len(self._awaiting) >= MAX_AWAITING:
                self._awaiting.pop(next(iter(self._awaiting)))
            self._awaiting[id(command)] = (command, m.command if mav_cmd is None else mav_cmd,
                                           m.get_srcSystem(), m.get_srcComponent())

    def take(self, command: GcsCommand) -> tuple[int, int, int] | None:
        """(command id, requester system, component) of `command`, forgotten here; None if none is waiting."""
        with self._lock:
            waiting = self._awaiting.pop(id(command), None)
        return None if waiting is None else waiting[1:]
