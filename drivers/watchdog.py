"""The device side's command watchdog: the last valid setpoint, or zero thrust once commands stop."""

from __future__ import annotations

from autopilot.clock import Clock
from autopilot.messages import ThrusterCommand, ThrusterFault


class CommandWatchdog:
    """Holds the last accepted command; `setpoint(now)` is zero thrust, disabled, once it is too old."""

    def __init__(self, timeout_ns: int) -> None:
        self.timeout_ns = int(timeout_ns)
        self.last: ThrusterCommand | None = None
        self.timeouts = 0  # how many times commands stopped (counted once per outage)
        self._in_timeout = False

    def accept(self, cmd: ThrusterCommand) -> None:
        self.last = cmd
        self._in_timeout = False

    def timed_out(self, now_ns: int) -> bool:
        return self.last is None or now_ns - self.last.t_ns > self.timeout_ns

    def setpoint(self, now_ns: int) -> ThrusterCommand:
        last = self.last
        if last is not None and not self.timed_out(now_ns):
            return last
        if last is not None and not self._in_timeout:
            self._in_timeout = True
            self.timeouts += 1
        az = last.azimuth_rad if last is not None else 0.0
        return ThrusterCommand(t_ns=now_ns, thrust_n=0.0, azimuth_rad=az, enable=False)

    def fault(self, now_ns: int) -> ThrusterFault:
        """CMD_TIMEOUT after commands stopped (not before the first one), else OK."""
        return (
            ThrusterFault.CMD_TIMEOUT
            if self.last is not None and self.timed_out(now_ns)
            else ThrusterFault.OK
        )

    def status_defaults(self, now_ns: int, fault: ThrusterFault | None,
                        enabled: bool | None) -> tuple[ThrusterFault, bool]:
        """A status report's fault and enabled flag, defaulted from the watchdog where not given."""
        return (self.fault(now_ns) if fault is None else fault,
                self.setpoint(now_ns).enable if enabled is None else enabled)


class WatchdogDevice:
    """The part every thruster device side shares: its setpoint and timeout through a CommandWatchdog.
    Subclasses set `self.watchdog` and `self.clock`."""

    watchdog: CommandWatchdog
    clock: Clock

    def setpoint(self) -> ThrusterCommand:
        """The command in force now: the last valid one, or zero thrust once it is older than the timeout."""
        return self.watchdog.setpoint(self.clock.now_ns())

    @property
    def timed_out(self) -> bool:
        return self.watchdog.timed_out(self.clock.now_ns())
