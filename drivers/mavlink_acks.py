"""Acknowledgements that wait for the loop's decision (drivers.mavlink_vehicle's module doc: acknowledgements)."""

from __future__ import annotations

import threading
from typing import Any, NamedTuple

from pymavlink.dialects.v20 import common as mavlink2

from autopilot.messages import GcsCommand, Refusal, RefusalKind, Severity

MAX_AWAITING = 64       # requests waiting for the loop's decision (a loop that stopped deciding loses the oldest)

# the COMMAND_ACK result of a request the loop refused, by the refusal's kind: DENIED for a guided-only goal outside
# GUIDED (a DO_REPOSITION without the change-mode flag, as Rover), else FAILED (as ArduPilot: "PreArm: ...", a mode
# change that failed, a DO_REPOSITION that could not enter GUIDED, a position not known yet)
REFUSAL_RESULTS = {
    RefusalKind.ARMING: mavlink2.MAV_RESULT_FAILED,
    RefusalKind.MODE: mavlink2.MAV_RESULT_FAILED,
    RefusalKind.GUIDED_ONLY: mavlink2.MAV_RESULT_DENIED,
    RefusalKind.NO_POSE: mavlink2.MAV_RESULT_FAILED,
}
# a refused SET_POSITION_TARGET_* (no ack exists) is counted by the refusal's kind (any other kind, which a guided-only
# goal in the local frame or an offset cannot be refused with: 'position_target_refused')
TARGET_REFUSALS = {
    RefusalKind.GUIDED_ONLY: "position_target_not_guided",
    RefusalKind.NO_POSE: "position_target_no_position",    # an offset from a pose the loop does not know yet
}


class Awaited(NamedTuple):
    """Whom to answer, and how: COMMAND_ACK for `command_id` (its result when the loop refuses is its refusal's kind's,
    REFUSAL_RESULTS), or (`mission`) MISSION_ACK for a guided-mode MISSION_ITEM, or (`echo`, a
    SET_POSITION_TARGET_*, for which MAVLink has no ack) the target echoed once the loop took it."""

    command_id: int
    system: int
    component: int
    mission: bool = False
    echo: Any = None


class PendingAcks:
    """Who asked for each queued command and which acknowledgement it waits for, until the loop has decided.

    `expect` runs on the endpoint's rx thread, `take` on the loop's: one lock.  Keyed by id(command); the command
    is kept with its entry, so that its id stays its own until it is answered."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._awaiting: dict[int, tuple[GcsCommand, Awaited]] = {}

    def expect(self, m: Any, command: GcsCommand, mav_cmd: int | None = None, mission: bool = False,
               echo: bool = False) -> None:
        """`command`, made from request `m`, will be acknowledged to m's sender: as `mav_cmd` (default m.command) in
        a COMMAND_ACK, with a MISSION_ACK if `mission`, or by echoing `m` if `echo` (Awaited)."""
        cid = -1 if mission or echo else m.command if mav_cmd is None else mav_cmd
        waiting = Awaited(cid, m.get_srcSystem(), m.get_srcComponent(), mission, m if echo else None)
        with self._lock:
            if len(self._awaiting) >= MAX_AWAITING:
                self._awaiting.pop(next(iter(self._awaiting)))
            self._awaiting[id(command)] = (command, waiting)

    def take(self, command: GcsCommand) -> Awaited | None:
        """Whom to answer about `command`, and how, forgotten here; None if nobody is waiting."""
        with self._lock:
            waiting = self._awaiting.pop(id(command), None)
        return None if waiting is None else waiting[1]


def refusal_severity(refused: Refusal) -> Severity:
    """The STATUSTEXT severity of the loop's refusal `refused`, as ArduPilot's: an arming refusal CRITICAL (AP_Arming's
    "PreArm: ..." / "Arm: ..."), any other (a mode, a goal, set-home) WARNING (Rover's "Flight mode change failed")."""
    return Severity.CRITICAL if refused.kind is RefusalKind.ARMING else Severity.WARNING
