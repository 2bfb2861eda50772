"""`riskpilot run`: the composition root of the onboard program.  It wires; the pieces compute.

Everything that runs, and the one place it is started and stopped (`Service.start` /
`Service.shutdown`, in this order; shutdown goes in reverse):

1. Driver threads: `mavlink-rx:gcs` and `mavlink-rx:nav` (pymavlink receive + heartbeat), the
   CAN thruster link's `can-rx:link` (receive, and reopening a dead or not yet reachable bus; plus
   python-can-remote's websocket thread).  Started by `drivers.factory.open_ports` (all or nothing),
   stopped by `Ports.close()`.  A CAN bus that cannot be reached at start (the python-can-remote
   server not up yet, the adapter not plugged in) is no failure: the link starts down and keeps
   trying, one stderr line says why, and the loop runs with the thruster_lost failsafe (disarmed,
   arming refused) until the thruster answers; a second line says when the bus is up.  A config
   that cannot work (an interface not installed, no SocketCAN) is one line and exit status 2.
2. `riskpilot-recorder` thread: the MCAP writer (encode, compress, flush + fsync every
   `[logging] flush_s`).  `Recorder.start()` / `Recorder.close()` (drain, summary, fsync).
3. `riskpilot-planner` process: the planner worker (spawned; its two multiprocessing queue
   feeder threads live here).  `ProcessReplanner.start()` (waits for its "ready") /
   `Autopilot.stop()` -> `ProcessReplanner.stop()` (sentinel, join, terminate).
4. The control loop on the main thread: `Autopilot.run()` -> `Scheduler.run()` on
   `MonotonicClock` (tasks control, telemetry, health).  Ends on `Scheduler.stop()` from the
   signal handler, or when `--duration` has elapsed.
5. `riskpilot-watchdog` thread: zeroes thrust if the scheduler's tick counter stops for
   `[loop] watchdog_s`.  `Watchdog.start()` right before the loop, `Watchdog.stop()` right after.
6. `riskpilot-notify` thread (only with `$NOTIFY_SOCKET`): WATCHDOG=1 while the loop is healthy,
   STATUS= text.  Started last in `Service.start`, stopped first in `Service.shutdown`.

systemd protocol (`autopilot.sdnotify`, no-ops without `$NOTIFY_SOCKET`):

* `READY=1` (with a STATUS line) once every driver is open (a CAN bus not reachable yet counts as
  open: its link is trying, see 1.), the recorder is writing, the planner
  worker has answered that it is ready (or `PLANNER_READY_S` passed) and the watchdog runs: the
  next thing the main thread does is enter the loop.
* `WATCHDOG=1` every half of `$WATCHDOG_USEC`, and only while the loop is healthy: the control
  cycle counter advanced since the last ping, the newest cycle is younger than `[loop] watchdog_s`,
  and the loop watchdog does not report a stall.  A stalled loop therefore stops the pings and
  systemd restarts the service (`WatchdogSec=`, `Restart=on-failure`).
* `STATUS=` every `STATUS_PERIOD_S`: mode, armed, plan, P(hit), active failsafes, cycles, logging.
* SIGTERM / SIGINT: the handler only sets a flag and calls `Scheduler.stop()` (thread-safe); the
  main thread leaves the loop within one period, then: zero thrust (disabled), `STOPPING=1`, stop
  the notify thread and the watchdog, stop the loop and the planner process, zero thrust again,
  close the recorder (file finished: summary and indexes, fsynced), close the drivers; exit 0.

A recorder that fails (full disk) stops logging, never the loop: the pings go on and STATUS says
why logging stopped.
"""

from __future__ import annotations

import os
import signal
import socket
import sys
import threading
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

