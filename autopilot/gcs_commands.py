"""The onboard loop's ground-station commands and mission steps (autopilot.loop calls them; no I/O).

`GcsCommands.command` applies one GcsCommand: arm / disarm and mode requests go to the ModeManager; a
fly-to goal replaces any mission; an uploaded mission (autopilot.mission.MissionSequencer) starts at its
first item, an empty upload clears it (HOLD if it was being flown), "go to waypoint N" flies on from item N.
`arrived` is the loop's "the plan ended inside the goal circle": the next item, a hold at this one, or the
end (HOLD, `goal_reached`).  Each mission step is recorded as a MissionEvent through the loop's writer.

The loop flies in AUTO, GUIDED and RTL (ArduPilot Rover's meanings):
- AUTO flies the uploaded mission item by item, or the last fly-to goal (or the start-up goal);
- GUIDED flies the last fly-to goal (a fly-to received in RTL switches to GUIDED, as ArduPilot does); a guided-only
  goal (MAVLink's guided-mode go-to MISSION_ITEM current = 2, SET_POSITION_TARGET_*, DO_REPOSITION without its
  change-mode flag) is taken in GUIDED only, else refused and recorded as a mode refusal, as in Rover; a goal given as
  an offset from the vessel (GoalCommand.frame: SET_POSITION_TARGET_LOCAL_NED in LOCAL_OFFSET_NED, BODY_NED or
  BODY_OFFSET_NED) is measured from the pose the loop passes, its estimate of the last control cycle, as Rover's
  handle_set_position_target_local_ned measures it from its current location and yaw (refused while that is unknown);
  a goal that enters GUIDED (DO_REPOSITION with MAV_DO_REPOSITION_FLAGS_CHANGE_MODE) switches to GUIDED first, and is
  refused with the mode's refusal when it cannot (Rover's handle_command_int_do_reposition);
- RTL flies home, the position where the vessel was armed (the start-up world's start until then), and
  switches to HOLD there ("RTL complete: home reached").  The mission stays where it was: its hold timer and
  item changes wait, and the next AUTO or GUIDED (also from the HOLD that RTL ended in) flies on to what RTL
  interrupted, the mission's current item or else the goal RTL replaced.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from autopilot.executor import PlanExecutor
from autopilot.messages import (
    ArmCommand,
    GcsCommand,
    GoalCommand,
    GoalFrame,
    MissionCommand,
    MissionItem,
    MissionSetCurrent,
    Refusal,
    RefusalKind,
    SetHomeCommand,
    SetModeCommand,
    VehicleMode,
)
from autopilot.mission import Arrival, MissionSequencer
from autopilot.modes import ModeManager
from autopilot.records import TOPIC_MISSION, MissionEvent, MissionEventKind
from autopilot.replan_manager import ReplanManager

__all__ = ["GUIDED_ONLY", "GcsCommands", "Refusal", "RefusalKind"]

# (Refusal and RefusalKind, what `command` returns, live in autopilot.messages beside the commands: the ports and the
# links take them from there, and answer by the kind, never by the text)

# why a guided-only goal is refused outside GUIDED, without the mode: the ground station's sentence is "DO_REPOSITION
# refused: needs GUIDED mode", the log summary's "DO_REPOSITION refused in HOLD: needs GUIDED mode"
GUIDED_ONLY = "needs GUIDED mode"


class GcsCommands:
    """The ground station's commands and the uploaded mission, applied to the loop's modes, goal and executor."""

    def __init__(self, modes: ModeManager, manager: ReplanManager, executor: PlanExecutor,
                 write: Callable[[str, object], None], item_radius_m: float,
                 home_xy: tuple[float, float] = (0.0, 0.0)) -> None:
        self.modes, self.manager, self.executor = modes, manager, executor
        self._write = write
        self._item_radius_m = item_radius_m    # the goal circle of a mission item without an acceptance radius
        self.mission = MissionSequencer()       # a ground station's uploaded waypoints, flown in order
        self.goal_reached = False
        self.home = home_xy                     # RTL's goal: where the vessel was armed (m, m)
        self._interrupted: tuple[float, float, float] | None = None   # the goal RTL replaced (None: no goal)
        self._after_rtl = False                 # RTL replaced the goal, and nothing has replaced it since
        modes.guards[VehicleMode.AUTO] = self._auto_guard

    def _auto_guard(self) -> str | None:
        """Why AUTO cannot be entered now (ArduPilot: "No Mission. Can't set AUTO."), or None.  What AUTO would fly
        is what _set_mode gives it: after RTL what RTL interrupted (the goal set then is home), else the goal."""
        item = self.mission.active and self.mission.current is not None
        goal = self._interrupted is not None if self._after_rtl else self.manager.goal_set
        return None if item or goal else "no mission item or goal to fly (upload a mission or send a fly-to first)"

    def command(self, cmd: GcsCommand, t_ns: int, checks: dict[str, bool],
                position: tuple[float, float] | None = None, heading_rad: float = math.nan) -> Refusal | None:
        """Apply one command received at t_ns; `checks` are the arming checks (ModeManager.arm), `position` the
        vessel's estimated position (x_m, y_m; None: unknown), which becomes home when it arms, and `heading_rad`
        its estimated heading (NaN: unknown); a goal given as an offset from the vessel (GoalCommand.frame) is
        measured from them (_goal_position).  Returns why an arming, mode, set-home or goal request was refused
        (its kind, and one sentence for the ground station), or None."""
        if isinstance(cmd, ArmCommand):
            if cmd.arm:
                was = self.modes.armed
                if not self.modes.arm("ground station", t_ns, checks, force=cmd.force, source="gcs"):
                    return Refusal(RefusalKind.ARMING, self.modes.last_refusal)
                if self.modes.armed and not was:
                    self.executor.hold_here()        # hold where it is now, not where it was disarmed
                    if position is not None:
                        self.home = position
            else:
                self.modes.disarm("ground station", t_ns, source="gcs")
                self.manager.retry()                 # a planner failure is not carried over to the next arming
        elif isinstance(cmd, SetModeCommand):
            return self._set_mode(cmd.mode, "ground station", t_ns)
        elif isinstance(cmd, GoalCommand):
            in_guided = self.modes.mode is VehicleMode.GUIDED
            if cmd.guided_only and not cmd.enter_guided and not in_guided:    # (Rover's guided targets)
                self.modes.refuse(t_ns, cmd.request, "ground station", GUIDED_ONLY, source="gcs")
                return Refusal(RefusalKind.GUIDED_ONLY, self.modes.last_refusal)
            goal = _goal_position(cmd, position, heading_rad)
            if goal is None:                # an offset from a pose not known yet (before any mode change)
                return _no_pose(cmd)
            if cmd.enter_guided and not in_guided:      # (Rover's DO_REPOSITION)
                refused = self._set_mode(VehicleMode.GUIDED, f"ground station: {cmd.request}", t_ns)
                if refused is not None:
                    return refused
            if self.modes.mode is VehicleMode.RTL:    # a fly-to ends RTL (ArduPilot: GUIDED)
                self._set_mode(VehicleMode.GUIDED, "ground station: fly-to during RTL", t_ns)
            if self.mission.active:   # a fly-to replaces the mission
                self._event(t_ns, MissionEventKind.REPLACED)
            self.mission.drop()
            self.manager.set_goal(*goal)
            self._after_rtl = False
            self._new_goal()
        elif isinstance(cmd, MissionCommand):
            was_flying, had = self.mission.active, bool(self.mission.items)
            first = self.mission.load(cmd.items)
            if first is not None:
                self._event(t_ns, MissionEventKind.LOADED)
                self.fly_to(first, t_ns)
                self._new_item_goal()
            elif had:
                self._event(t_ns, MissionEventKind.CLEARED)
                if was_flying:        # cleared while flying it: stop there
                    self.manager.goal_set = False
                    self.executor.hold()
                    self.modes.request(VehicleMode.HOLD, "mission cleared", t_ns, source="mission")
        elif isinstance(cmd, SetHomeCommand):
            home = position if cmd.current else (cmd.x_m, cmd.y_m)
            if home is None or not (math.isfinite(home[0]) and math.isfinite(home[1])):
                return Refusal(RefusalKind.NO_POSE, "SET_HOME refused: the vessel's position is not known yet")
            self.home = home
            if self.modes.mode is VehicleMode.RTL:     # on to the new home
                self._goal_home()
        elif isinstance(cmd, MissionSetCurrent):
            item = self.mission.set_current(cmd.seq)
            if item is not None:      # (an unknown item changes nothing; the link refused it already)
                self.fly_to(item, t_ns)
                self._new_item_goal()
        return None

    def _new_goal(self) -> None:
        self.goal_reached = False
        self.executor.hold()

    def _new_item_goal(self) -> None:
        """A mission item became current: flown now, except in RTL (flown when AUTO resumes)."""
        if self.modes.mode is not VehicleMode.RTL:
            self._new_goal()

    def _set_mode(self, mode: VehicleMode, reason: str, t_ns: int) -> Refusal | None:
        """A mode request (returns why it was refused, or None); entering RTL sets home as the goal, leaving it
        restores what RTL interrupted.  Asking to fly is also the operator's retry after a planner failure."""
        before = self.modes.mode
        if not self.modes.request(mode, reason, t_ns, source="gcs"):
            return Refusal(RefusalKind.MODE, self.modes.last_refusal)
        if mode is not VehicleMode.HOLD:
            self.manager.retry()
        if self.modes.mode is before:
            return None
        if mode is VehicleMode.RTL:
            if not self._after_rtl:
                g = self.manager.world.goal
                self._interrupted = (g.x_m, g.y_m, g.radius_m) if self.manager.goal_set else None
            self._after_rtl = True
            self._goal_home()
            self._new_goal()
        elif self._after_rtl and mode is not VehicleMode.HOLD:     # RTL, or the HOLD it ended in, is left
            self._after_rtl = False
            item = self.mission.current
            if self.mission.active and item is not None:
                self.fly_to(item, t_ns)
            elif self._interrupted is not None:
                self.manager.set_goal(*self._interrupted)
            else:
                self.manager.goal_set = False
            self._new_goal()
        return None

    def _goal_home(self) -> None:
        """RTL's goal: home, in a circle of the start-up goal's radius."""
        self.manager.set_goal(self.home[0], self.home[1], self._item_radius_m)

    def fly_to(self, item: MissionItem, t_ns: int) -> None:
        """A mission item as the goal: its acceptance radius, or the start-up goal's radius where it gives none.
        In RTL the item only becomes current; it is flown when AUTO resumes."""
        r = item.acceptance_radius_m if item.acceptance_radius_m > 0.0 else self._item_radius_m
        if self.modes.mode is not VehicleMode.RTL:
            self.manager.set_goal(item.x_m, item.y_m, r)
            self._after_rtl = False
        self._event(t_ns, MissionEventKind.CURRENT, item, r)

    def tick(self, t_ns: int) -> None:
        """The hold at a mission item is over: on to the next (not in RTL: the mission waits)."""
        if self.modes.mode is VehicleMode.RTL:
            return
        nxt = self.mission.tick(t_ns)
        if nxt is not None:
            self.fly_to(nxt, t_ns)

    def arrived(self, t_ns: int) -> None:
        """The plan ended inside the goal circle: home in RTL (HOLD), else the next mission item, a hold at this
        one, or the end."""
        if self.modes.mode is VehicleMode.RTL:
            self.manager.goal_set = False
            self.modes.request(VehicleMode.HOLD, "RTL complete: home reached", t_ns, source="mission")
            return
        held = self.mission.current
        arrival = self.mission.arrived(t_ns)
        if arrival is not Arrival.NO_MISSION:
            self._event(t_ns, MissionEventKind.REACHED, held, self.manager.world.goal.radius_m)
        if arrival is Arrival.NEXT:
            item = self.mission.current
            assert item is not None
            self.fly_to(item, t_ns)
            return
        self.manager.goal_set = False    # hold here (station keeping), no replans
        if arrival is Arrival.HOLDING:
            return
        self.goal_reached = True
        if arrival is Arrival.COMPLETE:
            self._event(t_ns, MissionEventKind.COMPLETE)
        reason = (f"mission complete: goal reached (item {self.mission.reached_seq})" if arrival is Arrival.COMPLETE
                  else "plan complete: goal reached")
        self.modes.request(VehicleMode.HOLD, reason, t_ns, source="mission")

    def _event(self, t_ns: int, kind: MissionEventKind, item: MissionItem | None = None,
               radius_m: float = math.nan) -> None:
        ms = self.mission
        seq = item.seq if item is not None else ms.reached_seq if kind is MissionEventKind.COMPLETE else -1
        self._write(TOPIC_MISSION, MissionEvent(
            t_ns, kind, seq, len(ms.items), item.x_m if item else math.nan, item.y_m if item else math.nan, radius_m,
            item.hold_s if item else math.nan))


