"""Sensor models for the simulator: GNSS position, heading, gyro yaw rate, body velocity (DVL). No I/O.

Every sensor samples on its own exact grid t = offset + k * period (integer ns; the caller's
times, never a clock), adds seeded noise from its own numpy Generator, may drop samples (a
probability per sample and/or scheduled outage windows) and delivers each reading `latency`
after its sample time.  A reading's `t_ns` is its sample time (time of validity); its value is
computed from the truth of the first `poll` at or after that time, so poll at least as often as
the fastest sensor, ideally on a plant step that divides every period (then the truth is exact).

Random streams: each sensor owns two child streams of its seed (noise, dropout), and each
sample draws from both whether or not it is dropped, so changing the dropout settings never
changes the noise of the samples that remain, and adding a sensor never changes another's.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from planner.errors import ConfigError
from planner.geometry import wrap_pi


@dataclass(frozen=True)
class Truth:
    """The plant's true state at one instant: pose in the global frame, velocity in the body frame."""

    x_m: float
    y_m: float
    psi_rad: float
    u_mps: float = 0.0
    v_mps: float = 0.0
    r_rad_s: float = 0.0


@dataclass(frozen=True)
class GnssFix:
    t_ns: int
    x_m: float
    y_m: float


@dataclass(frozen=True)
class HeadingReading:
    t_ns: int
    heading_rad: float  # wrapped to [-pi, pi), clockwise from north


@dataclass(frozen=True)
class GyroReading:
    t_ns: int
    yaw_rate_rad_s: float


@dataclass(frozen=True)
class DvlReading:
    t_ns: int
    u_mps: float
    v_mps: float


Reading = GnssFix | HeadingReading | GyroReading | DvlReading


@dataclass(frozen=True)
class Timing:
    """Rate, phase, latency and dropouts shared by every sensor."""

    rate_hz: float
    latency_s: float = 0.0
    offset_s: float = 0.0                               # first sample time
    dropout_prob: float = 0.0                           # independent per sample
    outages_s: tuple[tuple[float, float], ...] = ()     # [start, end) windows with no samples

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate_hz) and 0.0 < self.rate_hz <= 1e6):
            raise ConfigError(f"a sensor rate must be in (0, 1e6] Hz, got {self.rate_hz!r}")
        if not (0.0 <= self.latency_s <= 60.0) or not (0.0 <= self.offset_s <= 3600.0):
            raise ConfigError("a sensor latency must be in [0, 60] s and its offset in [0, 3600] s")
        if not (0.0 <= self.dropout_prob <= 1.0):
            raise ConfigError(f"a dropout probability must be in [0, 1], got {self.dropout_prob!r}")
        for w in self.outages_s:
            if len(w) != 2 or not (0.0 <= w[0] < w[1]):
                raise ConfigError(f"an outage window must be [start_s, end_s], 0 <= start < end, got {w!r}")

    @property
    def period_ns(self) -> int:
        return round(1e9 / self.rate_hz)


@dataclass(frozen=True)
class GnssParams:
    timing: Timing
    noise_sd_m: float = 0.02                 # white, per axis (north, east)
    bias_walk_m_sqrt_s: float = 0.0          # random-walk bias: increment sd = this * sqrt(dt)


@dataclass(frozen=True)
class HeadingParams:
    timing: Timing
    kind: str = "compass"                    # "compass" | "dual_antenna"
    noise_sd_deg: float = 1.0
    bias_deg: float = 0.0                    # constant (declination / mounting error)
    deviation_deg: float = 0.0               # compass only: one-cycle deviation A sin(psi)

    def __post_init__(self) -> None:
        if self.kind not in ("compass", "dual_antenna"):
            raise ConfigError(f"heading sensor kind must be 'compass' or 'dual_antenna', got {self.kind!r}")
        if self.kind == "dual_antenna" and self.deviation_deg != 0.0:
            raise ConfigError("a dual-antenna heading has no magnetic deviation: set deviation_deg = 0")


@dataclass(frozen=True)
class GyroParams:
    timing: Timing
    noise_sd_deg_s: float = 0.1              # white, per sample
    bias_deg_s: float = 0.0                  # initial bias
    bias_walk_deg_s_sqrt_s: float = 0.0      # rate random walk: increment sd = this * sqrt(dt)


@dataclass(frozen=True)
class DvlParams:
    timing: Timing
    noise_sd_mps: float = 0.005              # white, per axis (u, v), over ground


class Sensor:
    """One periodic sensor; subclasses implement `_measure(truth, noise_rng, t_ns)`."""

    def __init__(self, timing: Timing, seed: int | np.random.SeedSequence) -> None:
        ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
        noise_ss, drop_ss = ss.spawn(2)
        self.timing = timing
        self.period_ns = timing.period_ns
        self.latency_ns = round(timing.latency_s * 1e9)
        self._outages = tuple((round(a * 1e9), round(b * 1e9)) for a, b in timing.outages_s)
        self._noise = np.random.default_rng(noise_ss)
        self._drop = np.random.default_rng(drop_ss)
        self._next_ns = round(timing.offset_s * 1e9)
        self._queue: deque[tuple[int, Any]] = deque()
        self.taken = 0      # samples due so far
        self.dropped = 0    # of which dropped (probability or outage)

    def _in_outage(self, t_ns: int) -> bool:
        return any(a <= t_ns < b for a, b in self._outages)

    def poll(self, t_ns: int, truth: Truth) -> list[Any]:
        """Take every sample due at or before t_ns (from `truth`); return the readings delivered by t_ns."""
        while self._next_ns <= t_ns:
            ts = self._next_ns
            reading = self._measure(truth, ts)
            lost = self._drop.random() < self.timing.dropout_prob or self._in_outage(ts)
            self.taken += 1
            if lost:
                self.dropped += 1
            else:
                self._queue.append((ts + self.latency_ns, reading))
            self._next_ns = ts + self.period_ns
        out = []
        while self._queue and self._queue[0][0] <= t_ns:
            out.append(self._queue.popleft()[1])
        return out

    def _measure(self, truth: Truth, t_ns: int) -> Any:  # pragma: no cover - abstract
        raise NotImplementedError


