"""Guided targets of the vessel's MAVLink link (GuidedTargets, a part of drivers.mavlink_vehicle.MavlinkVehicleLink),
as ArduPilot Rover takes them.

DO_REPOSITION (COMMAND_INT, or COMMAND_LONG with latitude and longitude in
param5/6) with MAV_DO_REPOSITION_FLAGS_CHANGE_MODE in param2 (MAVProxy's `guided`) asks the loop to switch to GUIDED
and fly the goal (GoalCommand.enter_guided): ACCEPTED, or FAILED when GUIDED cannot be entered; without the flag it is
guided-only, DENIED outside GUIDED.  SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT are guided-only goals: MAVLink has no
ack for them, so a taken one is echoed (POSITION_TARGET_LOCAL_NED / _GLOBAL_INT) once the loop has taken it, and a
refused one is counted 'position_target_not_guided' (the loop records it and the STATUSTEXT says why).  The local one
is taken in LOCAL_NED and, as Rover, as an offset from the vessel in LOCAL_OFFSET_NED (north, east), BODY_NED and
BODY_OFFSET_NED (forward, starboard): the loop measures the offset from its estimate when it takes the goal, and
refuses it while that is unknown (counted 'position_target_no_position').  One that is no position goal (x and y
masked: a velocity, yaw or yaw-rate target; another frame; acceleration not masked, as Rover) is refused at once, in
any mode: counted 'position_target_unsupported' and said in a STATUSTEXT naming what was not supported
(_target_unsupported).
"""

from __future__ import annotations

import math
import threading
from typing import TYPE_CHECKING, Any

from pymavlink.dialects.v20 import common as mavlink2

from autopilot.messages import GoalCommand, GoalFrame, Severity
from drivers.mavlink_core import MavEndpoint, param_int
from drivers.mavlink_mission import GLOBAL_FRAMES
from drivers.mavlink_nav import valid_latlon

if TYPE_CHECKING:
    from autopilot.messages import GcsCommand
    from drivers.mavlink_vehicle import VehicleOptions

POSITION_IGNORE_XY = 0b11  # SET_POSITION_TARGET_* type_mask bits: x, y ignored
VELOCITY_IGNORE = 0b111 << 3
ACCELERATION_IGNORE = 0b111 << 6
YAW_IGNORE = 1 << 10
YAW_RATE_IGNORE = 1 << 11
UNSUPPORTED_TEXT_PERIOD_NS = 5_000_000_000  # the same 'ignored: ...' STATUSTEXT at most this often (each is counted)
# SET_POSITION_TARGET_LOCAL_NED's frames, as Rover's handle_set_position_target_local_ned takes them
LOCAL_TARGET_FRAMES = {
    mavlink2.MAV_FRAME_LOCAL_NED: GoalFrame.LOCAL,
    mavlink2.MAV_FRAME_LOCAL_OFFSET_NED: GoalFrame.LOCAL_OFFSET,
    mavlink2.MAV_FRAME_BODY_NED: GoalFrame.BODY_OFFSET,          # (Rover: an offset from the vessel, as the next)
    mavlink2.MAV_FRAME_BODY_OFFSET_NED: GoalFrame.BODY_OFFSET,
}
REPOSITION_FRAMES = (
    mavlink2.MAV_FRAME_GLOBAL,
    mavlink2.MAV_FRAME_GLOBAL_INT,
    mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
)


