"""The simulated vessel's boundary: regular-wave forces on floats, faults, ODOMETRY, thruster fault, delivery queue.

Used by `hil_sim.vessel_sim.VesselSim` (the plant). Here: `RegularWaveForces`, the one-regular-wave
case of `WaveDisturbance.forces` on Python floats (the plant's fast path); the fault set a test
switches (`Faults`); the motor's thermal model parameters (`ThermalParams`) and the fault the
thruster controller reports (`reported_fault`); the fused navigation state (`OdometryParams`,
`NavOutput`); and `OutputQueue`, which delivers each outgoing navigation message (ODOMETRY or a
raw reading of hil_sim.sensors) after the fault latency, in delivery order, and where the
state-loss and sensor-dropout faults drop messages.  No clock: callers pass integer-nanosecond times.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass, field

import numpy as np

from autopilot.messages import ThrusterFault
from hil_sim.sensors import SENSOR_ORDER, Reading
from hil_sim.waves import TWO_PI, WaveDisturbance
from planner.errors import ConfigError

OUTPUT_NAMES = (*SENSOR_ORDER, "odometry")   # what a sensor-dropout fault may silence


@dataclass
class Faults:
    """Faults a test can switch on (and off) at any time; they act from the next plant step.

    thruster_failed: no thrust at all; status reports `thruster_fault_code`.
    azimuth_stuck: the azimuth does not move; status reports AZIMUTH_FAULT if `azimuth_stuck_reported`.
    sensor_dropout: names in OUTPUT_NAMES whose readings are all lost ('odometry': the fused state).
    state_loss_pct: every outgoing navigation message (odometry and raw readings) is lost with this
        probability (%), drawn from its own seeded stream.
    latency_ms: extra delay of every outgoing navigation message (on top of each sensor's latency).
    """

    thruster_failed: bool = False
    thruster_fault_code: ThrusterFault = ThrusterFault.OVERCURRENT
    azimuth_stuck: bool = False
    azimuth_stuck_reported: bool = True
    sensor_dropout: frozenset[str] = field(default_factory=frozenset)
    state_loss_pct: float = 0.0
    latency_ms: float = 0.0

    def __post_init__(self) -> None:
        self.sensor_dropout = frozenset(self.sensor_dropout)
        bad = self.sensor_dropout - set(OUTPUT_NAMES)
        if bad:
            raise ConfigError(f"sensor_dropout names {sorted(bad)}; expected some of {', '.join(OUTPUT_NAMES)}")
        if not (0.0 <= self.state_loss_pct <= 100.0):
            raise ConfigError(f"state_loss_pct must be in [0, 100], got {self.state_loss_pct!r}")
        if not (0.0 <= self.latency_ms <= 60_000.0):
            raise ConfigError(f"latency_ms must be in [0, 60000], got {self.latency_ms!r}")
        if self.thruster_fault_code == ThrusterFault.OK:
            raise ConfigError("thruster_fault_code must be a fault, not OK")


@dataclass(frozen=True)
class ThermalParams:
    """Motor temperature: dT/dt = (ambient + rise (|thrust| / max)^1.5 - T) / tau (propeller power ~ thrust^1.5).

    At or above `overtemp_c` the controller cuts the thrust (fault OVERTEMP) until the motor cools below
    overtemp_c - hysteresis_c.  rpm = rpm_per_sqrt_n sqrt(|thrust|), signed like the thrust.
    """

    ambient_c: float = 20.0
    rise_full_c: float = 40.0
    time_constant_s: float = 60.0
    overtemp_c: float = 85.0
    hysteresis_c: float = 10.0
    rpm_per_sqrt_n: float = 600.0

    def __post_init__(self) -> None:
        if not (self.time_constant_s > 0.0 and self.hysteresis_c >= 0.0 and self.rise_full_c >= 0.0):
            raise ConfigError("thermal model: time constant > 0, rise and hysteresis >= 0")


@dataclass(frozen=True)
class OdometryParams:
    """The fused navigation state a navigation computer would send: rate and white noise per axis (0: truth)."""

    rate_hz: float = 50.0            # 0: no odometry
    pos_sd_m: float = 0.0
    heading_sd_rad: float = 0.0
    vel_sd_mps: float = 0.0
    yaw_rate_sd_rad_s: float = 0.0

    def covariance(self) -> tuple[tuple[float, ...], ...] | None:
        """Diagonal 6x6 over [x, y, psi, u, v, r], or None (unknown) when every sd is 0."""
        sd = (self.pos_sd_m, self.pos_sd_m, self.heading_sd_rad, self.vel_sd_mps, self.vel_sd_mps,
              self.yaw_rate_sd_rad_s)
        if not any(sd):
            return None
        return tuple(tuple(s * s if i == j else 0.0 for j in range(6)) for i, s in enumerate(sd))

    def sample(self, t_ns: int, truth: tuple[float, float, float, float, float, float],
               rng: np.random.Generator) -> NavOutput:
        """An ODOMETRY sample of the true (x, y, psi, u, v, r): plus white noise (6 normals of rng) unless all sd are 0."""
        x, y, psi, u, v, r = truth
        if self.pos_sd_m or self.heading_sd_rad or self.vel_sd_mps or self.yaw_rate_sd_rad_s:
            n = rng.standard_normal(6).tolist()
            return NavOutput(t_ns, x + self.pos_sd_m * n[0], y + self.pos_sd_m * n[1],
                             psi + self.heading_sd_rad * n[2], u + self.vel_sd_mps * n[3],
                             v + self.vel_sd_mps * n[4], r + self.yaw_rate_sd_rad_s * n[5])
        return NavOutput(t_ns, x, y, psi, u, v, r)


@dataclass(frozen=True)
class NavOutput:
    """One fused navigation state sample (ODOMETRY): pose (heading unwrapped), body velocity, sample time."""

    t_ns: int
    x_m: float
    y_m: float
    psi_rad: float
    u_mps: float
    v_mps: float
    r_rad_s: float


Output = NavOutput | Reading



class RegularWaveForces:
    """`forces(t_ns, x, y, psi)` of a one-component WaveDisturbance: the same table lookup as its forces_one, on floats."""

    def __init__(self, d: WaveDisturbance) -> None:
        self._w1k = tuple(d._kp[0].tolist())
        self._w1tab = d._tab.tolist()
        self._w1grid = (d._dpsi, d._n_psi)

    def forces(self, t_ns: int, x: float, y: float, psi: float) -> tuple[float, float, float]:
        """(X, Y, N) on the hull at time t_ns and pose (x, y, psi) (N, N, N m), interpolated in heading."""
        om, ph, kn, ke = self._w1k
        th = om * (t_ns * 1e-9) + ph - kn * x - ke * y
        sn, cs = math.sin(th), math.cos(th)
        dpsi, n_psi = self._w1grid
        f = (psi % TWO_PI) / dpsi
        j = min(int(f), n_psi - 1)
        w = f - j
        (a0, b0, c0), (a1, b1, c1) = self._w1tab[j], self._w1tab[j + 1]
        x0 = a0[0] * sn + a0[1] * cs + a0[2]
        y0 = b0[0] * sn + b0[1] * cs + b0[2]
        n0 = c0[0] * sn + c0[1] * cs + c0[2]
        x1 = a1[0] * sn + a1[1] * cs + a1[2]
        y1 = b1[0] * sn + b1[1] * cs + b1[2]
        n1 = c1[0] * sn + c1[1] * cs + c1[2]
        return x0 + w * (x1 - x0), y0 + w * (y1 - y0), n0 + w * (n1 - n0)


def reported_fault(f: Faults, overheated: bool) -> ThrusterFault:
    """The fault the thruster controller reports (thruster fault > overtemp > stuck azimuth > OK)."""
    if f.thruster_failed:
        return f.thruster_fault_code
    if overheated:
        return ThrusterFault.OVERTEMP
    if f.azimuth_stuck and f.azimuth_stuck_reported:
        return ThrusterFault.AZIMUTH_FAULT
    return ThrusterFault.OK


class OutputQueue:
    """Outgoing navigation messages in delivery order; the state-loss, sensor-dropout and latency faults act here."""

    def __init__(self, loss_rng: np.random.Generator) -> None:
        self._heap: list[tuple[int, int, Output]] = []
        self._seq = 0
        self._loss_rng = loss_rng
        self.lost = 0       # navigation messages lost to the state-loss fault
        self.silenced = 0   # readings lost to the sensor-dropout fault

    def push(self, now_ns: int, item: Output, name: str, f: Faults) -> None:
        """Queue `item` (from output `name`) for delivery at now_ns + the fault latency, unless a fault drops it."""
        lost = self._loss_rng.random() * 100.0 < f.state_loss_pct  # drawn for every message: loss never shifts noise
        if name in f.sensor_dropout:
            self.silenced += 1
            return
        if lost:
            self.lost += 1
            return
        deliver = now_ns + round(f.latency_ms * 1e6)   # sensor latency already elapsed in poll()
        heapq.heappush(self._heap, (deliver, self._seq, item))
        self._seq += 1

    def pop_due(self, t_ns: int) -> list[Output]:
        """Every message delivered by t_ns, in delivery order (removed from the queue)."""
        return [item for _t, item in self.pop_due_timed(t_ns)]

    def pop_due_timed(self, t_ns: int) -> list[tuple[int, Output]]:
        """(delivery time, message) of every message delivered by t_ns, in delivery order (removed from the queue)."""
        out: list[tuple[int, Output]] = []
        q = self._heap
        while q and q[0][0] <= t_ns:
            deliver, _seq, item = heapq.heappop(q)
            out.append((deliver, item))
        return out
