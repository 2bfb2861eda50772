"""The vehicle side of the MAVLink mission protocol: upload, download, clear, with retries.

Runs on the endpoint's rx thread. Only MAV_CMD_NAV_WAYPOINT items in a global frame (lat/lon,
any altitude reference) or LOCAL_NED are accepted; anything else is refused with the matching
MAV_MISSION_* result, so the GCS shows why.

One upload at a time, as in ArduPilot: while one ground station (system and component id) uploads,
another's MISSION_COUNT is answered MAV_MISSION_DENIED (counted 'mission_denied') and the upload goes
on; once it completes, fails or times out, a new upload may start.  The uploading ground station's
own new MISSION_COUNT starts its upload over.  While an upload is in progress, as in ArduPilot's
MissionItemProtocol, and from any ground station (the uploader too):
- MISSION_CLEAR_ALL is answered MAV_MISSION_ERROR and clears nothing (counted 'mission_busy');
- a download (MISSION_REQUEST_LIST, MISSION_REQUEST_INT, MISSION_REQUEST) is answered MAV_MISSION_DENIED
  (counted 'mission_busy'): the mission it would read is about to be replaced.
The upload goes on in both cases.  A MISSION_ITEM(_INT) that belongs to no upload is answered, as in ArduPilot,
and counted 'mission_unexpected': MAV_MISSION_ERROR when no upload is in progress; during another ground station's
upload MAV_MISSION_INVALID_SEQUENCE when its seq is not the one the upload waits for, else MAV_MISSION_DENIED; a
mission type other than MISSION MAV_MISSION_UNSUPPORTED.  The uploader's own item with a seq other than the one
requested (a duplicate, or one ahead) is answered MAV_MISSION_INVALID_SEQUENCE and counted 'mission_seq', as in
ArduPilot, and the upload goes on: the item is not kept, the requested one is still awaited and asked for again one
second after its request (it was only counted and re-requested at once, so the sender never heard why).

A MISSION_ITEM(_INT) with current = 2 is not part of any upload: it is ArduPilot's guided-mode go-to (MAVProxy's
`guided`), a GoalCommand with `guided_only` for the loop, which refuses it unless the vessel is in GUIDED; the
MISSION_ACK waits for that decision (ACCEPTED, or ERROR as in ArduPilot Rover).  An item the vessel cannot fly
is refused at once, as in an upload.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from autopilot.messages import GoalCommand, MissionCommand, MissionItem, MissionSetCurrent
from drivers.mavlink_core import MavEndpoint
from drivers.mavlink_nav import GeoOrigin

MAX_ITEMS = 500
REQUEST_RETRY_NS = 1_000_000_000
MAX_RETRIES = 5
GLOBAL_FRAMES = (
    mavlink2.MAV_FRAME_GLOBAL,
    mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    mavlink2.MAV_FRAME_GLOBAL_INT,
    mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    mavlink2.MAV_FRAME_GLOBAL_TERRAIN_ALT,
    mavlink2.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
)
LOCAL_FRAMES = (mavlink2.MAV_FRAME_LOCAL_NED,)
MISSION = mavlink2.MAV_MISSION_TYPE_MISSION
GUIDED_REQUEST = 2  # MISSION_ITEM.current: a guided-mode go-to, outside any upload (ArduPilot)


@dataclass(frozen=True)
class RawItem:
    """A mission item as MISSION_ITEM_INT carries it (x, y: degE7, or metres x 1e4 in local frames)."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float
    # False when a float MISSION_ITEM's x or y (NaN, infinite, beyond the int32 encoding) cannot be
    # carried in x, y: check_item then refuses the item, whatever the frame
    x_ok: bool = True
    y_ok: bool = True


@dataclass
class _Upload:
    partner: tuple[int, int]
    count: int
    items: list[RawItem] = field(default_factory=list)
    last_request_ns: int = 0
    retries: int = 0


def raw_from_msg(m: Any) -> RawItem:
    """RawItem from MISSION_ITEM_INT, or from the float MISSION_ITEM (converted to the int encoding)."""
    x_ok = y_ok = True
    if m.get_type() == "MISSION_ITEM_INT":
        x, y = int(m.x), int(m.y)
    else:
        scale = 1e7 if m.frame in GLOBAL_FRAMES else 1e4
        x, x_ok = _encoded(m.x, scale)
        y, y_ok = _encoded(m.y, scale)
    return RawItem(
        int(m.seq),
        int(m.frame),
        int(m.command),
        int(m.current),
        int(m.autocontinue),
        float(m.param1),
        float(m.param2),
        float(m.param3),
        float(m.param4),
        x,
        y,
        float(m.z),
        x_ok,
        y_ok,
    )


def _encoded(v: float, scale: float) -> tuple[int, bool]:
    """A float coordinate in the int encoding of MISSION_ITEM_INT, and whether it fits (0 when it does not)."""
    if not math.isfinite(v) or abs(v) * scale >= 2**31 - 0.5:
        return 0, False
    return round(v * scale), True


