"""The mission sequencer: a ground station's uploaded waypoints flown in order. Pure (time is passed in).

A `MissionCommand` (MAVLink mission upload, docs/drivers.md) is a list of items, each a position with an
acceptance radius and a hold time (NAV_WAYPOINT param1).  The loop flies one item at a time as its goal:

- `load(items)` starts at the first item (a new upload replaces the old mission; an empty one clears it);
- when the plan to the current item ends inside its circle, `arrived(t_ns)` marks the item reached and
  either starts the next one, holds there for the item's hold time first (`tick` then starts the next), or,
  after the last item, says the mission is complete (the loop then switches to HOLD, as for a single goal);
- `set_current(seq)` (a ground station's "go to waypoint N") flies on from that item;
- a `GoalCommand` (fly-to, guided) replaces the mission: `drop()`.

`current_seq` / `reached_seq` are what the loop reports as MISSION_CURRENT / MISSION_ITEM_REACHED
(`Telemetry.mission_seq` / `reached_seq`, -1: none), as ArduPilot does for its AUTO missions.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from autopilot.messages import MissionItem

__all__ = ["Arrival", "MissionSequencer"]


class Arrival(enum.Enum):
    """What reaching the current goal means for the mission."""

    NO_MISSION = "no_mission"   # the goal was a GoalCommand's (or the start-up world's)
    NEXT = "next"               # the next item is the goal now (`current`)
    HOLDING = "holding"         # hold at the item for its hold time; `tick` starts the next one
    COMPLETE = "complete"       # that was the last item


@dataclass
class MissionSequencer:
    """The uploaded mission and where the vessel is in it."""

    items: tuple[MissionItem, ...] = ()
    index: int = -1                  # the item being flown to (or held at), -1: no mission
    reached_seq: int = -1            # the last item reached (MISSION_ITEM_REACHED), -1: none yet
    hold_until_ns: int | None = None  # holding at `index - 1`'s position until then

    @property
    def active(self) -> bool:
        return 0 <= self.index < len(self.items)

    @property
    def current(self) -> MissionItem | None:
        return self.items[self.index] if self.active else None

    @property
    def current_seq(self) -> int:
        item = self.current
        return -1 if item is None else item.seq

    @property
    def holding(self) -> bool:
        return self.hold_until_ns is not None

    def load(self, items: tuple[MissionItem, ...]) -> MissionItem | None:
        """A new mission (replaces any): its first item, the goal to fly to now; None if it is empty (cleared)."""
        self.items = tuple(items)
        self.index = 0 if self.items else -1
        self.reached_seq = -1
        self.hold_until_ns = None
        return self.current

    def set_current(self, seq: int) -> MissionItem | None:
        """Fly on from the item numbered `seq` (also after the mission completed, or during a hold): that item, the
        goal to fly to now; None (nothing changes) if the mission has no such item."""
        k = next((i for i, it in enumerate(self.items) if it.seq == seq), None)
        if k is None:
            return None
        self.index = k
        self.hold_until_ns = None
        return self.current

    def drop(self) -> None:
        """A goal from elsewhere (GoalCommand) replaces the mission."""
        self.load(())

    def arrived(self, t_ns: int) -> Arrival:
        """The plan to the current goal ended inside its circle at t_ns."""
        item = self.current
        if item is None or self.holding:
            return Arrival.NO_MISSION
        self.reached_seq = item.seq
        if self.index == len(self.items) - 1:
            self.index = len(self.items)      # past the end: complete, nothing current
            return Arrival.COMPLETE
        if item.hold_s > 0.0:
            self.hold_until_ns = t_ns + round(item.hold_s * 1e9)
            return Arrival.HOLDING
        self.index += 1
        return Arrival.NEXT

    def tick(self, t_ns: int) -> MissionItem | None:
        """Once a hold has lasted its time: the next item (now current), the goal to fly to; else None."""
        if self.hold_until_ns is None or t_ns < self.hold_until_ns:
            return None
        self.hold_until_ns = None
        self.index += 1
        return self.current
