"""Stand-ins for the onboard loop in the MAVLink ground-station tests: a thread that answers a link's commands
(`LoopStandIn`) as a simple rule or the loop's own GcsCommands decide, and the bridge of a vehicle link into a
lockstep mission's loop."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from types import SimpleNamespace
from typing import Any

from _drv_common import wait_until

from autopilot.gcs_commands import GcsCommands
from autopilot.messages import GoalCommand, Refusal, RefusalKind, SetModeCommand, VehicleMode
from autopilot.modes import ModeManager
from drivers.mavlink_vehicle import MavlinkVehicleLink


class LoopStandIn:
    """What the onboard loop does with a GroundStationLink's commands, for driver tests without a loop: a thread
    polls the link every 5 ms, keeps each command in `commands` and answers it with command_result (`refuse(cmd)`:
    why it is refused, a Refusal, or None to carry it out).  Arming and mode requests are acknowledged only then."""

    def __init__(self, link: Any, refuse: Callable[[Any], Refusal | None] | None = None) -> None:
        self.link = link
        self.refuse = refuse or (lambda cmd: None)
        self.commands: list[Any] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="loop-stand-in", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(0.005):
            for cmd in self.link.poll():
                with self._lock:
                    self.commands.append(cmd)
                self.link.command_result(cmd, self.refuse(cmd))

    def take(self) -> list[Any]:
        """The commands seen since the last take."""
        with self._lock:
            out, self.commands = self.commands, []
        return out

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(2.0)


class ModeDecisions:
    """A LoopStandIn `refuse` that keeps the mode the way the loop would for guided go-tos: mode requests are carried
    out, and a guided-only goal is refused outside GUIDED (in the loop: autopilot.gcs_commands.GcsCommands)."""

    def __init__(self, mode: VehicleMode = VehicleMode.HOLD) -> None:
        self.mode = mode

    def __call__(self, cmd: Any) -> Refusal | None:
        if isinstance(cmd, SetModeCommand):
            self.mode = cmd.mode
        elif isinstance(cmd, GoalCommand) and cmd.guided_only and self.mode is not VehicleMode.GUIDED:
            return Refusal(RefusalKind.GUIDED_ONLY, f"{cmd.request} refused: needs GUIDED mode")
        return None


class _GoalKeeper:
    """The loop's ReplanManager as far as GcsCommands uses it: the goal it was given (nothing is planned)."""

    def __init__(self) -> None:
        self.goal_set = False
        self.world = SimpleNamespace(goal=SimpleNamespace(x_m=0.0, y_m=0.0, radius_m=1.0))

    def set_goal(self, x_m: float, y_m: float, radius_m: float | None = None) -> None:
        r = self.world.goal.radius_m if radius_m is None else radius_m
        self.world = SimpleNamespace(goal=SimpleNamespace(x_m=x_m, y_m=y_m, radius_m=r))
        self.goal_set = True

    def retry(self) -> None:
        pass


class LoopDecisions:
    """A LoopStandIn `refuse` that decides as the onboard loop does: the loop's own GcsCommands and ModeManager
    (autopilot.gcs_commands, autopilot.modes), over a stand-in planner and executor that only keep the goal.  The
    vessel's estimate is fresh, its position `position` (default the origin; None: unknown) and its heading
    `heading_rad` (default north)."""

    def __init__(self) -> None:
        self.position: tuple[float, float] | None = (0.0, 0.0)
        self.heading_rad = 0.0
        self.modes = ModeManager()
        self.manager = _GoalKeeper()
        executor = SimpleNamespace(hold=lambda pose=None: None, hold_here=lambda: None)
        self.commands = GcsCommands(self.modes, self.manager, executor, lambda topic, record: None,  # type: ignore[arg-type]
                                    item_radius_m=1.0)

    def __call__(self, cmd: Any) -> Refusal | None:
        return self.commands.command(cmd, time.monotonic_ns(), {"state_fresh": True}, self.position, self.heading_rad)


def bridge_to_loop(vehicle: MavlinkVehicleLink) -> Callable[[Any], None]:
    """A lockstep injection (hil_sim.lockstep.run_mission's `injections`, at 0.0) that puts `vehicle` beside the
    mission's scripted ground station: the loop also polls the vehicle link's commands and answers them through it
    (command_result), and its telemetry also goes out on the wire.  The loop decides in sim time; a test that sends
    a request waits, in its injection, until the link has queued it (`queued`), so the next cycle takes it."""

    def bridge(m: Any) -> None:
        gcs = m.gcs
        poll, result, send = gcs.poll, gcs.command_result, gcs.send_telemetry

        def both_poll() -> list[Any]:
            return [*poll(), *vehicle.poll()]

        def both_result(cmd: Any, refused: Refusal | None) -> None:
            result(cmd, refused)
            vehicle.command_result(cmd, refused)

        def both_send(tel: Any) -> None:
            send(tel)
            vehicle.send_telemetry(tel)

        gcs.poll, gcs.command_result, gcs.send_telemetry = both_poll, both_result, both_send

    return bridge


def queued(vehicle: MavlinkVehicleLink, timeout_s: float = 10.0) -> bool:
    """Wait (wall time) until the vehicle link has a command queued for the loop."""
    return bool(wait_until(lambda: len(vehicle._commands) > 0, timeout_s))
