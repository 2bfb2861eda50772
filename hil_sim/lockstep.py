"""Lockstep software-in-the-loop missions: the unchanged onboard Autopilot on a SimClock, flying a VesselSim.

`run_mission(scenario, sim_cfg, seed)` builds the simulator (plant, thruster, waves, sensors),
the in-process ports (hil_sim.lockstep_ports), an InlineReplanner (planning results delivered
after a simulated latency, so runs are deterministic), and the Autopilot, then scripts the
ground station (arm, goal, AUTO) and runs the autopilot's own scheduler in 0.1 s slices,
checking the truth for collision and the goal between slices.  Same scenario, config and seed
give the same MissionResult, including `digest` (a SHA-256 over the per-cycle truth and the
commands sent).  With `record_path` the mission is logged by an inline Recorder (no writer thread), so
the MCAP file repeats byte for byte too.  The command line is hil_sim.lockstep_cli (`riskpilot sim lockstep`).

The loop's planner and executor predict with `sil_vessel(scenario.vessel)`: the scenario's vessel with the
estimation error of the SIL's EKF on its default sensors (SIL_ESTIMATION, the [noise] est_* fields; the
prediction then contains the estimation error the LQR feeds back, planner.trims.feedback_noise).
`MissionResult.est_err` holds the measured truth - estimate per cycle and `estimation_error()` its
statistics in the same fields, which tests/loop/test_loop_sil.py holds SIL_ESTIMATION to.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from autopilot.blas_threads import limit_blas_threads
from autopilot.clock import SimClock
from autopilot.estimator import EstimatorConfig, StateEstimator
from autopilot.executor import Tracking
from autopilot.failsafe import FailsafeConfig
from autopilot.loop import Autopilot, AutopilotConfig
from autopilot.loop_config import LoopConfig
from autopilot.messages import ArmCommand, GcsCommand, GoalCommand, SetModeCommand, VehicleMode
from autopilot.recorder import Recorder
from autopilot.records import ControlCycle
from autopilot.replan import InlineReplanner
from autopilot.replan_manager import position_goal
from autopilot.scenario import Scenario, load_scenario
from autopilot.world_meta import WORLD_METADATA, world_metadata
from hil_sim.lockstep_ports import LockstepState, LockstepThruster, ScriptedGcs
from hil_sim.sim_config import SimConfig, parse_sim
from hil_sim.vessel_io import OdometryParams
from hil_sim.vessel_sim import VesselSim
from planner.errors import RiskpilotError
from planner.geometry import wrap_pi
from planner.search import Planner
from planner.trims import TrimLibrary
from planner.vessel import VesselConfig
from planner.world import World

SLICE_NS = 100_000_000
ARM_S, GOAL_S = 2.5, 3.0      # the scripted operator arms, sends the goal and AUTO once the EKF has settled
PAPER_WAVES = {"kind": "regular", "height_m": 0.02, "freq_hz": 2.4, "wavelength_m": 0.27, "direction_from_deg": 270.0}
# Estimation error (truth - estimate, reference frame) of the onboard EKF with the simulator's default sensors
# (GNSS 5 Hz, 2 cm, 0.1 s latency; compass 10 Hz, 1 deg; gyro 50 Hz, 0.1 deg/s), measured over the AUTO cycles
# of 40 two-islands missions in the paper's waves (MissionResult.estimation_error; calm water gives the same
# within 5 %).  The surge-speed error is as large as the closed loop's own speed spread: GNSS positions alone
# pin the speed down only slowly.
# Each reading is fused at the time it arrived (autopilot.loop._estimate); when the 50-Hz gyro's two or three
# readings per 20-Hz cycle were all fused at the cycle's time, the gate refused 22 % of them and the yaw-rate and
# heading errors were 0.69 deg/s and 0.23 deg.
SIL_ESTIMATION = {
    "est_surge_sd_mps": 0.017, "est_sway_sd_mps": 0.013, "est_yaw_rate_sd_deg_s": 0.27,
    "est_along_sd_m": 0.0133, "est_cross_sd_m": 0.0113, "est_heading_sd_deg": 0.10,
    "est_surge_along_corr": 0.66, "est_sway_cross_corr": 0.48,
}
EST_FIELDS = tuple(SIL_ESTIMATION)


def sil_vessel(vessel: VesselConfig) -> VesselConfig:
    """The vessel config the SIL's planner and executor predict with: `vessel` with SIL_ESTIMATION as its
    estimation error, unless it states one of its own (any est_* field non-zero)."""
    if any(getattr(vessel.noise, k) != 0.0 for k in EST_FIELDS):
        return vessel
    return replace(vessel, noise=replace(vessel.noise, **SIL_ESTIMATION))


def waves_config(waves: str = "paper", seed: int = 1) -> SimConfig:
    """The [sim] config for `--waves`: 'paper' (2.4 Hz, 2 cm, 0.27 m, beam sea from the west), 'none',
    or a disturbance file to replay."""
    if waves == "paper":
        table: dict[str, Any] = {"seed": seed, "waves": dict(PAPER_WAVES)}
    elif waves == "none":
        table = {"seed": seed}
    else:
        path = Path(waves)
        if not path.is_file():
            raise RiskpilotError(f"--waves: {waves!r} is neither 'paper', 'none' nor an existing disturbance file")
        table = {"seed": seed, "waves": {"kind": "replay", "file": str(path.resolve()), "replay_end": "repeat"}}
    return parse_sim(table, "<lockstep>")


def estimation_error_stats(est_err: np.ndarray) -> dict[str, float]:
    """Statistics of per-cycle estimation errors (n, 6), truth - estimate in [u, v, r, x_e, y_e, psi_e], as the
    [noise] est_* fields (sds about the mean, the two correlations), plus the mean along-track error
    (`along_mean_m`: a bias, which the est_* fields do not describe).  Empty with fewer than two cycles."""
    e = np.asarray(est_err, dtype=float)
    if e.ndim != 2 or e.shape[0] < 2:
        return {}
    sd = e.std(axis=0)
    corr = np.corrcoef(e.T)
    return {"est_surge_sd_mps": float(sd[0]), "est_sway_sd_mps": float(sd[1]),
            "est_yaw_rate_sd_deg_s": math.degrees(float(sd[2])), "est_along_sd_m": float(sd[3]),
            "est_cross_sd_m": float(sd[4]), "est_heading_sd_deg": math.degrees(float(sd[5])),
            "est_surge_along_corr": float(corr[0, 3]), "est_sway_cross_corr": float(corr[1, 4]),
            "along_mean_m": float(e[:, 3].mean())}


@dataclass
class MissionResult:
    reached_goal: bool
    collided: bool
    min_clearance_m: float
    time_s: float                       # sim time when the goal was reached (or the run ended)
    cycles: int
    plans_adopted: int
    plans_refused: int
    plan_codes: list[str]
    failsafes: list[str]                # every cause raised during the run
    modes: list[str]                    # mode history, "OLD->NEW: reason"
    digest: str
    wall_s: float
    sim_s: float
    # per AUTO cycle with a predicted band: true error and predicted mean / sd (along, cross)
    err_along_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    err_cross_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    mean_along_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    mean_cross_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    sd_along_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    sd_cross_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    meas_along_m: np.ndarray = field(default_factory=lambda: np.zeros(0))   # the loop's own (estimated) error
    meas_cross_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    # per AUTO cycle: the estimate's error truth - estimate, [u, v, r, x_e, y_e, psi_e] in the reference frame
    est_err: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))
    ref_heading_rad: np.ndarray = field(default_factory=lambda: np.zeros(0))   # reference heading per cycle
    # with record_path: the MCAP files written, and why logging stopped if it did ("" when it did not)
    log_files: tuple[str, ...] = ()
    log_error: str = ""
    end_pose: tuple[float, float, float] = (math.nan, math.nan, math.nan)   # the true x, y (m), psi (rad) at the end

    @property
    def speed_factor(self) -> float:
        return self.sim_s / self.wall_s if self.wall_s > 0 else math.inf

    def share_within(self, k: float, axis: str = "cross", measured: bool = False) -> float:
        """Share of cycles whose true (or, with `measured`, the loop's estimated) error lies within the
        predicted mean +- k sd on `axis` ('cross' or 'along')."""
        if axis == "cross":
            e, m, s = (self.meas_cross_m if measured else self.err_cross_m), self.mean_cross_m, self.sd_cross_m
        else:
            e, m, s = (self.meas_along_m if measured else self.err_along_m), self.mean_along_m, self.sd_along_m
        ok = s > 1e-9
        if not ok.any():
            return math.nan
        return float(np.mean(np.abs(e[ok] - m[ok]) <= k * s[ok]))

    def estimation_error(self) -> dict[str, float]:
        """`estimation_error_stats` of this mission's `est_err`."""
        return estimation_error_stats(self.est_err)

    def summary(self) -> dict[str, Any]:
        return {
            "reached_goal": self.reached_goal, "collided": self.collided,
            "min_clearance_m": round(self.min_clearance_m, 4), "time_s": round(self.time_s, 3),
            "cycles": self.cycles, "plans_adopted": self.plans_adopted, "plans_refused": self.plans_refused,
            "plans": self.plan_codes, "failsafes": self.failsafes,
            "within_1sigma_cross": self.share_within(1, "cross"), "within_2sigma_cross": self.share_within(2, "cross"),
            "within_1sigma_along": self.share_within(1, "along"), "within_2sigma_along": self.share_within(2, "along"),
            "measured_within_1sigma_cross": self.share_within(1, "cross", True),
            "measured_within_2sigma_cross": self.share_within(2, "cross", True),
            "measured_within_1sigma_along": self.share_within(1, "along", True),
            "measured_within_2sigma_along": self.share_within(2, "along", True),
            "band_samples": int(self.err_cross_m.size), "digest": self.digest,
            "sim_s": round(self.sim_s, 3), "wall_s": round(self.wall_s, 3), "speed_factor": round(self.speed_factor, 1),
            "log_files": list(self.log_files), "log_error": self.log_error,
        }


Injection = tuple[float, Callable[["Mission"], None]]


@dataclass
class Mission:
    """Everything a lockstep run is made of (exposed so tests can inject faults mid-run)."""

    clock: SimClock
    sim: VesselSim
    thruster: LockstepThruster
    state: LockstepState
    gcs: ScriptedGcs
    replanner: InlineReplanner
    autopilot: Autopilot
    recorder: Recorder | None = None


def build_mission(scenario: Scenario, sim_cfg: SimConfig, seed: int, *, config: AutopilotConfig | None = None,
                  nav: str = "sensors", planning_latency_s: float = 0.5, record_path: Path | None = None,
                  script: list[tuple[float, GcsCommand]] | None = None, trims: TrimLibrary | None = None,
                  odometry: OdometryParams | None = None, planner: Planner | None = None,
                  plant_vessel: VesselConfig | None = None, estimator: EstimatorConfig | None = None) -> Mission:
    clock = SimClock(0)
    w = position_goal(scenario.world)   # the loop flies position goals only (its arrival heading dropped)
    sim = VesselSim(scenario.vessel, sim_cfg, seed, plant_vessel, start=(w.start.x_m, w.start.y_m, w.start.psi_rad),
                    nu0=scenario.start_nu, odometry=odometry or OdometryParams(rate_hz=50.0, pos_sd_m=0.005,
                                                                              heading_sd_rad=0.005,
                                                                              vel_sd_mps=0.002,
                                                                              yaw_rate_sd_rad_s=0.002))
    trims = trims or TrimLibrary(sil_vessel(scenario.vessel))
    thr = LockstepThruster(sim, clock)
    g_sd = sim_cfg.gnss.noise_sd_m if sim_cfg.gnss is not None else math.nan
    h_sd = math.radians(sim_cfg.heading.noise_sd_deg) if sim_cfg.heading is not None else math.nan
    r_sd = math.radians(sim_cfg.gyro.noise_sd_deg_s) if sim_cfg.gyro is not None else math.nan
    st = LockstepState(sim, clock, nav, g_sd, h_sd, r_sd)
    goal = w.goal
    gcs = ScriptedGcs(clock, script if script is not None else [
        (ARM_S, ArmCommand(0, True)), (GOAL_S, GoalCommand(0, goal.x_m, goal.y_m)),
        (GOAL_S, SetModeCommand(0, VehicleMode.AUTO))])
    rp = InlineReplanner(trims, clock, round(planning_latency_s * 1e9), planner=planner)
    rec = Recorder(record_path, clock, inline=True, overwrite=True) if record_path is not None else None
    ekf = StateEstimator.from_config(scenario.vessel, estimator) if estimator is not None else None
    ap = Autopilot(scenario.vessel, w, clock, thr, st, gcs, rp, rec, config or sil_config(), trims=trims, estimator=ekf)
    if rec is not None:
        # the planner's vessel (for replay) and the loop's [loop] table (rate and budget for the summary)
        rec.add_config({"scenario": scenario.name, "seed": seed, "sim": repr(sim_cfg),
                        "vessel": dataclasses.asdict(trims.cfg), "loop": dataclasses.asdict(ap.cfg.loop)}, "lockstep")
        rec.add_metadata(WORLD_METADATA, world_metadata(w))   # the log stands alone for the log tools
        rec.start()
    return Mission(clock, sim, thr, st, gcs, rp, ap, rec)


def sil_config(rate_hz: float = 20.0, risk_budget: float = 0.35, replan_period_s: float = 0.0,
               deadline_s: float = 0.4) -> AutopilotConfig:
    """The SIL defaults: two-islands' best plan carries P(hit) ~ 0.13, so the budget is raised above it."""
    return AutopilotConfig(LoopConfig(rate_hz=rate_hz, replan_period_s=replan_period_s, planner_deadline_s=deadline_s),
                           FailsafeConfig(risk_budget=risk_budget))


def run_mission(scenario: Scenario | str, sim_cfg: SimConfig | None = None, seed: int = 1, *,
                max_time_s: float | None = None, config: AutopilotConfig | None = None, nav: str = "sensors",
                injections: list[Injection] | None = None, stop_at_goal: bool = True,
                planning_latency_s: float = 0.5, script: list[tuple[float, GcsCommand]] | None = None,
                record_path: Path | None = None, trims: TrimLibrary | None = None,
                planner: Planner | None = None, plant_vessel: VesselConfig | None = None,
                estimator: EstimatorConfig | None = None) -> MissionResult:
    """Fly one lockstep mission (see the module docstring): build it, observe every control cycle
    (`_Observer`), fly it in slices (`_fly`) until the goal, a collision or `max_time_s` (default three times
    the nominal straight-line time plus 60 s), stop the autopilot and close the log, and collect the result."""
    limit_blas_threads(1)   # in-line planning: small matrices, BLAS threads only contend (autopilot.blas_threads)
    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    cfg = sim_cfg if sim_cfg is not None else waves_config("paper", seed)
    m = build_mission(sc, cfg, seed, config=config, nav=nav, planning_latency_s=planning_latency_s,
                      record_path=record_path, script=script, trims=trims, planner=planner,
                      plant_vessel=plant_vessel, estimator=estimator)
    obs = _Observer(m.sim)
    m.autopilot.observers.append(obs)
    todo = sorted(injections or [], key=lambda p: p[0])
    limit_s = max_time_s if max_time_s is not None else 3.0 * _nominal_s(sc) + 60.0
    t_wall = time.perf_counter()
    collided, min_clear = _fly(m, sc.world, todo, limit_s, stop_at_goal)
    wall = time.perf_counter() - t_wall
    m.autopilot.stop()
    res = _result(m, obs, collided, min_clear, wall)
    if m.recorder is None:
        return res
    log = m.recorder.close()
    return replace(res, log_files=log.files, log_error=log.error)


class _Observer:
    """The autopilot observer of a lockstep run: the digest over the per-cycle truth and commands, and, per AUTO
    cycle with a predicted band, the band row (true error, predicted mean and sd, the loop's own error; along,
    cross) and the estimation-error row (truth - estimate in the reference frame, then the reference heading)."""

    def __init__(self, sim: VesselSim) -> None:
        self.sim = sim
        self.h = hashlib.sha256()
        self.rows: list[tuple[float, ...]] = []
        self.est_rows: list[tuple[float, ...]] = []

    def __call__(self, c: ControlCycle, tr: Tracking) -> None:
        sim = self.sim
        self.h.update(struct.pack("<q7d", c.t_ns, sim.x, sim.y, sim.psi, sim.u, sim.v, c.cmd_thrust_n,
                                  c.cmd_azimuth_rad))
        if c.mode == "AUTO" and tr.maneuver is not None and math.isfinite(c.predicted_sd.y_m):
            cs, sn = math.cos(tr.ref[2]), math.sin(tr.ref[2])
            dx, dy = sim.x - tr.ref[0], sim.y - tr.ref[1]
            self.rows.append((cs * dx + sn * dy, -sn * dx + cs * dy, c.predicted_mean.x_m, c.predicted_mean.y_m,
                              c.predicted_sd.x_m, c.predicted_sd.y_m, c.error.x_m, c.error.y_m))
            st = c.state
            ex, ey = sim.x - st.x_m, sim.y - st.y_m
            self.est_rows.append((sim.u - st.u_mps, sim.v - st.v_mps, sim.r - st.r_radps, cs * ex + sn * ey,
                                  -sn * ex + cs * ey,
                                  wrap_pi(sim.psi - st.heading_rad),
                                  float(tr.ref[2])))


def _fly(m: Mission, world: World, todo: list[Injection], limit_s: float, stop_at_goal: bool) -> tuple[bool, float]:
    """Run the autopilot's scheduler in SLICE_NS slices up to `limit_s` of sim time, firing the due injections
    (sorted by time; popped from `todo`) before each slice and checking the true clearance after it.
    (collided, minimum clearance): stops at the first slice ending in contact, or at the goal if `stop_at_goal`."""
    ap, sim = m.autopilot, m.sim
    min_clear = math.inf
    t = 0
    while t < round(limit_s * 1e9):
        while todo and todo[0][0] * 1e9 <= t:
            todo.pop(0)[1](m)
        t += SLICE_NS
        ap.run(until_ns=t)
        clear = float(world.clearance(np.array([[sim.x, sim.y]]))[0])
        min_clear = min(min_clear, clear)
        if clear <= 0.0:
            return True, min_clear
        if stop_at_goal and ap.goal_reached:
            break
    return False, min_clear


def _result(m: Mission, obs: _Observer, collided: bool, min_clear: float, wall: float) -> MissionResult:
    """The MissionResult of a flown (and stopped) mission from the autopilot's state and the observer's rows."""
    ap = m.autopilot
    arr = np.array(obs.rows) if obs.rows else np.zeros((0, 8))
    est = np.array(obs.est_rows) if obs.est_rows else np.zeros((0, 7))
    hist = ap.modes.history
    ev = ap.manager
    return MissionResult(
        reached_goal=ap.goal_reached, collided=collided, min_clearance_m=min_clear, time_s=m.clock.now_ns() * 1e-9,
        cycles=ap.cycle, plans_adopted=ap.plans_adopted, plans_refused=ev.refused, plan_codes=list(ap.plan_codes),
        failsafes=sorted(ap.raised), modes=[f"{c.old.name}->{c.new.name}: {c.reason}" for c in hist[1:]],
        digest=obs.h.hexdigest(), wall_s=wall, sim_s=m.clock.now_ns() * 1e-9,
        err_along_m=arr[:, 0], err_cross_m=arr[:, 1], mean_along_m=arr[:, 2], mean_cross_m=arr[:, 3],
        sd_along_m=arr[:, 4], sd_cross_m=arr[:, 5], meas_along_m=arr[:, 6], meas_cross_m=arr[:, 7],
        est_err=est[:, 0:6], ref_heading_rad=est[:, 6], end_pose=(m.sim.x, m.sim.y, m.sim.psi))


def _nominal_s(sc: Scenario) -> float:
    g, s = sc.world.goal, sc.world.start
    return math.hypot(g.x_m - s.x_m, g.y_m - s.y_m) / max(sc.vessel.trims.speed_mps, 1e-3)


__all__ = ["MissionResult", "Mission", "build_mission", "run_mission", "sil_config", "sil_vessel", "SIL_ESTIMATION",
           "estimation_error_stats", "waves_config"]
