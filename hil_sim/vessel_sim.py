"""One simulated vessel: nonlinear plant + azimuth thruster + disturbances + sensors + faults, at a fixed step.

`VesselSim` is the simulator core shared by the real-time HIL peer (hil_sim/hil.py) and lockstep runs.
It owns no clock: the caller passes integer-nanosecond times (`advance_to(t_ns)`), and the state
advances on the fixed grid t = t0 + k h (default h = 5 ms, 200 Hz), so the same calls give the
same trajectory bit for bit (same seed, same config, same call sequence).

Equations (the Monte Carlo plant of hil_sim/plant.py, paper eqs 1-2), per step h:

* thruster (as `AzimuthThruster`): thrust first-order lag towards the clipped command, azimuth
  slew-limited towards the (range-clipped) command; force on the hull thrust [cos az, sin az]
  at x = -l_t;
* disturbance: `dist.forces(t, x, y, psi)` (waves W1-W4 or a replayed file), held over the step;
* current (not in Plant): a relative velocity nu_r = nu - [u_c, v_c, 0] in the Coriolis and
  damping terms, (u_c, v_c) = R(psi)^T [V_n, V_e] re-evaluated at each RK stage's heading
  (Fossen 2011 sec. 10.3 for an irrotational current, with the lumped C of planner.vessel);
  the kinematics use the velocity over ground nu;
* RK2 midpoint on the deterministic part, Euler-Maruyama N(0, W h) on nu (the repo's
  spectral-density convention), W from the plant vessel's [noise] unless process_noise=False.

Everything runs on Python floats (no numpy per step for one vessel), which is what makes a 3600 s
run at 200 Hz take seconds (bench/bench_sim.py).  `tests/hil_proc/test_vessel_sim.py` checks the
trajectory against `Plant.step` + `AzimuthThruster.step` to 1e-12.

Outputs (`poll_outputs`): a fused navigation state `NavOutput` at `OdometryParams.rate_hz` (the
ODOMETRY a navigation computer would send) and the raw sensor readings of hil_sim.sensors, each
delivered after its own latency plus the fault latency, and dropped by the state-loss fault.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from autopilot.messages import ThrusterFault, ThrusterStatus
from hil_sim.disturbance_file import ReplayDisturbance
from hil_sim.sensors import SENSOR_ORDER, Reading, Truth
from hil_sim.sim_config import SimConfig, build_disturbance, build_sensors
from hil_sim.waves import CalmWater, WaveDisturbance
from planner.errors import ConfigError
from planner.vessel import VesselConfig

DEFAULT_STEP_HZ = 200.0
PLANT_STREAM = 0x504C4E54   # "PLNT": process-noise stream tag
OUTPUT_STREAM = 0x4F555450  # "OUTP": odometry noise and message-loss streams
NOISE_BLOCK = 4096          # standard normals drawn at once (3 per step)
OUTPUT_NAMES = (*SENSOR_ORDER, "odometry")   # what a sensor-dropout fault may silence
TWO_PI = 2.0 * math.pi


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


class VesselSim:
    """One vessel's physics, sensors and faults; see the module doc.  Not thread-safe: one caller."""

    def __init__(
        self,
        vessel_cfg: VesselConfig,
        sim_cfg: SimConfig,
        seed: int | None = None,
        plant_vessel_cfg: VesselConfig | None = None,
        *,
        step_hz: float = DEFAULT_STEP_HZ,
        process_noise: bool = True,
        thermal: ThermalParams | None = None,
        odometry: OdometryParams | None = None,
        start: tuple[float, float, float] = (0.0, 0.0, 0.0),
        nu0: tuple[float, float, float] = (0.0, 0.0, 0.0),
        t0_ns: int = 0,
    ) -> None:
        h_ns = self.check_step_hz(step_hz)
        self.seed = int(sim_cfg.seed if seed is None else seed)
        self.sim_cfg = replace(sim_cfg, seed=self.seed)
        self.vessel_cfg = vessel_cfg
        self.plant_cfg = plant_vessel_cfg if plant_vessel_cfg is not None else vessel_cfg
        self.thermal = thermal or ThermalParams()
        self.odometry = odometry or OdometryParams()
        self.faults = Faults()
        self.h_ns = h_ns
        self.h = h_ns * 1e-9
        self.t_ns = int(t0_ns)
        self.steps = 0
        p = self.plant_cfg.model
        self._m = (p.m_u_kg, p.m_v_kg, p.m_r_kgm2)
        self._dl = (p.x_u, p.y_v, p.y_r, p.n_v, p.n_r)
        self._dq = (p.x_uu, p.y_vv, p.n_rr)
        self._lt = p.thruster_arm_m
        tp = self.plant_cfg.thruster
        self._max_t = tp.max_thrust_n
        self._min_t = -tp.max_thrust_n if tp.reverse_thrust else 0.0
        self._a_thr = 1.0 - math.exp(-self.h / tp.thrust_time_constant_s) if tp.thrust_time_constant_s > 0 else 1.0
        self._az_lim = math.radians(tp.azimuth_limit_deg)
        self._az_limited = tp.azimuth_limit_deg < 180.0
        self._az_step = math.radians(tp.azimuth_rate_deg_s) * self.h
        self._a_temp = 1.0 - math.exp(-self.h / self.thermal.time_constant_s)
        # state
        self.x, self.y, self.psi = (float(v) for v in start)
        self.u, self.v, self.r = (float(v) for v in nu0)
        self.thrust_n = 0.0
        self.azimuth_rad = 0.0
        self.temperature_c = self.thermal.ambient_c
        self.overheated = False
        self._cmd = (0.0, 0.0, False)
        # disturbance and current
        self.disturbance = build_disturbance(self.sim_cfg, self.plant_cfg)
        self._replay = isinstance(self.disturbance, ReplayDisturbance)
        self._forces: Callable[[int, float, float, float], tuple[float, float, float]] = self.disturbance.forces  # type: ignore[assignment]
        d = self.disturbance
        if isinstance(d, CalmWater):
            self._forces = self._calm_forces
        elif isinstance(d, WaveDisturbance) and d.comp.n == 1:
            # one regular wave: the same table lookup as WaveDisturbance.forces_one, on floats (no numpy call)
            self._w1k = tuple(d._kp[0].tolist())
            self._w1tab = d._tab.tolist()
            self._w1grid = (d._dpsi, d._n_psi)
            self._forces = self._regular_forces
        self._cur = tuple(float(c) for c in self.disturbance.current_ne_mps(self.t_ns))
        # process noise
        w = self.plant_cfg.noise
        self._sqrt_wh = tuple(math.sqrt(x * self.h) for x in (w.w_u, w.w_v, w.w_r)) if process_noise else None
        self._noise_rng = np.random.default_rng(np.random.SeedSequence([self.seed, PLANT_STREAM]))
        self._noise: list[float] = []
        self._noise_i = 0
        # sensors and outputs
        self.sensors = build_sensors(self.sim_cfg, self.seed)
        odo_ss, loss_ss = np.random.SeedSequence([self.seed, OUTPUT_STREAM]).spawn(2)
        self._odo_rng = np.random.default_rng(odo_ss)
        self._loss_rng = np.random.default_rng(loss_ss)
        self._odo_period_ns = round(1e9 / self.odometry.rate_hz) if self.odometry.rate_hz > 0 else 0
        self._odo_next_ns = self.t_ns
        self._out: list[tuple[int, int, Output]] = []
        self._out_seq = 0
        self.lost = 0       # navigation messages lost to the state-loss fault
        self.silenced = 0   # readings lost to the sensor-dropout fault
        self._sens_due: float = -1.0   # earliest time a sensor has a sample to take or a reading to deliver
        self._started = False   # the samples due at t0 are taken by the first advance (after faults are set)

    @staticmethod
    def check_step_hz(step_hz: float) -> int:
        """The step in ns for a rate in [100, 10000] Hz that divides one second in whole nanoseconds."""
        if not (100.0 <= step_hz <= 10_000.0):
            raise ConfigError(f"the plant step rate must be in [100, 10000] Hz, got {step_hz!r}")
        h_ns = round(1e9 / step_hz)
        if abs(h_ns * step_hz - 1e9) > 1e-3:
            raise ConfigError(f"the plant step rate must divide one second in whole nanoseconds, got {step_hz!r}")
        return h_ns

    # ---- inputs ---------------------------------------------------------------------------------

    def command(self, thrust_n: float, azimuth_rad: float, enable: bool, t_ns: int) -> None:
        """Advance to t_ns, then hold this thruster command from the next step on."""
        self.advance_to(t_ns)
        if not (math.isfinite(thrust_n) and math.isfinite(azimuth_rad)):
            thrust_n, azimuth_rad, enable = 0.0, self.azimuth_rad, False
        self._cmd = (float(thrust_n), float(azimuth_rad), bool(enable))

    def set_faults(self, faults: Faults | None = None, **changes: Any) -> Faults:
        """Replace the fault set (or change some fields of it); returns the faults now in force."""
        base = faults if faults is not None else self.faults
        self.faults = replace(base, **changes) if changes else replace(base)
        return self.faults

    # ---- time -----------------------------------------------------------------------------------

    def advance_to(self, t_ns: int) -> None:
        """Step the plant on its grid up to the last grid time <= t_ns (times must not go backwards)."""
        t_ns = int(t_ns)
        if t_ns < self.t_ns:
            raise ValueError(f"time went backwards: {t_ns} < {self.t_ns} ns")
        if not self._started:
            self._started = True
            self._emit_outputs()
        h_ns = self.h_ns
        while self.t_ns + h_ns <= t_ns:
            self._step()

    @staticmethod
    def _calm_forces(t_ns: int, x: float, y: float, psi: float) -> tuple[float, float, float]:
        return 0.0, 0.0, 0.0

    def _regular_forces(self, t_ns: int, x: float, y: float, psi: float) -> tuple[float, float, float]:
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

    def _step(self) -> None:
        """One plant step of h (hot path: locals only, the two RK2 stages written out)."""
        h = self.h
        f = self.faults
        # thruster (as AzimuthThruster.step, on floats)
        tc, ac, en = self._cmd
        if not en or f.thruster_failed or self.overheated:
            cmd = 0.0
        else:
            cmd = self._min_t if tc < self._min_t else (self._max_t if tc > self._max_t else tc)
        thrust = self.thrust_n + self._a_thr * (cmd - self.thrust_n)
        self.thrust_n = thrust
        az = self.azimuth_rad
        if not f.azimuth_stuck:
            st = self._az_step
            if self._az_limited:
                lim = self._az_lim
                err = (-lim if ac < -lim else (lim if ac > lim else ac)) - az
                az += -st if err < -st else (st if err > st else err)
            else:
                err = (ac - az + math.pi) % TWO_PI - math.pi
                az = (az + (-st if err < -st else (st if err > st else err)) + math.pi) % TWO_PI - math.pi
            self.azimuth_rad = az
        fy = thrust * math.sin(az)
        # disturbance, held over the step
        t_ns = self.t_ns
        x, y, psi = self.x, self.y, self.psi
        X, Y, N = self._forces(t_ns, x, y, psi)
        if self._replay:
            X, Y, N = float(X), float(Y), float(N)
            self._cur = tuple(float(c) for c in self.disturbance.current_ne_mps(t_ns))
        gx, gy, gn = thrust * math.cos(az) + X, fy + Y, -self._lt * fy + N
        # RK2 midpoint (as Plant.step), the model of planner.vessel.VesselModel.forces at nu - nu_current
        m11, m22, m33 = self._m
        xu, yv, yr, nv, nr = self._dl
        xuu, yvv, nrr = self._dq
        vn, ve = self._cur
        u, v, r = self.u, self.v, self.r
        if vn or ve:
            c, s = math.cos(psi), math.sin(psi)
            ur, vr = u - (vn * c + ve * s), v - (-vn * s + ve * c)
        else:
            ur, vr = u, v
        du = (gx - (-m22 * vr * r + xu * ur + xuu * abs(ur) * ur)) / m11
        dv = (gy - (m11 * ur * r + yv * vr + yr * r + yvv * abs(vr) * vr)) / m22
        dr = (gn - ((m22 - m11) * ur * vr + nv * vr + nr * r + nrr * abs(r) * r)) / m33
        hh = 0.5 * h
        um, vm, rm = u + hh * du, v + hh * dv, r + hh * dr
        psim = psi + hh * r
        c, s = math.cos(psim), math.sin(psim)
        if vn or ve:
            ur, vr = um - (vn * c + ve * s), vm - (-vn * s + ve * c)
        else:
            ur, vr = um, vm
        du = (gx - (-m22 * vr * rm + xu * ur + xuu * abs(ur) * ur)) / m11
        dv = (gy - (m11 * ur * rm + yv * vr + yr * rm + yvv * abs(vr) * vr)) / m22
        dr = (gn - ((m22 - m11) * ur * vr + nv * vr + nr * rm + nrr * abs(rm) * rm)) / m33
        self.x = x + h * (c * um - s * vm)
        self.y = y + h * (s * um + c * vm)
        self.psi = psi + h * rm
        u += h * du
        v += h * dv
        r += h * dr
        sq = self._sqrt_wh
        if sq is not None:
            i = self._noise_i
            z = self._noise
            if i + 3 > len(z):
                z = self._noise = self._noise_rng.standard_normal(NOISE_BLOCK * 3).tolist()
                i = 0
            u += sq[0] * z[i]
            v += sq[1] * z[i + 1]
            r += sq[2] * z[i + 2]
            self._noise_i = i + 3
        self.u, self.v, self.r = u, v, r
        # motor temperature and thermal cutout
        th = self.thermal
        load = abs(thrust) / self._max_t
        temp = self.temperature_c + self._a_temp * (th.ambient_c + th.rise_full_c * load * math.sqrt(load)
                                                    - self.temperature_c)
        self.temperature_c = temp
        if temp >= th.overtemp_c:
            self.overheated = True
        elif temp < th.overtemp_c - th.hysteresis_c:
            self.overheated = False
        self.t_ns = t = t_ns + self.h_ns
        self.steps += 1
        if t >= self._sens_due or (self._odo_period_ns and t >= self._odo_next_ns):
            self._emit_outputs()

    # ---- outputs --------------------------------------------------------------------------------

    def truth(self) -> Truth:
        """The true state now: pose (heading unwrapped, rad) and body velocity over ground."""
        return Truth(self.x, self.y, self.psi, self.u, self.v, self.r)

    def _enqueue(self, t_ns: int, item: Output, name: str) -> None:
        f = self.faults
        lost = self._loss_rng.random() * 100.0 < f.state_loss_pct  # drawn for every message: loss never shifts noise
        if name in f.sensor_dropout:
            self.silenced += 1
            return
        if lost:
            self.lost += 1
            return
        deliver = self.t_ns + round(f.latency_ms * 1e6)   # sensor latency already elapsed in poll()
        heapq.heappush(self._out, (deliver, self._out_seq, item))
        self._out_seq += 1

    def _emit_outputs(self) -> None:
        t = self.t_ns
        if t >= self._sens_due:   # (hot path: most steps have no sensor sample, so no Truth is built)
            truth = self.truth()
            due: float = math.inf
            for name, s in self.sensors.sensors.items():
                for reading in s.poll(t, truth):
                    self._enqueue(reading.t_ns, reading, name)
                due = min(due, s._next_ns, s._queue[0][0] if s._queue else math.inf)
            self._sens_due = due
        if self._odo_period_ns and self._odo_next_ns <= t:
            o = self.odometry
            if o.pos_sd_m or o.heading_sd_rad or o.vel_sd_mps or o.yaw_rate_sd_rad_s:
                n = self._odo_rng.standard_normal(6).tolist()
                nav = NavOutput(t, self.x + o.pos_sd_m * n[0], self.y + o.pos_sd_m * n[1],
                                self.psi + o.heading_sd_rad * n[2], self.u + o.vel_sd_mps * n[3],
                                self.v + o.vel_sd_mps * n[4], self.r + o.yaw_rate_sd_rad_s * n[5])
            else:
                nav = NavOutput(t, self.x, self.y, self.psi, self.u, self.v, self.r)
            self._enqueue(t, nav, "odometry")
            while self._odo_next_ns <= t:
                self._odo_next_ns += self._odo_period_ns

    def poll_outputs(self, t_ns: int) -> list[Output]:
        """Advance to t_ns; every navigation message delivered by then, in delivery order."""
        self.advance_to(t_ns)
        out: list[Output] = []
        q = self._out
        while q and q[0][0] <= t_ns:
            out.append(heapq.heappop(q)[2])
        return out

    def thruster_fault(self) -> ThrusterFault:
        """The fault the thruster controller reports now (thruster fault > overtemp > stuck azimuth > OK)."""
        f = self.faults
        if f.thruster_failed:
            return f.thruster_fault_code
        if self.overheated:
            return ThrusterFault.OVERTEMP
        if f.azimuth_stuck and f.azimuth_stuck_reported:
            return ThrusterFault.AZIMUTH_FAULT
        return ThrusterFault.OK

    def thruster_status(self) -> ThrusterStatus:
        """What the thruster controller reports now: actual thrust, rpm, azimuth, temperature, fault, enabled."""
        t = self.thrust_n
        rpm = math.copysign(self.thermal.rpm_per_sqrt_n * math.sqrt(abs(t)), t)
        return ThrusterStatus(t_ns=self.t_ns, thrust_n=t, rpm=rpm, azimuth_rad=self.azimuth_rad,
                              temperature_c=self.temperature_c, fault=self.thruster_fault(), enabled=self._cmd[2])

    def state_vector(self) -> tuple[float, ...]:
        """(t_s, x, y, psi, u, v, r, thrust, azimuth, temperature): for hashes and logs."""
        return (self.t_ns * 1e-9, self.x, self.y, self.psi, self.u, self.v, self.r, self.thrust_n,
                self.azimuth_rad, self.temperature_c)
