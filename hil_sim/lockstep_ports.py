"""In-process implementations of the autopilot's ports over one VesselSim, for lockstep (SIL) runs.

Every port reads the injected SimClock and advances the simulator lazily to `clock.now_ns()`
(VesselSim steps on its own fixed grid, 200 Hz by default), so the onboard loop runs unchanged
and the simulator never runs ahead of the loop.  Received data is stamped with the time of
receipt, as the drivers stamp it.  Fault switches for tests: `LockstepThruster.link_up`,
`LockstepState.link_up`, `ScriptedGcs.lost_from_s`; plant faults go through `VesselSim.set_faults`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

from autopilot.clock import SimClock
from autopilot.messages import (
    GcsCommand,
    GnssFix,
    HeadingMeasurement,
    LinkStats,
    NavState,
    Refusal,
    SensorReading,
    Telemetry,
    ThrusterCommand,
    ThrusterStatus,
    YawRateMeasurement,
)
from drivers.limits import clamp_setpoint, limits_from_vessel
from hil_sim import sensors as hs
from hil_sim.vessel_io import NavOutput
from hil_sim.vessel_sim import VesselSim
from planner.geometry import wrap_pi

NAV_MODES = ("sensors", "odometry", "both")


class LockstepThruster:
    """ThrusterLink into the simulated azimuth thruster (clamped like the real links)."""

    def __init__(self, sim: VesselSim, clock: SimClock) -> None:
        self.sim = sim
        self.clock = clock
        self.limits = limits_from_vessel(sim.vessel_cfg.thruster)
        self.link_up = True
        self.tx = self.rx = 0
        self._status: ThrusterStatus | None = None
        self._last_rx: int | None = None

    def command(self, thrust_n: float, azimuth_rad: float, enable: bool) -> ThrusterCommand:
        now = self.clock.now_ns()
        t, a, en, limited = clamp_setpoint(self.limits, thrust_n, azimuth_rad, enable)
        if self.link_up:
            self.sim.command(t, a, en, now)
            self.tx += 1
        return ThrusterCommand(now, t, a, en, limited, sent=self.link_up)

    def status(self) -> ThrusterStatus | None:
        if self.link_up:
            now = self.clock.now_ns()
            self.sim.advance_to(now)
            s = self.sim.thruster_status()
            self._status = ThrusterStatus(now, s.thrust_n, s.rpm, s.azimuth_rad, s.temperature_c, s.fault, s.enabled)
            self._last_rx = now
            self.rx += 1
        return self._status

    def stats(self) -> LinkStats:
        return LinkStats(self.clock.now_ns(), self.tx, self.rx, {}, 0, self._last_rx)

    def close(self) -> None:
        self.link_up = False


class LockstepState:
    """StateSource: the simulator's raw sensors (GNSS, heading, gyro) and/or its fused odometry."""

    def __init__(self, sim: VesselSim, clock: SimClock, nav: str = "sensors", gnss_sd_m: float = math.nan,
                 heading_sd_rad: float = math.nan, gyro_sd_radps: float = math.nan) -> None:
        if nav not in NAV_MODES:
            raise ValueError(f"nav must be one of {NAV_MODES}, got {nav!r}")
        self.sim = sim
        self.clock = clock
        self.nav = nav
        self.link_up = True
        self._sd = (gnss_sd_m, heading_sd_rad, gyro_sd_radps)
        self._latest: NavState | None = None
        self._readings: list[SensorReading] = []
        self._polled_ns = -1
        self.rx = 0
        self._last_rx: int | None = None
        self._cov = sim.odometry.covariance()

    def _pump(self) -> None:
        now = self.clock.now_ns()
        if now == self._polled_ns:
            return
        self._polled_ns = now
        outs = self.sim.poll_outputs_timed(now)
        if not self.link_up:
            return
        g_sd, h_sd, r_sd = self._sd
        # each message is stamped when it was delivered, as a driver's receive thread stamps it: the readings of
        # one control period (50 Hz gyro, 20 Hz loop) keep their own times
        for at, o in outs:
            if isinstance(o, NavOutput):
                if self.nav != "sensors":
                    self._latest = NavState(at, o.x_m, o.y_m, wrap_pi(o.psi_rad), o.u_mps, o.v_mps, o.r_rad_s,
                                            self._cov, o.t_ns // 1000)
                    self._got(at)
            elif self.nav != "odometry":
                if isinstance(o, hs.GnssFix):
                    self._readings.append(GnssFix(at, o.x_m, o.y_m, math.nan, math.nan, g_sd))
                elif isinstance(o, hs.HeadingReading):
                    self._readings.append(HeadingMeasurement(at, o.heading_rad, h_sd))
                elif isinstance(o, hs.GyroReading):
                    self._readings.append(YawRateMeasurement(at, o.yaw_rate_rad_s, r_sd))
                else:
                    continue
                self._got(at)

    def _got(self, at: int) -> None:
        self.rx += 1
        self._last_rx = at

    def latest(self) -> NavState | None:
        self._pump()
        return self._latest

    def sensors(self) -> list[SensorReading]:
        self._pump()
        out, self._readings = self._readings, []
        return out

    def stats(self) -> LinkStats:
        return LinkStats(self.clock.now_ns(), 0, self.rx, {}, 0, self._last_rx)

    def close(self) -> None:
        self.link_up = False


@dataclass
class ScriptedGcs:
    """GroundStationLink playing a script of (t_s, command) pairs; its heartbeat stops at `lost_from_s`."""

    clock: SimClock
    script: list[tuple[float, GcsCommand]] = field(default_factory=list)
    lost_from_s: float = math.inf
    telemetry: list[Telemetry] = field(default_factory=list)
    keep_telemetry: int = 0
    refusals: list[tuple[GcsCommand, Refusal]] = field(default_factory=list)   # what the loop refused, and why
    _i: int = 0
    _rx: int = 0
    _tx: int = 0
    _last_rx: int | None = None

    def __post_init__(self) -> None:
        self.script = sorted(self.script, key=lambda p: p[0])

    def poll(self) -> list[GcsCommand]:
        now = self.clock.now_ns()
        if now * 1e-9 >= self.lost_from_s:
            return []
        self._last_rx = now          # heartbeats arrive every cycle while the link is up
        out: list[GcsCommand] = []
        while self._i < len(self.script) and self.script[self._i][0] * 1e9 <= now:
            cmd = self.script[self._i][1]
            out.append(replace(cmd, t_ns=now))
            self._i += 1
            self._rx += 1
        return out

    def send_telemetry(self, telemetry: Telemetry) -> None:
        self._tx += 1
        if self.keep_telemetry:
            self.telemetry.append(telemetry)
            del self.telemetry[:-self.keep_telemetry]

    def command_result(self, command: GcsCommand, refused: Refusal | None) -> None:
        """Kept in `refusals` (command, why) when the loop refused a scripted command."""
        if refused is not None:
            self.refusals.append((command, refused))

    def stats(self) -> LinkStats:
        return LinkStats(self.clock.now_ns(), self._tx, self._rx, {}, 0, self._last_rx)

    def close(self) -> None:
        self.lost_from_s = -math.inf
