"""The onboard program's control cycle and its task table (ARCHITECTURE.md "The loop on the vessel").

One control cycle, in this order: read the freshest inputs (GCS commands, state and sensor
messages, thruster status) -> estimate (EKF predict with the force actually commanded last
cycle, then the new measurements) -> failsafes (conditions -> FailsafeMonitor -> action) ->
planning results (accept / refuse, offer for adoption) -> advance the maneuver (termination
rules) -> LQR on the reference-frame error -> allocate to thrust and azimuth within limits ->
send -> record the whole cycle to MCAP.  Replanning runs in the injected Replanner (a worker
process onboard, in-line in lockstep), never on this thread.

`Autopilot` is built from injected ports, clock, recorder and replanner, so the same object runs
on the vessel (MonotonicClock, drivers) and in lockstep (SimClock, hil_sim.lockstep).
`tasks()` is the declarative task table; `run()` drives it with autopilot.scheduler.  Ground-station
commands and the uploaded mission's steps are autopilot.gcs_commands.GcsCommands; what each cycle records is
autopilot.loop_records.CycleRecorder.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from autopilot.allocation import Allocator, produced_force
from autopilot.clock import Clock
from autopilot.estimator import StateEstimator
from autopilot.executor import PlanExecutor, Tracking
from autopilot.failsafe import Action, FailsafeConfig, FailsafeDecision, FailsafeMonitor
from autopilot.failsafe_conditions import AzimuthFollow, MissWindow, cycle_conditions, input_stale
from autopilot.gcs_commands import GcsCommands
from autopilot.loop_config import LoopConfig
from autopilot.loop_records import TOPIC_HEALTH, CycleRecorder, LoggingHealth, register_topics
from autopilot.messages import (
    GnssFix,
    HeadingMeasurement,
    NavState,
    Telemetry,
    ThrusterStatus,
    VehicleMode,
    YawRateMeasurement,
)
from autopilot.mission import MissionSequencer
from autopilot.modes import ModeManager
from autopilot.ports import GroundStationLink, StateSource, ThrusterLink
from autopilot.records import TOPIC_CYCLE, ControlCycle
from autopilot.replan import Replanner
from autopilot.replan_manager import ReplanManager, ReplanSettings
from autopilot.scheduler import Scheduler, Task
from autopilot.slow_flight import SlowFlight
from autopilot.station_keeping import StationKeeper
from autopilot.status_texts import StatusTexts
from autopilot.watchdog import Watchdog
from planner.trims import TrimLibrary
from planner.vessel import VesselConfig
from planner.world import World

__all__ = ["TOPIC_HEALTH", "Autopilot", "AutopilotConfig"]
_ZERO_ACTIONS = (Action.ZERO_THRUST, Action.DISARM)
_FLYING = (VehicleMode.AUTO, VehicleMode.GUIDED, VehicleMode.RTL)   # the modes that fly plans (gcs_commands)


@dataclass(frozen=True)
class AutopilotConfig:
    """The loop's settings: [loop], [failsafe] and the replanning details derived from them."""

    loop: LoopConfig = field(default_factory=LoopConfig)
    failsafe: FailsafeConfig = field(default_factory=FailsafeConfig)
    replan_lead_s: float = 0.5            # adoption point this much beyond the planner deadline
    replan_at_boundaries: bool = True

    def replan_settings(self) -> ReplanSettings:
        lp = self.loop
        return ReplanSettings(
            deadline_ns=lp.planner_deadline_ns, lead_ns=lp.planner_deadline_ns + round(self.replan_lead_s * 1e9),
            period_ns=lp.replan_period_ns, band_k_sigma=lp.band_k_sigma,
            band_debounce_ns=round(lp.band_debounce_s * 1e9), risk_budget=self.failsafe.risk_budget,
            replan_at_boundaries=self.replan_at_boundaries)