def _goal_position(cmd: GoalCommand, position: tuple[float, float] | None,
                   heading_rad: float) -> tuple[float, float] | None:
    """The goal's position in the local frame (x_m north, y_m east), as Rover's handle_set_position_target_local_ned
    turns a SET_POSITION_TARGET_LOCAL_NED into a location: LOCAL as given; LOCAL_OFFSET the vessel's position plus
    (north, east); BODY_OFFSET (BODY_NED and BODY_OFFSET_NED alike) the vessel's position plus (forward, starboard)
    rotated by its heading (clockwise from north).  None when an offset is given and the position (or, for the body
    frame, the heading) is not known."""
    if cmd.frame is GoalFrame.LOCAL:
        return cmd.x_m, cmd.y_m
    if position is None or not (math.isfinite(position[0]) and math.isfinite(position[1])):
        return None
    if cmd.frame is GoalFrame.LOCAL_OFFSET:
        return position[0] + cmd.x_m, position[1] + cmd.y_m
    if not math.isfinite(heading_rad):
        return None
    c, s = math.cos(heading_rad), math.sin(heading_rad)
    return position[0] + c * cmd.x_m - s * cmd.y_m, position[1] + s * cmd.x_m + c * cmd.y_m


def _no_pose(cmd: GoalCommand) -> Refusal:
    """Why a goal given as an offset from the vessel is refused when its pose is not known."""
    what = "position is" if cmd.frame is GoalFrame.LOCAL_OFFSET else "position and heading are"
    return Refusal(RefusalKind.NO_POSE, f"{cmd.request} refused: the vessel's {what} not known yet (the goal is an "
                   "offset from it)")
