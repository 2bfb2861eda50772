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
The output and fault types, the thermal parameters, the delivery queue and the regular wave's
float fast path are in hil_sim/vessel_io.py.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np

from autopilot.messages import ThrusterFault, ThrusterStatus
from hil_sim.disturbance_file import ReplayDisturbance
from hil_sim.sensors import Truth
from hil_sim.sim_config import SimConfig, build_disturbance, build_sensors
from hil_sim.vessel_io import (
    OUTPUT_NAMES,
    Faults,
    NavOutput,
    OdometryParams,
    Output,
    OutputQueue,
    RegularWaveForces,
    ThermalParams,
    reported_fault,
)
from hil_sim.waves import CalmWater, WaveDisturbance
from planner.errors import ConfigError
from planner.vessel import VesselConfig

# the output and fault types stay importable from here (hil_sim.vessel_io holds them)
__all__ = ["DEFAULT_STEP_HZ", "PLANT_STREAM", "OUTPUT_STREAM", "NOISE_BLOCK", "TWO_PI", "OUTPUT_NAMES", "Faults",
           "ThermalParams", "OdometryParams", "NavOutput", "Output", "VesselSim"]

DEFAULT_STEP_HZ = 200.0
PLANT_STREAM = 0x504C4E54   # "PLNT": process-noise stream tag
OUTPUT_STREAM = 0x4F555450  # "OUTP": odometry noise and message-loss streams
NOISE_BLOCK = 4096          # standard normals drawn at once (3 per step)
TWO_PI = 2.0 * math.pi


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
        self._plant_constants()
        # state
        self.x, self.y, self.psi = (float(v) for v in start)
        self.u, self.v, self.r = (float(v) for v in nu0)
        self.thrust_n = 0.0
        self.azimuth_rad = 0.0
        self.temperature_c = self.thermal.ambient_c
        self.overheated = False
        self._cmd = (0.0, 0.0, False)
        self._build_disturbance(process_noise)
        self._build_outputs()

    def _plant_constants(self) -> None:
        """The plant's and thruster's constants as floats for _step."""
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

    def _build_disturbance(self, process_noise: bool) -> None:
        """The disturbance (with its float fast paths), the current and the process noise stream."""
        self.disturbance = build_disturbance(self.sim_cfg, self.plant_cfg)
        self._replay = isinstance(self.disturbance, ReplayDisturbance)
        self._forces: Callable[[int, float, float, float], tuple[float, float, float]] = self.disturbance.forces  # type: ignore[assignment]
        d = self.disturbance
        if isinstance(d, CalmWater):
            self._forces = self._calm_forces
        elif isinstance(d, WaveDisturbance) and d.comp.n == 1:
            # one regular wave: the same table lookup as WaveDisturbance.forces_one, on floats (no numpy call)
            self._forces = RegularWaveForces(d).forces
        self._cur = tuple(float(c) for c in self.disturbance.current_ne_mps(self.t_ns))
        # process noise
        w = self.plant_cfg.noise
        self._sqrt_wh = tuple(math.sqrt(x * self.h) for x in (w.w_u, w.w_v, w.w_r)) if process_noise else None
        self._noise_rng = np.random.default_rng(np.random.SeedSequence([self.seed, PLANT_STREAM]))
        self._noise: list[float] = []
        self._noise_i = 0

    def _build_outputs(self) -> None:
        """The sensors, the odometry output and the delivery queue, with their random streams."""
        self.sensors = build_sensors(self.sim_cfg, self.seed)
        odo_ss, loss_ss = np.random.SeedSequence([self.seed, OUTPUT_STREAM]).spawn(2)
        self._odo_rng = np.random.default_rng(odo_ss)
        self.outbox = OutputQueue(np.random.default_rng(loss_ss))
        self._odo_period_ns = round(1e9 / self.odometry.rate_hz) if self.odometry.rate_hz > 0 else 0
        self._odo_next_ns = self.t_ns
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

    def _thruster_step(self) -> tuple[float, float]:
        """The thruster over one step (as AzimuthThruster.step, on floats): (thrust, azimuth)."""
        f = self.faults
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
        return thrust, az

    def _thermal_step(self, thrust: float) -> None:
        """Motor temperature (first-order towards ambient + rise at this load) and the thermal cutout."""
        th = self.thermal
        load = abs(thrust) / self._max_t
        temp = self.temperature_c + self._a_temp * (th.ambient_c + th.rise_full_c * load * math.sqrt(load)
                                                    - self.temperature_c)
        self.temperature_c = temp
        if temp >= th.overtemp_c:
            self.overheated = True
        elif temp < th.overtemp_c - th.hysteresis_c:
            self.overheated = False

    def _step(self) -> None:
        """One plant step of h (hot path: locals only, the two RK2 stages written out)."""
        h = self.h
        thrust, az = self._thruster_step()
        fy = thrust * math.sin(az)
        # disturbance, held over the step
        t_ns = self.t_ns
        x, y, psi = self.x, self.y, self.psi
        X, Y, N = self._forces(t_ns, x, y, psi)
        if self._replay:
            X, Y, N = float(X), float(Y), float(N)
            self._cur = tuple(float(c) for c in self.disturbance.current_ne_mps(t_ns))
        gx, gy, gn = thrust * math.cos(az) + X, fy + Y, -self._lt * fy + N
        # RK2 midpoint (as Plant.step), the model of planner.model.VesselModel.forces at nu - nu_current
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
        self._thermal_step(thrust)
        self.t_ns = t = t_ns + self.h_ns
        self.steps += 1
        if t >= self._sens_due or (self._odo_period_ns and t >= self._odo_next_ns):
            self._emit_outputs()

    # ---- outputs --------------------------------------------------------------------------------

    def truth(self) -> Truth:
        """The true state now: pose (heading unwrapped, rad) and body velocity over ground."""
        return Truth(self.x, self.y, self.psi, self.u, self.v, self.r)

    @property
    def lost(self) -> int:
        """Navigation messages lost to the state-loss fault so far."""
        return self.outbox.lost

    @property
    def silenced(self) -> int:
        """Readings lost to the sensor-dropout fault so far."""
        return self.outbox.silenced

    def _emit_outputs(self) -> None:
        t = self.t_ns
        if t >= self._sens_due:   # (hot path: most steps have no sensor sample, so no Truth is built)
            truth = self.truth()
            due: float = math.inf
            for name, s in self.sensors.sensors.items():
                for reading in s.poll(t, truth):
                    self.outbox.push(t, reading, name, self.faults)
                due = min(due, s._next_ns, s._queue[0][0] if s._queue else math.inf)
            self._sens_due = due
        if self._odo_period_ns and self._odo_next_ns <= t:
            nav = self.odometry.sample(t, (self.x, self.y, self.psi, self.u, self.v, self.r), self._odo_rng)
            self.outbox.push(t, nav, "odometry", self.faults)
            while self._odo_next_ns <= t:
                self._odo_next_ns += self._odo_period_ns

    def poll_outputs(self, t_ns: int) -> list[Output]:
        """Advance to t_ns; every navigation message delivered by then, in delivery order."""
        self.advance_to(t_ns)
        return self.outbox.pop_due(t_ns)

    def poll_outputs_timed(self, t_ns: int) -> list[tuple[int, Output]]:
        """poll_outputs with each message's delivery time (when a driver would have received it)."""
        self.advance_to(t_ns)
        return self.outbox.pop_due_timed(t_ns)

    def thruster_fault(self) -> ThrusterFault:
        """The fault the thruster controller reports now (thruster fault > overtemp > stuck azimuth > OK)."""
        return reported_fault(self.faults, self.overheated)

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