def check_item(it: RawItem) -> int:
    """MAV_MISSION_ACCEPTED or the reason to refuse the item."""
    if it.command != mavlink2.MAV_CMD_NAV_WAYPOINT:
        return int(mavlink2.MAV_MISSION_UNSUPPORTED)
    if not it.x_ok:
        return int(mavlink2.MAV_MISSION_INVALID_PARAM5_X)
    if not it.y_ok:
        return int(mavlink2.MAV_MISSION_INVALID_PARAM6_Y)
    if it.frame in GLOBAL_FRAMES:
        if not -90e7 <= it.x <= 90e7:
            return int(mavlink2.MAV_MISSION_INVALID_PARAM5_X)
        if not -180e7 <= it.y <= 180e7:
            return int(mavlink2.MAV_MISSION_INVALID_PARAM6_Y)
    elif it.frame not in LOCAL_FRAMES:
        return int(mavlink2.MAV_MISSION_UNSUPPORTED_FRAME)
    if not all(math.isfinite(p) for p in (it.param1, it.param2)) or it.param1 < 0 or it.param2 < 0:
        return int(mavlink2.MAV_MISSION_INVALID_PARAM1)
    return int(mavlink2.MAV_MISSION_ACCEPTED)


def to_local_items(items: list[RawItem], origin: GeoOrigin) -> tuple[MissionItem, ...]:
    out = []
    for it in items:
        if it.frame in GLOBAL_FRAMES:
            x, y = origin.to_local(it.x * 1e-7, it.y * 1e-7)
        else:
            x, y = it.x * 1e-4, it.y * 1e-4
        out.append(MissionItem(seq=it.seq, x_m=x, y_m=y, acceptance_radius_m=it.param2, hold_s=it.param1))
    return tuple(out)