from autopilot.blas_threads import limit_blas_threads
from autopilot.clock import MonotonicClock, WallClock
from autopilot.estimator import StateEstimator
from autopilot.loop import Autopilot, AutopilotConfig
from autopilot.output_dir import prepare_output_dir
from autopilot.recorder import Recorder
from autopilot.replan import ProcessReplanner
from autopilot.sdnotify import Notifier
from autopilot.watchdog import Watchdog
from drivers.can_thruster import CanThrusterLink
from drivers.factory import Ports, open_ports
from drivers.limits import limits_from_vessel
from planner.errors import ConfigError
from riskpilot import __version__
from riskpilot.service_config import COMPRESSIONS, ServiceConfig

PLANNER_READY_S = 60.0      # longest wait for the planner worker before READY=1 anyway
STATUS_PERIOD_S = 2.0
NOTIFY_POLL_S = 0.05


def drivers_summary(cfg: ServiceConfig) -> str:
    d, mav, can = cfg.drivers.drivers, cfg.drivers.mavlink, cfg.drivers.can
    thr = {"can": f"can:{can.interface}:{can.channel}", "mavlink": f"mavlink:{mav.thruster_url}"}.get(d.thruster,
                                                                                                    d.thruster)
    nav = f"mavlink:{mav.nav_url or mav.gcs_url}" if d.state_source == "mavlink" else d.state_source
    return f"gcs=mavlink:{mav.gcs_url} nav={nav} thruster={thr}"


def check_log_dir(path: Path) -> Path:
    """Create the log directory if needed; one ConfigError if it cannot be used."""
    prepare_output_dir(path, f"log directory {path}", "the MCAP logs are written there", ConfigError)
    return path


