"""The azimuthing thruster over CAN: DBC codec (cantools), the autopilot's ThrusterLink and the device side.

Frames are defined in drivers/thruster.dbc: THRUSTER_CMD (0x100) from the autopilot every control
cycle, and THRUSTER_STATUS (0x101) from the thruster, each with a 4-bit rolling counter and an 8-bit
checksum: a receiver rejects a bad checksum and a repeated counter (a frozen sender), so a stuck status
frame ages like a silent thruster. Both sides are drivers.can_bus.CanEndpoint: one receive thread each
("can-rx:link" / "can-rx:device", started in the constructor, stopped by close()), every bad frame counted,
a dead bus reopened with a bounded back-off; opened from a config while the bus cannot be reached
(`BusUnreachableError`: the server not up yet), an endpoint starts down and opens the bus the same way.
A config that cannot work (`BusOpenError`) is raised at once.
"""

from __future__ import annotations

import functools
import math
import threading
from collections.abc import Callable
from importlib import resources
from typing import Any

import can
import cantools

from autopilot.clock import Clock
from autopilot.messages import ThrusterCommand, ThrusterFault, ThrusterLimits, ThrusterStatus
from drivers.can_bus import CanEndpoint, open_bus, open_or_down
from drivers.config import CanConfig
from drivers.errors import LinkClosedError
from drivers.limits import clamp_setpoint
from drivers.watchdog import CommandWatchdog, WatchdogDevice

CMD_NAME = "THRUSTER_CMD"
STATUS_NAME = "THRUSTER_STATUS"


class FrameError(Exception):
    """A frame that failed validation; `reason` is the counter key ("checksum", "length", ...)."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


@functools.cache
def load_database() -> Any:
    """The thruster DBC shipped in drivers/ (parsed once)."""
    text = resources.files("drivers").joinpath("thruster.dbc").read_text(encoding="utf-8")
    return cantools.database.load_string(text, database_format="dbc")


def checksum(frame_id: int, data7: bytes) -> int:
    """0xFF - ((sum(bytes 0..6) + id_lo + id_hi) mod 256): the checksum in byte 7 of both frames."""
    return 0xFF - ((sum(data7[:7]) + (frame_id & 0xFF) + ((frame_id >> 8) & 0xFF)) & 0xFF)


class ThrusterCodec:
    """Encode/decode of the two thruster frames, counter and checksum included."""

    def __init__(self) -> None:
        db = load_database()
        self.cmd = db.get_message_by_name(CMD_NAME)
        self.status = db.get_message_by_name(STATUS_NAME)
        self.cmd_id: int = self.cmd.frame_id
        self.status_id: int = self.status.frame_id
        sig = self.cmd.get_signal_by_name("ThrustN")
        self.thrust_step_n: float = sig.scale
        self.wire_max_thrust_n: float = float(sig.maximum)
        self.azimuth_step_rad: float = self.cmd.get_signal_by_name("AzimuthRad").scale
        self.wire_max_status_thrust_n: float = float(self.status.get_signal_by_name("ThrustN").maximum)
        self.wire_max_rpm: float = float(self.status.get_signal_by_name("Rpm").maximum)

    def quantize(self, thrust_n: float, azimuth_rad: float) -> tuple[float, float]:
        """The values as the wire carries them (what the receiver will decode)."""
        t = round(thrust_n / self.thrust_step_n) * self.thrust_step_n
        a = round(azimuth_rad / self.azimuth_step_rad) * self.azimuth_step_rad
        return round(t, 6), round(a, 6)

    def encode_command(self, thrust_n: float, azimuth_rad: float, enable: bool, counter: int) -> bytes:
        values = {
            "ThrustN": thrust_n,
            "AzimuthRad": azimuth_rad,
            "Enable": int(enable),
            "Counter": counter & 0xF,
            "Checksum": 0,
        }
        body = bytearray(self.cmd.encode(values))
        body[7] = checksum(self.cmd_id, bytes(body))
        return bytes(body)

    def decode_command(self, data: bytes | bytearray) -> tuple[float, float, bool, int]:
        """(thrust_n, azimuth_rad, enable, counter); raises FrameError on length, checksum or range."""
        if len(data) != 8:
            raise FrameError("length")
        if data[7] != checksum(self.cmd_id, bytes(data)):
            raise FrameError("checksum")
        v = self.cmd.decode(bytes(data), decode_choices=False)
        if not (-math.pi - 1e-3 <= v["AzimuthRad"] <= math.pi + 1e-3):
            raise FrameError("range")
        return float(v["ThrustN"]), float(v["AzimuthRad"]), bool(v["Enable"]), int(v["Counter"])

    def encode_status(
        self,
        thrust_n: float,
        rpm: float,
        azimuth_rad: float,
        temperature_c: float,
        fault: ThrusterFault,
        enabled: bool,
        counter: int,
    ) -> bytes:
        """One THRUSTER_STATUS; values outside the wire range are clipped to it (never raised)."""

        def clip(x: float, name: str) -> float:
            s = self.status.get_signal_by_name(name)
            return min(max(x, float(s.minimum)), float(s.maximum))

        body = bytearray(
            self.status.encode(
                {
                    "ThrustN": clip(thrust_n, "ThrustN"),
                    "Rpm": clip(rpm, "Rpm"),
                    "AzimuthRad": clip(azimuth_rad, "AzimuthRad"),
                    "TemperatureC": int(round(clip(temperature_c, "TemperatureC"))),
                    "Fault": int(fault),
                    "Enabled": int(enabled),
                    "Counter": counter & 0xF,
                    "Checksum": 0,
                }
            )
        )
        body[7] = checksum(self.status_id, bytes(body))
        return bytes(body)

    def decode_status(self, data: bytes | bytearray, t_ns: int) -> tuple[ThrusterStatus, int]:
        """(status stamped t_ns, counter); raises FrameError on length, checksum, range or fault code."""
        if len(data) != 8:
            raise FrameError("length")
        if data[7] != checksum(self.status_id, bytes(data)):
            raise FrameError("checksum")
        v = self.status.decode(bytes(data), decode_choices=False)
        if not (-math.pi - 1e-3 <= v["AzimuthRad"] <= math.pi + 1e-3):
            raise FrameError("range")
        try:
            fault = ThrusterFault(int(v["Fault"]))
        except ValueError:
            raise FrameError("fault_code") from None
        st = ThrusterStatus(
            t_ns=t_ns,
            thrust_n=float(v["ThrustN"]),
            rpm=float(v["Rpm"]),
            azimuth_rad=float(v["AzimuthRad"]),
            temperature_c=float(v["TemperatureC"]),
            fault=fault,
            enabled=bool(v["Enabled"]),
        )
        return st, int(v["Counter"])


class RollingCounter:
    """A receiver's check of a sender's 4-bit rolling counter (+1 mod 16 per frame): a repeated value is a frozen
    sender (the frame is refused), a jump means lost frames (counted in `gaps`, the frame taken)."""

    def __init__(self) -> None:
        self.last: int | None = None
        self.gaps = 0

    def accept(self, counter: int) -> bool:
        """False for a repeat of the last value; else True, and `counter` becomes the last value."""
        if self.last is not None:
            step = (counter - self.last) & 0xF
            if step == 0:
                return False
            if step != 1:
                self.gaps += 1
        self.last = counter
        return True

    def forget(self) -> None:
        """After the bus was reopened: the sender's counter may have moved on meanwhile."""
        self.last = None