class MissionServer:
    """Holds the current mission; `on_mission` gets each completed upload (or a clear) and each accepted
    MISSION_SET_CURRENT; `on_guided(m, goal)` each valid guided-mode go-to `m`, to be answered with a MISSION_ACK
    when the loop has decided (module doc)."""

    def __init__(
        self, ep: MavEndpoint, origin: GeoOrigin, on_mission: Callable[[MissionCommand | MissionSetCurrent], None],
        on_guided: Callable[[Any, GoalCommand], None],
    ) -> None:
        self.ep = ep
        self.origin = origin
        self.on_mission = on_mission
        self.on_guided = on_guided
        self.items: list[RawItem] = []
        self._up: _Upload | None = None
        self.uploads = 0
        self.failed_uploads = 0

    def _ack(self, partner: tuple[int, int], result: int, mission_type: int = MISSION) -> None:
        self.ep.send(self.ep.mav.mission_ack_encode(partner[0], partner[1], result, mission_type))

    def _request(self, t_ns: int) -> None:
        up = self._up
        assert up is not None
        up.last_request_ns = t_ns
        self.ep.send(
            self.ep.mav.mission_request_int_encode(up.partner[0], up.partner[1], len(up.items), MISSION)
        )

    def _fail(self, result: int) -> None:
        up = self._up
        assert up is not None
        self._up = None
        self.failed_uploads += 1
        self._ack(up.partner, result)

    def handle(self, m: Any, t_ns: int) -> bool:
        """Process one mission-protocol message; False if `m` is not one."""
        kind = m.get_type()
        partner = (m.get_srcSystem(), m.get_srcComponent())
        if kind == "MISSION_COUNT":
            if m.mission_type != MISSION:
                self._ack(partner, mavlink2.MAV_MISSION_UNSUPPORTED, m.mission_type)
            elif self._up is not None and self._up.partner != partner:
                # another ground station is uploading: it keeps the upload until it completes or times out
                # (ArduPilot); the one that uploads may start over, below
                self.ep.counters.reject("mission_denied")
                self._ack(partner, mavlink2.MAV_MISSION_DENIED)
            elif m.count > MAX_ITEMS:
                self._up = None     # (its own upload restarted, and refused)
                self._ack(partner, mavlink2.MAV_MISSION_NO_SPACE)
            elif m.count == 0:
                self._up = None
                self._commit([], t_ns, partner)
            else:
                self._up = _Upload(partner, int(m.count))
                self._request(t_ns)
        elif kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            if m.current == GUIDED_REQUEST and m.mission_type == MISSION:
                self._guided(m, t_ns, partner)
                return True
            up = self._up
            if up is None or up.partner != partner or m.mission_type != MISSION:
                self._stray_item(m, partner)
                return True
            if m.seq != len(up.items):
                # ArduPilot's MissionItemProtocol: INVALID_SEQUENCE, and the upload goes on; the expected item is
                # requested again by tick() when its request is a second old, as after a lost item
                self.ep.counters.reject("mission_seq")
                self._ack(partner, mavlink2.MAV_MISSION_INVALID_SEQUENCE)
                return True
            item = raw_from_msg(m)
            result = check_item(item)
            if result != mavlink2.MAV_MISSION_ACCEPTED:
                self._fail(result)
                return True
            up.items.append(item)
            up.retries = 0
            if len(up.items) == up.count:
                self._up = None
                self._commit(up.items, t_ns, partner)
            else:
                self._request(t_ns)
        elif kind in ("MISSION_REQUEST_LIST", "MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_CLEAR_ALL") and (
                self._up is not None and m.mission_type == MISSION):
            # an upload is in progress (from anyone): nothing is read or cleared until it ends, and it goes on
            self.ep.counters.reject("mission_busy")
            busy = mavlink2.MAV_MISSION_ERROR if kind == "MISSION_CLEAR_ALL" else mavlink2.MAV_MISSION_DENIED
            self._ack(partner, busy)
        elif kind == "MISSION_REQUEST_LIST":
            n = len(self.items) if m.mission_type == MISSION else 0
            self.ep.send(self.ep.mav.mission_count_encode(partner[0], partner[1], n, m.mission_type))
        elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            self._send_item(m, partner)
        elif kind == "MISSION_CLEAR_ALL":
            if m.mission_type == MISSION:
                self._commit([], t_ns, partner)
            else:
                self._ack(partner, mavlink2.MAV_MISSION_ACCEPTED, m.mission_type)
        elif kind == "MISSION_SET_CURRENT":
            self.set_current(int(m.seq), t_ns)
        elif kind == "MISSION_ACK":
            pass  # the end of a download
        else:
            return False
        return True

    def _stray_item(self, m: Any, partner: tuple[int, int]) -> None:
        """A MISSION_ITEM(_INT) that is no part of an upload: counted and answered as ArduPilot does (module doc)."""
        self.ep.counters.reject("mission_unexpected")
        up = self._up
        if m.mission_type != MISSION:
            self._ack(partner, mavlink2.MAV_MISSION_UNSUPPORTED, m.mission_type)
        elif up is None:
            self._ack(partner, mavlink2.MAV_MISSION_ERROR)
        elif m.seq != len(up.items):
            self._ack(partner, mavlink2.MAV_MISSION_INVALID_SEQUENCE)
        else:
            self._ack(partner, mavlink2.MAV_MISSION_DENIED)

    def _guided(self, m: Any, t_ns: int, partner: tuple[int, int]) -> None:
        """A guided-mode go-to: a position goal (the item's yaw, hold and radius are not used, as in ArduPilot Rover),
        or refused now with check_item's reason."""
        item = raw_from_msg(m)
        result = check_item(item)
        if result != mavlink2.MAV_MISSION_ACCEPTED:
            self._ack(partner, result)
            return
        (goal,) = to_local_items([item], self.origin)
        self.on_guided(m, GoalCommand(t_ns, goal.x_m, goal.y_m, guided_only=True))

    def set_current(self, seq: int, t_ns: int) -> bool:
        """Fly on from item `seq` (MISSION_SET_CURRENT, MAV_CMD_DO_SET_MISSION_CURRENT); False (and counted as
        'mission_seq') if the mission has no such item.  The loop answers with MISSION_CURRENT."""
        if not 0 <= seq < len(self.items):
            self.ep.counters.reject("mission_seq")
            return False
        self.on_mission(MissionSetCurrent(t_ns, seq))
        return True

    def _send_item(self, m: Any, partner: tuple[int, int]) -> None:
        if m.mission_type != MISSION or not 0 <= m.seq < len(self.items):
            self._ack(partner, mavlink2.MAV_MISSION_INVALID_SEQUENCE, m.mission_type)
            return
        it = self.items[m.seq]
        mav = self.ep.mav
        if m.get_type() == "MISSION_REQUEST_INT":
            msg = mav.mission_item_int_encode(
                partner[0],
                partner[1],
                it.seq,
                it.frame,
                it.command,
                it.current,
                it.autocontinue,
                it.param1,
                it.param2,
                it.param3,
                it.param4,
                it.x,
                it.y,
                it.z,
                MISSION,
            )
        else:
            scale = 1e-7 if it.frame in GLOBAL_FRAMES else 1e-4
            msg = mav.mission_item_encode(
                partner[0],
                partner[1],
                it.seq,
                it.frame,
                it.command,
                it.current,
                it.autocontinue,
                it.param1,
                it.param2,
                it.param3,
                it.param4,
                it.x * scale,
                it.y * scale,
                it.z,
                MISSION,
            )
        self.ep.send(msg)

    def _commit(self, items: list[RawItem], t_ns: int, partner: tuple[int, int]) -> None:
        self.items = list(items)
        self.uploads += 1
        # queued for the loop before the ground station hears ACCEPTED: what it sends next comes after the mission
        self.on_mission(MissionCommand(t_ns=t_ns, items=to_local_items(self.items, self.origin)))
        self._ack(partner, mavlink2.MAV_MISSION_ACCEPTED)

    def tick(self, t_ns: int) -> None:
        """Re-request a missing item after 1 s; give up (OPERATION_CANCELLED) after 5 tries."""
        up = self._up
        if up is None or t_ns - up.last_request_ns < REQUEST_RETRY_NS:
            return
        up.retries += 1
        if up.retries > MAX_RETRIES:
            self.ep.counters.reject("mission_timeout")
            self._fail(mavlink2.MAV_MISSION_OPERATION_CANCELLED)
        else:
            self._request(t_ns)