class Service:
    """The onboard program built from a ServiceConfig (see the module docstring for what runs where)."""

    def __init__(self, cfg: ServiceConfig, *, duration_s: float | None = None, notifier: Notifier | None = None,
                 out: IO[str] | None = None) -> None:
        self.cfg = cfg
        self.duration_s = duration_s
        self.clock = MonotonicClock()
        self.notifier = notifier if notifier is not None else Notifier.from_env()
        self.out = out if out is not None else sys.stdout
        self.ports: Ports | None = None
        self.recorder: Recorder | None = None
        self.replanner: ProcessReplanner | None = None
        self.autopilot: Autopilot | None = None
        self.watchdog: Watchdog | None = None
        self._notify_thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._notify_stop = threading.Event()
        self.stop_reason = ""
        self.pings = 0
        self.unhealthy_polls = 0

    # --- stop request (signal handlers, other threads) ------------------------------------------------
    def request_stop(self, reason: str) -> None:
        """Ask the loop to stop at its next wake-up (async-signal-safe enough: an Event and a flag)."""
        if not self._stop.is_set():
            self.stop_reason = reason
        self._stop.set()
        ap = self.autopilot
        if ap is not None and ap.scheduler is not None:
            ap.scheduler.stop()

    def install_signal_handlers(self) -> Callable[[], None]:
        """SIGTERM and SIGINT -> request_stop; returns a function restoring the previous handlers."""

        def handler(signum: int, frame: Any) -> None:
            self.request_stop(signal.Signals(signum).name)

        old = {s: signal.signal(s, handler) for s in (signal.SIGTERM, signal.SIGINT)}

        def restore() -> None:
            for s, h in old.items():
                signal.signal(s, h)

        return restore

    # --- start: every thread and process, in order ---------------------------------------------------
    def start(self) -> None:
        cfg = self.cfg
        log_dir = check_log_dir(cfg.log_dir)
        mav = cfg.drivers.mavlink
        params = {"SYSID_THISMAV": float(mav.system_id), "RP_LOOP_HZ": cfg.loop.rate_hz,
                  "RP_RISK_BUDGET": cfg.failsafe.risk_budget,
                  "WP_SPEED": cfg.vessel.trims.speed_mps}      # (also the only speed a DO_REPOSITION may ask for)
        # 1. drivers (all or nothing)
        self.ports = open_ports(cfg.drivers, limits_from_vessel(cfg.vessel.thruster), self.clock, params)
        ports = self.ports
        assert ports.thruster is not None and ports.gcs is not None and ports.state is not None
        self._watch_thruster_bus(ports.thruster)
        # 2. recorder
        lg = cfg.logging
        rec = Recorder(log_dir, self.clock, chunk_size=lg.chunk_kib * 1024, compression=COMPRESSIONS[lg.compression],
                       flush_period_ns=round(lg.flush_s * 1e9), queue_size=lg.queue_size,
                       rotate_bytes=round(lg.rotate_mb * 2**20) if lg.rotate_mb > 0 else None,
                       rotate_ns=round(lg.rotate_s * 1e9) if lg.rotate_s > 0 else None, prefix=lg.prefix)
        self.recorder = rec
        # 3. planner worker process, 4. the loop (its constructor registers the recorder's topics)
        self.replanner = ProcessReplanner(cfg.vessel)
        self.autopilot = Autopilot(cfg.vessel, cfg.world, self.clock, ports.thruster, ports.state, ports.gcs,
                                   self.replanner, rec, AutopilotConfig(cfg.loop, cfg.failsafe),
                                   estimator=StateEstimator.from_config(cfg.vessel, cfg.estimator))
        limit_blas_threads(1)           # after numpy/scipy are loaded: 6x6..12x12 algebra, threads only contend
        digest = rec.add_config(cfg.resolved(), __version__)
        rec.add_metadata("riskpilot.service", {
            "config_file": str(Path(cfg.source).resolve()), "host": socket.gethostname(), "pid": os.getpid(),
            "started_utc_ns": WallClock().now_ns(), "drivers": drivers_summary(cfg), "log_dir_from": cfg.log_dir_from,
            "config_sha256": digest})
        if cfg.world.obstacles or cfg.world.bounds is not None:
            from autopilot.world_meta import WORLD_METADATA, world_metadata

            rec.add_metadata(WORLD_METADATA, world_metadata(cfg.world))
        rec.add_attachment(Path(cfg.source).name, "application/toml", cfg.text.encode("utf-8"))
        rec.start()
        self.replanner.start(wait_ready_s=PLANNER_READY_S)
        self.autopilot.start()          # the replanner is already up; builds the scheduler
        if self._stop.is_set():         # a signal during start-up: stop the scheduler before it runs
            self.request_stop(self.stop_reason)
        # 5. watchdog, 6. notify
        self.watchdog = self.autopilot.make_watchdog()
        self.watchdog.start()
        if self.notifier.enabled:
            self._notify_thread = threading.Thread(target=self._notify_main, name="riskpilot-notify", daemon=True)
            self._notify_thread.start()

    def _watch_thruster_bus(self, thr: object) -> None:
        """A CAN thruster link says on stderr (the journal) when its bus is down at start, lost, and up again."""
        if not isinstance(thr, CanThrusterLink):
            return
        thr.notice = lambda text: print(f"riskpilot: thruster {text}", file=sys.stderr, flush=True)
        why = thr.down_reason
        if why is not None:
            print(f"riskpilot: thruster link down at start, running disarmed until the thruster answers "
                  f"(thruster_lost), retrying: {why}", file=sys.stderr, flush=True)

    def thruster_down_reason(self) -> str | None:
        """Why the CAN thruster link's bus is down (one line), None while it is up or for another link."""
        thr = self.ports.thruster if self.ports is not None else None
        return thr.down_reason if isinstance(thr, CanThrusterLink) else None

    def run(self) -> int:
        """Start, READY=1, run the loop until a signal or --duration, shut down; 0 on a clean stop."""
        restore = self.install_signal_handlers()
        try:
            self.start()
            assert self.autopilot is not None
            ready = (f"ready {drivers_summary(self.cfg)} log_dir={self.cfg.log_dir} "
                     f"world={self.cfg.world.name} rate_hz={self.cfg.loop.rate_hz:g}")
            self.notifier.ready(ready)
            print(f"riskpilot: {ready}", file=self.out, flush=True)
            until = None if self.duration_s is None else self.clock.now_ns() + round(self.duration_s * 1e9)
            if not self._stop.is_set():
                self.autopilot.run(until_ns=until, stop=self._stop.is_set)
            if not self.stop_reason:
                self.stop_reason = "duration elapsed"
        finally:
            try:
                self.shutdown()
            finally:
                restore()
        return 0

    # --- shutdown: the reverse order, every step guarded ------------------------------------------------
    def _zero_thrust(self) -> None:
        ports = self.ports
        if ports is not None and ports.thruster is not None:
            try:
                last = self.autopilot.last if self.autopilot is not None else None
                ports.thruster.command(0.0, 0.0 if last is None else last.cmd_azimuth_rad, False)
            except Exception as exc:  # the link may already be broken: nothing else to do
                print(f"riskpilot: zero thrust failed: {exc}", file=sys.stderr)

    def shutdown(self) -> None:
        """Idempotent; see the module docstring for the order."""
        self._zero_thrust()
        ap = self.autopilot
        cycles = ap.cycle if ap is not None else 0
        self.notifier.stopping(f"stopping ({self.stop_reason or 'error'}) after {cycles} cycles")
        self._notify_stop.set()
        if self._notify_thread is not None:
            self._notify_thread.join(2.0)
            self._notify_thread = None
        if self.watchdog is not None:
            self.watchdog.stop()
        trips = self.watchdog.trips if self.watchdog is not None else 0
        if ap is not None:
            ap.stop()
        elif self.replanner is not None:
            self.replanner.stop()
        self._zero_thrust()
        files: tuple[str, ...] = ()
        if self.recorder is not None:
            h = self.recorder.close()
            files = h.files
            if h.error:
                print(f"riskpilot: logging stopped: {h.error}", file=sys.stderr)
            self.recorder = None
        if self.ports is not None:
            self.ports.close()
            self.ports = None
        self.notifier.close()
        if ap is not None:
            print(f"riskpilot: stopped ({self.stop_reason or 'error'}) cycles={cycles} plans={ap.plans_adopted} "
                  f"goal_reached={ap.goal_reached} watchdog_trips={trips} log={','.join(files) or '-'}",
                  file=self.out, flush=True)

    # --- the notify thread ---------------------------------------------------------------------------
    def healthy(self, last_cycle: int) -> bool:
        """The loop is healthy: cycles advanced since `last_cycle`, the newest is fresh, no watchdog stall."""
        ap, wd = self.autopilot, self.watchdog
        if ap is None or ap.last is None or ap.cycle <= last_cycle:
            return False
        if wd is not None and wd.stalled:
            return False
        return self.clock.now_ns() - ap.last.t_ns <= self.cfg.loop.watchdog_ns

    def status_text(self) -> str:
        ap = self.autopilot
        if ap is None:
            return "starting"
        d = ap.decision
        fs = ",".join(sorted(d.active)) if d is not None and d.active else "none"
        code = ap.manager.last_code or "-"
        p_hit = ap.manager.last_p_hit
        rec = self.recorder
        logging_state = "off" if rec is None else (rec.health().error or rec.state.value)
        down = self.thruster_down_reason()
        return (f"{ap.modes.mode.name} {'armed' if ap.modes.armed else 'disarmed'}, plan {code}, "
                f"P(hit) {p_hit:.3f}, failsafes {fs}, {ap.cycle} cycles, logging {logging_state}"
                + (f", thruster bus down: {down}" if down else ""))

    def _notify_main(self) -> None:
        period = self.notifier.watchdog_period_ns()
        now = self.clock.now_ns()
        next_ping = now
        next_status = now
        last_cycle = -1
        while not self._notify_stop.wait(NOTIFY_POLL_S):
            now = self.clock.now_ns()
            if period is not None and now >= next_ping:
                ap = self.autopilot
                if self.healthy(last_cycle):
                    self.notifier.watchdog()
                    self.pings += 1
                    last_cycle = ap.cycle if ap is not None else last_cycle
                    next_ping = now + period
                else:
                    self.unhealthy_polls += 1   # retried every poll: the ping resumes as soon as the loop does
            if now >= next_status:
                self.notifier.status(self.status_text())
                next_status = now + round(STATUS_PERIOD_S * 1e9)