class GuidedTargets:
    """DO_REPOSITION and SET_POSITION_TARGET_* of MavlinkVehicleLink (the module doc); the link provides what is
    declared here."""

    ep: MavEndpoint
    options: VehicleOptions
    _lock: threading.Lock
    _unsupported_said: dict[str, int]      # STATUSTEXT 'ignored: ...' -> when it was last said

    def _ack(self, m: Any, result: int) -> None:
        raise NotImplementedError

    def _queue_for_decision(self, m: Any, command: GcsCommand, mav_cmd: int | None = None, echo: bool = False) -> None:
        raise NotImplementedError

    def send_status_text(self, text: str, severity: Severity = Severity.INFO) -> None:
        raise NotImplementedError

    def _boot_ms(self, t_ns: int) -> int:
        raise NotImplementedError

    def _reposition(self, m: Any, t_ns: int, lat_deg: float, lon_deg: float) -> None:
        """MAV_CMD_DO_REPOSITION, as Rover's handle_command_int_do_reposition: with MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
        the loop switches to GUIDED and flies it (FAILED if it cannot), without it the goal is guided-only (DENIED
        outside GUIDED).  DENIED at once, with a STATUSTEXT saying why: latitude and longitude both 0 (Rover: no
        position given), a position no latitude/longitude can be, and a ground speed (param1 > 0; -1, 0 or NaN: the
        default, as Rover) other than the vessel's one speed (options.speed_mps), which its trims cannot change (Rover
        would fly it).  param4's yaw is carried (not flown)."""
        refused = self._reposition_refusal(m, lat_deg, lon_deg)
        if refused is not None:
            self._ack(m, mavlink2.MAV_RESULT_DENIED)
            self.send_status_text(f"DO_REPOSITION refused: {refused}", Severity.WARNING)
            return
        x, y = self.options.origin.to_local(lat_deg, lon_deg)
        yaw = math.radians(m.param4) if math.isfinite(m.param4) else math.nan
        change_mode = bool(param_int(m.param2, 0) & mavlink2.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE)
        goal = GoalCommand(t_ns, x, y, yaw, guided_only=not change_mode, enter_guided=change_mode,
                           request="DO_REPOSITION")
        self._queue_for_decision(m, goal)     # (refused: FAILED, or DENIED when guided-only, by the refusal's kind)

    def _target_unsupported(self, m: Any, t_ns: int, frames: tuple[int, ...], frames_said: str) -> bool:
        """A SET_POSITION_TARGET_* that is no position goal (a frame other than `frames`, or a type_mask that leaves
        out x or y: a velocity, yaw or yaw-rate target) or, as in Rover, one whose acceleration is not masked: counted
        'position_target_unsupported' and said in a STATUSTEXT warning naming what was not supported (the same text
        at most every 5 s).  True when `m` was refused so."""
        kind, mask = m.get_type(), m.type_mask
        if m.coordinate_frame not in frames:
            frame = mavlink2.enums["MAV_FRAME"].get(m.coordinate_frame)
            name = frame.name.removeprefix("MAV_FRAME_") if frame is not None else str(m.coordinate_frame)
            why = f"frame {name} not supported ({frames_said} only)"
        elif mask & POSITION_IGNORE_XY != POSITION_IGNORE_XY and mask & POSITION_IGNORE_XY:
            why = "a position needs both x and y"
        elif mask & POSITION_IGNORE_XY:
            asked = [what for bits, what in ((VELOCITY_IGNORE, "velocity"), (ACCELERATION_IGNORE, "acceleration"),
                                             (YAW_IGNORE, "yaw"), (YAW_RATE_IGNORE, "yaw rate"))
                     if mask & bits != bits]
            why = (f"{' and '.join(asked)} target{'s' if len(asked) > 1 else ''} not supported (position only)"
                   if asked else "no position in type_mask")
        elif mask & ACCELERATION_IGNORE != ACCELERATION_IGNORE:
            why = "set ACC_IGNORE in type_mask"       # (Rover: "Ignoring ...; set ACC_IGNORE in mask")
        else:
            return False
        self.ep.counters.reject("position_target_unsupported")
        text = f"{kind} ignored: {why}"
        with self._lock:
            due = self._unsupported_said.get(text, t_ns - UNSUPPORTED_TEXT_PERIOD_NS) + UNSUPPORTED_TEXT_PERIOD_NS
            if t_ns >= due:
                self._unsupported_said[text] = t_ns
        if t_ns >= due:
            self.send_status_text(text, Severity.WARNING)
        return True

    def _reposition_refusal(self, m: Any, lat_deg: float, lon_deg: float) -> str | None:
        """Why DO_REPOSITION `m` (at lat_deg, lon_deg) is refused before the loop sees it, or None."""
        if not valid_latlon(lat_deg, lon_deg):
            return "no such latitude/longitude"
        if round(lat_deg * 1e7) == 0 and round(lon_deg * 1e7) == 0:      # (as COMMAND_INT's x, y: degE7)
            return "latitude and longitude are 0 (no position)"
        speed, own = m.param1, self.options.speed_mps
        if not (speed > 0.0) or math.isclose(speed, own, rel_tol=0.01, abs_tol=0.005):     # (NaN: the default)
            return None
        if not math.isfinite(own):
            return f"ground speed {speed:g} m/s not supported (param1 -1 for the default)"
        return f"ground speed {speed:g} m/s not supported, the vessel's is {own:g} m/s (param1 -1 for it)"

    def _position_target(self, m: Any, t_ns: int) -> None:
        """SET_POSITION_TARGET_LOCAL_NED: a guided-only goal (x, y; yaw if not masked), echoed when taken; no position
        goal: refused and said (_target_unsupported).  In LOCAL_NED x, y are the local frame's; in LOCAL_OFFSET_NED
        metres north and east of the vessel, in BODY_NED and BODY_OFFSET_NED metres forward and to starboard of it
        (yaw relative to its heading), as Rover: the loop measures them from its estimated pose when it takes the
        goal (GoalFrame, autopilot.gcs_commands), so no pose is read on this thread."""
        if self._target_unsupported(m, t_ns, tuple(LOCAL_TARGET_FRAMES),
                                    "LOCAL_NED, LOCAL_OFFSET_NED, BODY_NED or BODY_OFFSET_NED"):
            return
        if not (math.isfinite(m.x) and math.isfinite(m.y)):
            self.ep.counters.reject("non_finite")
            return
        yaw = m.yaw if not (m.type_mask & YAW_IGNORE) and math.isfinite(m.yaw) else math.nan
        goal = GoalCommand(t_ns, float(m.x), float(m.y), float(yaw), guided_only=True,
                           request="SET_POSITION_TARGET_LOCAL_NED", frame=LOCAL_TARGET_FRAMES[m.coordinate_frame])
        self._queue_for_decision(m, goal, echo=True)

    def _position_target_global(self, m: Any, t_ns: int) -> None:
        """SET_POSITION_TARGET_GLOBAL_INT in a global frame (lat_int, lon_int degE7): as the local one."""
        if self._target_unsupported(m, t_ns, GLOBAL_FRAMES, "a global frame"):
            return
        if not valid_latlon(m.lat_int * 1e-7, m.lon_int * 1e-7):
            self.ep.counters.reject("position_target_range")
            return
        x, y = self.options.origin.to_local(m.lat_int * 1e-7, m.lon_int * 1e-7)
        yaw = m.yaw if not (m.type_mask & YAW_IGNORE) and math.isfinite(m.yaw) else math.nan
        goal = GoalCommand(t_ns, x, y, float(yaw), guided_only=True, request="SET_POSITION_TARGET_GLOBAL_INT")
        self._queue_for_decision(m, goal, echo=True)

    def _echo_position_target(self, m: Any, t_ns: int) -> None:
        """The taken SET_POSITION_TARGET_* back as POSITION_TARGET_* (the sender's way to see it had effect)."""
        mav, boot_ms = self.ep.mav, self._boot_ms(t_ns)
        rest = (m.vx, m.vy, m.vz, m.afx, m.afy, m.afz, m.yaw, m.yaw_rate)
        if m.get_type() == "SET_POSITION_TARGET_GLOBAL_INT":
            msg = mav.position_target_global_int_encode(boot_ms, m.coordinate_frame, m.type_mask, m.lat_int,
                                                        m.lon_int, m.alt, *rest)
        else:
            msg = mav.position_target_local_ned_encode(boot_ms, m.coordinate_frame, m.type_mask, m.x, m.y, m.z,
                                                       *rest)
        self.ep.send(msg)
