"""Vehicle modes and arming: the allowed transitions, the arming rules, and a history where every change has a reason.

Modes are `autopilot.messages.VehicleMode` (ArduPilot Rover numbering, so ground stations show the
names); *armed* is a separate flag, as in ArduPilot: DISARMED is "not armed", in which the only
mode is HOLD (with zero thrust).  Rules:

* Arming needs HOLD and passing pre-arm checks (at least a fresh state estimate; the loop passes
  its checks, e.g. ``{"state_fresh": True, "no_failsafe": True, "thruster_ok": True}``).  `force`
  (MAVLink's 21196) skips the checks, never the HOLD requirement.
* Any mode other than HOLD needs the vessel armed; HOLD is always allowed (the safe mode, where
  every failsafe can go).  Disarming is always allowed and puts the vessel in HOLD.
* Other transitions follow `TRANSITIONS`; an optional guard per target mode may refuse with a
  reason (e.g. AUTO without a goal or plan).
* MANUAL is never entered: riskpilot has no manual (RC) link.

Every accepted change is appended to `history` as a `ModeChange` with its reason; refusals are
kept in `refusals` with the refusal reason (a ground station gets it as status text).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

from autopilot.messages import VehicleMode

M = VehicleMode
TRANSITIONS: dict[VehicleMode, frozenset[VehicleMode]] = {
    M.HOLD: frozenset({M.AUTO, M.GUIDED, M.RTL}),
    M.AUTO: frozenset({M.HOLD, M.GUIDED, M.RTL}),
    M.GUIDED: frozenset({M.HOLD, M.AUTO, M.RTL}),
    M.RTL: frozenset({M.HOLD, M.AUTO, M.GUIDED}),
    M.MANUAL: frozenset({M.HOLD}),
}


@dataclass(frozen=True)
class ModeChange:
    """One accepted change of mode and/or arming, with why (`source`: "gcs", "failsafe", "mission", ...)."""

    t_ns: int
    old: VehicleMode
    new: VehicleMode
    old_armed: bool
    new_armed: bool
    reason: str
    source: str = ""


@dataclass(frozen=True)
class ModeRefusal:
    """A refused request: what was asked and why not."""

    t_ns: int
    requested: str  # a mode name, "ARM", "DISARM", or a guided-only goal's request (refuse)
    reason: str  # the request's own reason
    refused_because: str
    source: str = ""


Guard = Callable[[], str | None]  # returns why the mode may not be entered, or None


class ModeManager:
    """Holds the mode and the arming state; every change goes through `request`, `arm` or `disarm`."""

    def __init__(self, t_ns: int = 0, guards: Mapping[VehicleMode, Guard] | None = None,
                 required_checks: tuple[str, ...] = ("state_fresh",)) -> None:
        self._mode = VehicleMode.HOLD
        self._armed = False
        self.guards: dict[VehicleMode, Guard] = dict(guards or {})
        self.required_checks = required_checks
        self.history: list[ModeChange] = [ModeChange(t_ns, M.HOLD, M.HOLD, False, False, "start: disarmed in HOLD",
                                                     "init")]
        self.refusals: list[ModeRefusal] = []
        self.last_refusal = ""

    @property
    def mode(self) -> VehicleMode:
        return self._mode

    @property
    def armed(self) -> bool:
        return self._armed

    def refuse(self, t_ns: int, requested: str, reason: str, because: str, source: str = "") -> bool:
        """Record the refusal of a request the caller decided on (e.g. a guided-only goal outside GUIDED) as this
        manager's own: in `refusals` and `last_refusal`.  Returns False."""
        return self._refuse(t_ns, requested, reason, because, source)

    def _refuse(self, t_ns: int, requested: str, reason: str, because: str, source: str) -> bool:
        self.refusals.append(ModeRefusal(t_ns, requested, reason, because, source))
        self.last_refusal = f"{requested} refused: {because}"
        return False

    def _change(self, t_ns: int, mode: VehicleMode, armed: bool, reason: str, source: str) -> None:
        self.history.append(ModeChange(t_ns, self._mode, mode, self._armed, armed, reason, source))
        self._mode, self._armed = mode, armed

    def why_not(self, mode: VehicleMode) -> str | None:
        """Why `request(mode)` would be refused now, or None if it would be accepted."""
        mode = VehicleMode(mode)
        if mode == self._mode or mode == M.HOLD:
            return None
        if mode == M.MANUAL:
            return "MANUAL is not supported (no manual control link)"
        if not self._armed:
            return f"{mode.name} needs the vessel armed"
        if mode not in TRANSITIONS.get(self._mode, frozenset()):
            return f"{self._mode.name} -> {mode.name} is not an allowed transition"
        guard = self.guards.get(mode)
        return guard() if guard is not None else None

    def request(self, mode: VehicleMode, reason: str, t_ns: int, source: str = "") -> bool:
        """Change to `mode` if allowed (True), else record the refusal (False); the same mode is accepted, no entry."""
        if not reason:
            raise ValueError("every mode change needs a reason")
        mode = VehicleMode(mode)
        because = self.why_not(mode)
        if because is not None:
            return self._refuse(t_ns, mode.name, reason, because, source)
        if mode != self._mode:
            self._change(t_ns, mode, self._armed, reason, source)
        return True

    def prearm_failures(self, checks: Mapping[str, bool]) -> list[str]:
        """The required or supplied checks that fail (a required check that is missing fails)."""
        names = list(dict.fromkeys([*self.required_checks, *checks]))
        return [n for n in names if not checks.get(n, False)]

    def arm(self, reason: str, t_ns: int, checks: Mapping[str, bool], force: bool = False, source: str = "") -> bool:
        """Arm if in HOLD and every check passes (`force`: skip the checks, not the HOLD rule)."""
        if not reason:
            raise ValueError("arming needs a reason")
        if self._armed:
            return True
        if self._mode != M.HOLD:
            return self._refuse(t_ns, "ARM", reason, f"arming needs HOLD, mode is {self._mode.name}", source)
        failures = [] if force else self.prearm_failures(checks)
        if failures:
            return self._refuse(t_ns, "ARM", reason, "pre-arm checks failed: " + ", ".join(failures), source)
        self._change(t_ns, M.HOLD, True, reason + (" (forced)" if force else ""), source)
        return True

    def disarm(self, reason: str, t_ns: int, source: str = "") -> bool:
        """Disarm (always allowed) and return to HOLD."""
        if not reason:
            raise ValueError("disarming needs a reason")
        if self._armed or self._mode != M.HOLD:
            self._change(t_ns, M.HOLD, False, reason, source)
        return True