class CanThrusterLink(CanEndpoint):
    """The autopilot's ThrusterLink over CAN: sends THRUSTER_CMD, keeps the latest valid THRUSTER_STATUS.

    As the device does for commands, a status with a bad checksum is rejected ("checksum") and one whose
    counter repeats the previous one is rejected as stale ("counter_stale": a frozen controller repeating its
    last frame); neither replaces `status()` nor counts as a receipt, so the status ages and the loop's
    thruster_lost failsafe acts. A jump is accepted and counted (`counter_gaps`: lost frames).
    """

    def __init__(self, bus: can.BusABC | None, clock: Clock, limits: ThrusterLimits, own_bus: bool = True,
                 reopen: Callable[[], can.BusABC] | None = None, down_reason: str | None = None) -> None:
        self.limits = limits
        self.codec = ThrusterCodec()
        self._counter = 0
        self._status: ThrusterStatus | None = None
        self._status_counter = RollingCounter()     # the thruster's, in THRUSTER_STATUS
        super().__init__(bus, clock, own_bus, reopen, name="link", down_reason=down_reason)

    @property
    def counter_gaps(self) -> int:
        """Status frames lost, as jumps of their rolling counter."""
        return self._status_counter.gaps

    @classmethod
    def open(cls, cfg: CanConfig, clock: Clock, limits: ThrusterLimits) -> CanThrusterLink:
        """The link on the configured bus; it reopens that bus when it dies.  A bus that cannot be reached now
        (BusUnreachableError: the python-can-remote server not up yet, the adapter not plugged in) does not fail:
        the link starts down (`down_reason`, command() sent=False, no status: the loop's thruster_lost) and opens
        it on its receive thread with the same back-off.  A config that cannot work raises BusOpenError."""
        bus, why = open_or_down(cfg)
        return cls(bus, clock, limits, own_bus=True, reopen=functools.partial(open_bus, cfg), down_reason=why)

    def command(self, thrust_n: float, azimuth_rad: float, enable: bool) -> ThrusterCommand:
        if self.closed:
            raise LinkClosedError("CAN thruster link used after close()")
        t, a, en, limited = clamp_setpoint(
            self.limits, thrust_n, azimuth_rad, enable, wire_max_thrust_n=self.codec.wire_max_thrust_n
        )
        t, a = self.codec.quantize(t, a)
        data = self.codec.encode_command(t, a, en, self._counter)
        sent = self._send(self.codec.cmd_id, data)
        if sent:
            self._counter = (self._counter + 1) & 0xF
        return ThrusterCommand(
            t_ns=self.clock.now_ns(), thrust_n=t, azimuth_rad=a, enable=en, limited=limited, sent=sent
        )

    def status(self) -> ThrusterStatus | None:
        return self._status

    def _on_reopen(self) -> None:
        self._status_counter.forget()

    def _on_frame(self, msg: can.Message) -> None:
        if msg.is_remote_frame or msg.is_extended_id or msg.arbitration_id != self.codec.status_id:
            self.counters.reject("foreign")
            return
        t_ns = self.clock.now_ns()
        try:
            st, counter = self.codec.decode_status(msg.data, t_ns)
        except FrameError as exc:
            self.counters.reject(exc.reason)
            return
        except Exception:  # cantools decode errors on garbage
            self.counters.reject("decode")
            return
        if not self._status_counter.accept(counter):
            self.counters.reject("counter_stale")
            return
        self._status = st
        self.counters.on_rx(t_ns)