class Autopilot:
    """The onboard loop (see the module docstring)."""

    def __init__(self, vessel: VesselConfig, world: World, clock: Clock, thruster: ThrusterLink, state: StateSource,
                 gcs: GroundStationLink, replanner: Replanner, recorder: object | None = None,
                 config: AutopilotConfig | None = None, estimator: StateEstimator | None = None,
                 trims: TrimLibrary | None = None) -> None:
        self.vessel = vessel
        self.cfg = config or AutopilotConfig()
        self.clock = clock
        self.thruster, self.state_source, self.gcs = thruster, state, gcs
        self.replanner = replanner
        self.recorder = recorder
        self.trims = trims or TrimLibrary(vessel)
        self.estimator = estimator or StateEstimator(vessel)
        lp = self.cfg.loop
        station = (StationKeeper(lp.hold_radius_m, lp.hold_kp, lp.hold_kd, lp.hold_max_thrust_n)
                   if lp.hold_mode == "station_keep" else None)
        self.executor = PlanExecutor(self.trims, SlowFlight.build(self.trims, lp.slow_speed_fraction), station)
        self.allocator = Allocator(vessel.thruster)
        self.modes = ModeManager(clock.now_ns())
        self.monitor = FailsafeMonitor(self.cfg.failsafe.policy())
        self.misses = MissWindow(self.cfg.failsafe)
        fs, tp = self.cfg.failsafe, vessel.thruster
        self.azimuth = AzimuthFollow(fs.azimuth_stuck_tolerance_deg, tp.azimuth_rate_deg_s, tp.azimuth_limit_deg)
        # the world's moving obstacles start moving now: their clock is the loop clock less this reading
        self.manager = ReplanManager(world, replanner, self.cfg.replan_settings(), epoch_ns=clock.now_ns())
        self.scheduler: Scheduler | None = None
        self.observers: list[Callable[[ControlCycle, Tracking], None]] = []
        self.cycle = 0
        self.decision: FailsafeDecision | None = None
        self.last: ControlCycle | None = None
        self._force = (0.0, 0.0)
        self._last_nav_t: int | None = None
        self._period_ns = self.cfg.loop.period_ns
        self._expected_ns: int | None = None
        self._cmd_thrust = self._cmd_az = 0.0
        self._az_on_wire = math.nan     # the azimuth of the last command the link put on the wire (NaN: none yet)
        self.commands = GcsCommands(self.modes, self.manager, self.executor, self._write, world.goal.radius_m,
                                    (world.start.x_m, world.start.y_m))
        self._overrun = False
        self.errors = 0                 # control cycles that raised
        self.plans_adopted = 0
        self.plan_codes: list[str] = []
        self.raised: set[str] = set()
        self.logging = LoggingHealth(recorder)    # the log's health for the ground station (telemetry)
        self.status_texts = StatusTexts()   # the failsafe status transitions the next telemetry carries
        # (through self._write looked up per record, so that a tap put on it later sees every record)
        self.records = CycleRecorder(lambda topic, msg: self._write(topic, msg), clock, self.modes, self.manager,
                                     self.executor, self.estimator, lp.band_k_sigma, links=recorder is not None)
        if recorder is not None:
            register_topics(recorder)

    # --- task table ----------------------------------------------------------------------------
    def tasks(self) -> list[Task]:
        """The declarative task table: control at [loop] rate_hz, telemetry, loop health."""
        lp = self.cfg.loop
        return [
            Task("control", lp.period_ns, lp.control_budget_ns, self.control, priority=10),
            Task("telemetry", lp.telemetry_period_ns, max(1, lp.telemetry_period_ns // 10), self.telemetry),
            Task("health", lp.health_period_ns, max(1, lp.health_period_ns // 10), self.health),
        ]

    def start(self) -> None:
        """Start the replanner (its worker process, onboard) and build the scheduler."""
        self.replanner.start()
        if self.scheduler is None:
            self.scheduler = Scheduler(self.clock, self.tasks(), self.cfg.loop.stats_window)

    def stop(self) -> None:
        """Stop the scheduler and the replanner (the worker process is joined here); record the links'
        and the estimator's counters once more, so that what arrived after the last health tick is in the log."""
        if self.scheduler is not None:
            self.scheduler.stop()
        self.replanner.stop()
        self._record_links()

    def make_watchdog(self) -> Watchdog:
        """The loop watchdog (real clock, own thread): zero thrust, disabled, if the scheduler's tick counter
        stops for [loop] watchdog_s.  The composition root starts it right before `run` and stops it after."""

        def ticks() -> int:
            return self.scheduler.ticks if self.scheduler is not None else 0

        def zero() -> None:
            self.thruster.command(0.0, self._cmd_az, False)

        return Watchdog(ticks, zero, self.cfg.loop.watchdog_ns)

    def run(self, until_ns: int | None = None, stop: Callable[[], bool] | None = None) -> None:
        self.start()
        assert self.scheduler is not None
        self.scheduler.run(until_ns=until_ns, stop=stop)

    # --- inputs --------------------------------------------------------------------------------
    def _last_position(self) -> tuple[float, float] | None:
        """The estimated position (x_m, y_m) of the last control cycle (a command's "here"), None if unknown."""
        s = self.last.state if self.last is not None else None
        return (s.x_m, s.y_m) if s is not None and math.isfinite(s.x_m) else None

    def _estimate(self, t_ns: int) -> NavState | None:
        est = self.estimator
        # the readings since the last cycle, each fused at its own time (the filter predicted up to it first;
        # one stamped before the filter's time is fused at the filter's time), then on to this cycle
        for r in sorted(self.state_source.sensors(), key=lambda r: r.t_ns):
            est.predict(r.t_ns, self._force)
            if isinstance(r, GnssFix):
                est.update_gnss(r)
            elif isinstance(r, HeadingMeasurement):
                est.update_heading(r)
            elif isinstance(r, YawRateMeasurement):
                est.update_yaw_rate(r)
        est.predict(t_ns, self._force)
        nav = self.state_source.latest()
        if nav is not None and nav.t_ns != self._last_nav_t:
            self._last_nav_t = nav.t_ns
            est.update_nav(nav)
        return est.state(t_ns) if est.initialized else None

    def _thruster_status(self, t_ns: int) -> ThrusterStatus | None:
        """This cycle's thruster status; a new report (a t_ns not seen before) is recorded on
        /riskpilot/thruster_status, with the azimuth commanded before it."""
        status = self.thruster.status()
        self.records.thruster_status(t_ns, status, self._az_on_wire)
        return status

    def _conditions(self, t_ns: int, nav: NavState | None, gcs_alive_ns: int | None,
                    status: ThrusterStatus | None, details: dict[str, str]) -> dict[str, bool]:
        """This cycle's failsafe conditions (autopilot.failsafe_conditions.cycle_conditions)."""
        est = self.estimator
        return cycle_conditions(self.cfg.failsafe, t_ns, nav=nav, state_ns=est.last_input_ns,
                                position_ns=est.last_position_ns, gcs_ns=gcs_alive_ns, status=status,
                                azimuth=self.azimuth, az_on_wire=self._az_on_wire, planner=self.manager.conditions,
                                bounds=self.manager.world.bounds,
                                overrun=self._overrun,  # evaluated by the health task (a percentile sort per call)
                                details=details)

    def _apply(self, t_ns: int, d: FailsafeDecision) -> None:
        auto = self.modes.mode != VehicleMode.HOLD
        if d.action is Action.DISARM and self.modes.armed:
            self.modes.disarm("failsafe: " + d.reason, t_ns, source="failsafe")
        elif d.action in (Action.HOLD, Action.ZERO_THRUST) and auto:
            self.modes.request(VehicleMode.HOLD, "failsafe: " + d.reason, t_ns, source="failsafe")

    def _prearm_checks(self, t_ns: int) -> dict[str, bool]:
        """The arming checks at t_ns (ModeManager.arm): a fresh state estimate and position, no failsafe active (as
        of the last decision)."""
        est, fs = self.estimator, self.cfg.failsafe
        active = self.decision.active if self.decision else frozenset()
        # (the refusal names the failing checks: the active failsafes are named in the check's own name)
        return {"state_fresh": not input_stale(t_ns, est.last_input_ns, fs.stale_state_s),
                "position_fresh": not input_stale(t_ns, est.last_position_ns, fs.position_lost_s),
                ("no_failsafe (" + ", ".join(sorted(active)) + ")" if active else "no_failsafe"): not active}

    # --- the control cycle ---------------------------------------------------------------------
    def control(self, t_ns: int) -> None:
        """One control cycle at time t_ns (see the module docstring).  If it raises, zero thrust (disabled)
        is sent before the exception propagates to the scheduler: a bug never leaves the last setpoint on."""
        try:
            self._control(t_ns)
        except Exception:
            self.errors += 1
            with contextlib.suppress(Exception):
                self.thruster.command(0.0, self._cmd_az, False)
            raise

    def _control(self, t_ns: int) -> None:
        t_start = self.clock.now_ns()
        expected = t_ns if self._expected_ns is None else self._expected_ns
        lateness = t_ns - expected
        self._expected_ns = (expected if lateness < self._period_ns else t_ns) + self._period_ns
        checks = self._prearm_checks(t_ns)
        cmds = self.gcs.poll()
        if cmds:
            # "here" for a command (home on arming, an offset goal) is the last cycle's estimate, the one telemetry
            # reports: this cycle's is made after the commands, and the estimator is only ever read on this thread
            position = self._last_position()
            heading = self.last.state.heading_rad if self.last is not None and position is not None else math.nan
            for cmd in cmds:
                refused = self.commands.command(cmd, t_ns, checks, position, heading)
                self.gcs.command_result(cmd, refused)
        if self.manager.withdrawn:      # (a command's, or last cycle's next mission item: ReplanManager.retry)
            self.monitor.withdraw(self.manager.withdrawn)
            self.manager.withdrawn.clear()
        nav = self._estimate(t_ns)
        gcs_alive_ns = self.gcs.stats().liveness_ns     # (one reading per cycle: the failsafe's is the one recorded)
        details: dict[str, str] = {}
        conds = self._conditions(t_ns, nav, gcs_alive_ns, self._thruster_status(t_ns), details)
        d = self.monitor.update(t_ns, conds, details)
        self.records.failsafe(t_ns, self.decision, d)
        self.raised |= d.newly_raised
        self.decision = d
        self.status_texts.update(d, self.modes.armed)     # (armed before the failsafe's own action)
        self._apply(t_ns, d)
        auto = self.modes.armed and self.modes.mode in _FLYING
        ready = self.manager.handle(t_ns, self.executor, self.replanner.poll())
        if ready is not None and auto:
            self.executor.offer(ready)
        if not auto and not self.executor.holding:
            self.executor.hold()
        tr = self._track(t_ns, nav, auto, slow=auto and d.action is Action.SLOW)
        zero = (not self.modes.armed) or nav is None or d.action in _ZERO_ACTIONS
        fx, fy = (0.0, 0.0) if zero else (float(tr.tau[0]), float(tr.tau[1]))
        alloc = self.allocator.allocate(fx, fy, self._period_ns * 1e-9)
        thrust = 0.0 if zero else alloc.thrust_n
        sent = self.thruster.command(thrust, alloc.azimuth_rad, not zero)
        self._force = produced_force(sent.thrust_n, sent.azimuth_rad) if (sent.enable and sent.sent) else (0.0, 0.0)
        self._cmd_thrust, self._cmd_az = sent.thrust_n, sent.azimuth_rad
        if sent.sent:
            self._az_on_wire = sent.azimuth_rad
        self.cycle += 1
        cyc = self.records.cycle(t_ns, self.cycle, nav, tr, fx, fy, self._force, sent, d, lateness,
                                 self.clock.now_ns() - t_start, gcs_alive_ns)
        self.last = cyc
        self._write(TOPIC_CYCLE, cyc)
        for obs in self.observers:
            obs(cyc, tr)

    def _track(self, t_ns: int, nav: NavState | None, auto: bool, slow: bool = False) -> Tracking:
        ex = self.executor
        if nav is None:
            return ex.step(t_ns, np.full(2, math.nan), math.nan, np.full(3, math.nan), slow)
        pos = np.array([nav.x_m, nav.y_m])
        tr = ex.step(t_ns, pos, nav.heading_rad, np.array([nav.u_mps, nav.v_mps, nav.r_radps]), slow)
        if tr.adopted >= 0:
            self.manager.adopted(t_ns, tr.adopted)
            self.plans_adopted += 1
            if ex.plan is not None:
                self.plan_codes.append(ex.plan.code())
        if tr.dropped >= 0:
            self.manager.dropped(t_ns, tr.dropped)
        self.commands.tick(t_ns)  # the hold at a mission item is over: on to the next
        if tr.finished:
            g = self.manager.world.goal
            if math.hypot(nav.x_m - g.x_m, nav.y_m - g.y_m) <= g.radius_m:
                self.commands.arrived(t_ns)
        self.manager.triggers(t_ns, ex, tr, auto)
        self.manager.maybe_submit(t_ns, ex, tr, nav, auto)
        return tr

    # --- records -------------------------------------------------------------------------------
    def _write(self, topic: str, msg: object) -> None:
        if self.recorder is not None:
            self.recorder.write(topic, msg)  # type: ignore[attr-defined]

    # --- other tasks ---------------------------------------------------------------------------
    def telemetry(self, t_ns: int) -> None:
        """Report state, mode and plan to the ground station, with the failsafe status transitions since the last
        report (autopilot.status_texts) and the health now: the active failsafes and their action (the last
        decision), whether the pre-arm checks pass, whether there are operating bounds."""
        c = self.last
        if c is None:
            return
        s, d = c.state, self.decision
        self.gcs.send_telemetry(Telemetry(
            t_ns=t_ns, x_m=s.x_m, y_m=s.y_m, heading_rad=s.heading_rad, u_mps=s.u_mps, v_mps=s.v_mps,
            r_radps=s.r_radps, mode=self.modes.mode, armed=self.modes.armed, p_hit=self.manager.last_p_hit,
            plan=self.manager.last_code, thrust_n=self._cmd_thrust, azimuth_rad=self._cmd_az,
            mission_seq=self.mission.current_seq, reached_seq=self.mission.reached_seq,
            home_x_m=self.commands.home[0], home_y_m=self.commands.home[1],
            status_texts=self.status_texts.take(), status_texts_dropped=self.status_texts.dropped,
            failsafes=tuple(sorted(d.active)) if d is not None else (),
            failsafe_action=d.action.value if d is not None else Action.NONE.value,
            prearm_ok=not self.modes.prearm_failures(self._prearm_checks(t_ns)),
            bounds=self.manager.world.bounds is not None, logging_ok=self.logging.ok(t_ns)))

    def health(self, t_ns: int) -> None:
        """Publish the scheduler's loop health and evaluate the loop_overrun condition from it."""
        if self.scheduler is not None:
            h = replace(self.scheduler.health(), status_texts_dropped=self.status_texts.dropped)
            self._overrun = self.misses.update(t_ns, h.misses)
            self._write(TOPIC_HEALTH, h)
        self._record_links()

    def _record_links(self) -> None:
        """The ports' and the estimator's counters (CycleRecorder.links; the ports as they are now)."""
        self.records.links({"gcs": self.gcs, "thruster": self.thruster, "state": self.state_source})

    @property
    def mission(self) -> MissionSequencer:
        return self.commands.mission

    @property
    def goal_reached(self) -> bool:
        return self.commands.goal_reached