class Gnss(Sensor):
    """x = X + b_x + n_x, y = Y + b_y + n_y; n ~ N(0, sd^2), b a random walk (m)."""

    def __init__(self, p: GnssParams, seed: int | np.random.SeedSequence) -> None:
        super().__init__(p.timing, seed)
        self.p = p
        self.bias_m = np.zeros(2)
        self._walk = p.bias_walk_m_sqrt_s * math.sqrt(self.period_ns * 1e-9)

    def _measure(self, truth: Truth, t_ns: int) -> GnssFix:
        n = self._noise.standard_normal(4)
        x = truth.x_m + self.bias_m[0] + self.p.noise_sd_m * n[0]
        y = truth.y_m + self.bias_m[1] + self.p.noise_sd_m * n[1]
        self.bias_m += self._walk * n[2:]
        return GnssFix(t_ns, float(x), float(y))


class Heading(Sensor):
    """psi_m = wrap(psi + bias + A sin(psi) + n), n ~ N(0, sd^2); A only for a compass (rad)."""

    def __init__(self, p: HeadingParams, seed: int | np.random.SeedSequence) -> None:
        super().__init__(p.timing, seed)
        self.p = p
        self._sd = math.radians(p.noise_sd_deg)
        self._bias = math.radians(p.bias_deg)
        self._dev = math.radians(p.deviation_deg) if p.kind == "compass" else 0.0

    def _measure(self, truth: Truth, t_ns: int) -> HeadingReading:
        psi = (truth.psi_rad + self._bias + self._dev * math.sin(truth.psi_rad)
               + self._sd * self._noise.standard_normal())
        return HeadingReading(t_ns, wrap_pi(psi))


class Gyro(Sensor):
    """r_m = r + b + n, n ~ N(0, sd^2), b a random walk from its initial value (rad/s)."""

    def __init__(self, p: GyroParams, seed: int | np.random.SeedSequence) -> None:
        super().__init__(p.timing, seed)
        self.p = p
        self._sd = math.radians(p.noise_sd_deg_s)
        self.bias_rad_s = math.radians(p.bias_deg_s)
        self._walk = math.radians(p.bias_walk_deg_s_sqrt_s) * math.sqrt(self.period_ns * 1e-9)

    def _measure(self, truth: Truth, t_ns: int) -> GyroReading:
        n = self._noise.standard_normal(2)
        r = truth.r_rad_s + self.bias_rad_s + self._sd * n[0]
        self.bias_rad_s += self._walk * float(n[1])
        return GyroReading(t_ns, float(r))


class Dvl(Sensor):
    """u_m = u + n_u, v_m = v + n_v (body-frame velocity over ground, m/s)."""

    def __init__(self, p: DvlParams, seed: int | np.random.SeedSequence) -> None:
        super().__init__(p.timing, seed)
        self.p = p

    def _measure(self, truth: Truth, t_ns: int) -> DvlReading:
        n = self._noise.standard_normal(2)
        return DvlReading(t_ns, float(truth.u_mps + self.p.noise_sd_mps * n[0]),
                          float(truth.v_mps + self.p.noise_sd_mps * n[1]))


SENSOR_ORDER = ("gnss", "heading", "gyro", "dvl")  # child-stream index of each sensor in a suite
SENSOR_STREAM = 0x53454E53  # "SENS": entropy tag of a suite's root stream (waves use their own tag)


class SensorSuite:
    """The vessel's sensors built from one seed: sensor SENSOR_ORDER[i] gets child stream i of
    SeedSequence([seed, SENSOR_STREAM]), whether or not the others exist; None: absent."""

    def __init__(self, seed: int, gnss: GnssParams | None = None, heading: HeadingParams | None = None,
                 gyro: GyroParams | None = None, dvl: DvlParams | None = None) -> None:
        root = np.random.SeedSequence([int(seed), SENSOR_STREAM])
        streams = dict(zip(SENSOR_ORDER, root.spawn(len(SENSOR_ORDER))))
        self.sensors: dict[str, Sensor] = {}
        if gnss is not None:
            self.sensors["gnss"] = Gnss(gnss, streams["gnss"])
        if heading is not None:
            self.sensors["heading"] = Heading(heading, streams["heading"])
        if gyro is not None:
            self.sensors["gyro"] = Gyro(gyro, streams["gyro"])
        if dvl is not None:
            self.sensors["dvl"] = Dvl(dvl, streams["dvl"])

    def poll(self, t_ns: int, truth: Truth) -> list[Reading]:
        """All readings delivered by t_ns, sensor by sensor in SENSOR_ORDER, each in time order."""
        out: list[Reading] = []
        for s in self.sensors.values():
            out.extend(s.poll(t_ns, truth))
        return out