class CanThrusterDevice(CanEndpoint, WatchdogDevice):
    """The thruster's side (for the simulator): obeys valid THRUSTER_CMD frames, stops on a timeout.

    A frame whose counter repeats the previous one is rejected ("counter_stale"); a jump is
    accepted and counted ("counter_gap", i.e. lost frames). `setpoint()` gives zero thrust,
    disabled, once no valid command arrived for `command_timeout_ns`.
    """

    def __init__(self, bus: can.BusABC | None, clock: Clock, command_timeout_ns: int, own_bus: bool = True,
                 reopen: Callable[[], can.BusABC] | None = None, down_reason: str | None = None) -> None:
        self.watchdog = CommandWatchdog(command_timeout_ns)
        self.codec = ThrusterCodec()
        self._cmd_counter = RollingCounter()        # the link's, in THRUSTER_CMD
        self._status_counter = 0
        self._status_lock = threading.Lock()
        super().__init__(bus, clock, own_bus, reopen, name="device", down_reason=down_reason)

    @property
    def timeouts(self) -> int:
        return self.watchdog.timeouts

    @property
    def counter_gaps(self) -> int:
        """Command frames lost, as jumps of their rolling counter."""
        return self._cmd_counter.gaps

    @classmethod
    def open(cls, cfg: CanConfig, clock: Clock) -> CanThrusterDevice:
        """The device on the configured bus; it reopens that bus when it dies, and starts down (as the link does)
        when it cannot be reached now."""
        bus, why = open_or_down(cfg)
        return cls(bus, clock, cfg.command_timeout_ns, own_bus=True, reopen=functools.partial(open_bus, cfg),
                   down_reason=why)

    def _on_reopen(self) -> None:
        self._cmd_counter.forget()

    def _on_frame(self, msg: can.Message) -> None:
        if msg.is_remote_frame or msg.is_extended_id or msg.arbitration_id != self.codec.cmd_id:
            self.counters.reject("foreign")
            return
        try:
            thrust_n, azimuth_rad, enable, counter = self.codec.decode_command(msg.data)
        except FrameError as exc:
            self.counters.reject(exc.reason)
            return
        except Exception:
            self.counters.reject("decode")
            return
        if not self._cmd_counter.accept(counter):
            self.counters.reject("counter_stale")
            return
        t_ns = self.clock.now_ns()
        self.watchdog.accept(
            ThrusterCommand(
                t_ns=t_ns, thrust_n=thrust_n if enable else 0.0, azimuth_rad=azimuth_rad, enable=enable
            )
        )
        self.counters.on_rx(t_ns)

    def send_status(
        self,
        thrust_n: float,
        rpm: float,
        azimuth_rad: float,
        temperature_c: float,
        fault: ThrusterFault | None = None,
        enabled: bool | None = None,
    ) -> bool:
        """Send one THRUSTER_STATUS (the rolling counter advances when it was sent); fault defaults to
        CMD_TIMEOUT while timed out, else OK."""
        now = self.clock.now_ns()
        fault, enabled = self.watchdog.status_defaults(now, fault, enabled)
        with self._status_lock:
            data = self.codec.encode_status(thrust_n, rpm, azimuth_rad, temperature_c, fault, enabled,
                                            self._status_counter)
            sent = self._send(self.codec.status_id, data)
            if sent:
                self._status_counter = (self._status_counter + 1) & 0xF
        return sent
