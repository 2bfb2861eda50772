"""The interfaces the onboard loop needs from hardware (ports); drivers/ implements them.

Every method here is non-blocking and safe to call from the control thread. Implementations
stamp received data with the clock they were given, count every rejected input by reason in
`stats()`, and never let a bad frame, a bus error or a silent peer raise into the loop.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from autopilot.messages import (
    GcsCommand,
    LinkStats,
    NavState,
    Refusal,
    SensorReading,
    Telemetry,
    ThrusterCommand,
    ThrusterStatus,
)


@runtime_checkable
class ThrusterLink(Protocol):
    """The azimuthing thruster: one setpoint out per control cycle, the latest feedback in."""

    def command(self, thrust_n: float, azimuth_rad: float, enable: bool) -> ThrusterCommand:
        """Send one setpoint; return what was actually sent after clamping to the limits.

        Non-finite inputs are sent as zero thrust, disabled (`limited` True). A transport
        failure is counted and reported as `sent=False`, never raised.
        """
        ...

    def status(self) -> ThrusterStatus | None:
        """The latest feedback (its `t_ns` is when it arrived), or None if none yet."""
        ...

    def stats(self) -> LinkStats:
        """tx / rx / rejected-by-reason / bus-error counters and the last receipt time."""
        ...

    def close(self) -> None:
        """Stop receiving and release the transport (idempotent)."""
        ...


@runtime_checkable
class StateSource(Protocol):
    """Navigation input: a fused state with covariance, and/or raw sensor readings."""

    def latest(self) -> NavState | None:
        """The freshest state (its `t_ns` is when it arrived), or None if none yet."""
        ...

    def sensors(self) -> list[SensorReading]:
        """Raw sensor readings received since the last call (oldest first; may be empty)."""
        ...

    def stats(self) -> LinkStats: ...

    def close(self) -> None: ...


@runtime_checkable
class GroundStationLink(Protocol):
    """Operator link: commands and missions in, telemetry out."""

    def poll(self) -> list[GcsCommand]:
        """Commands received since the last call, oldest first (may be empty)."""
        ...

    def send_telemetry(self, telemetry: Telemetry) -> None:
        """Publish the vessel's state; also sets the mode/armed state the link reports, and says each of its
        `status_texts` once, in order (MAVLink: a STATUSTEXT each)."""
        ...

    def command_result(self, command: GcsCommand, refused: Refusal | None) -> None:
        """What the loop did with `command` (one of poll's): None = carried out, else why it was refused (its kind and
        one sentence).  The link answers the request with it (MAVLink: the COMMAND_ACK of an arming or mode request,
        its result by the refusal's kind, and the refusal's text as STATUSTEXT)."""
        ...

    def stats(self) -> LinkStats: ...

    def close(self) -> None: ...
