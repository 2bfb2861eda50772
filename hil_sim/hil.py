"""`riskpilot sim hil --config FILE [--duration S]`: the real-time HIL peer that plays the vessel's hardware.

It runs one `VesselSim` in real time (MonotonicClock, absolute deadlines) and speaks the boat's own
wires through drivers/:

* navigation out over MAVLink to the autopilot's navigation endpoint: ODOMETRY (the fused state a
  navigation computer sends) and the raw sensors the drivers parse, GPS_INPUT (GNSS fix) and
  ATTITUDE (heading + latest gyro yaw rate);
* thruster commands in and status back, as the thruster controller: over CAN with
  `CanThrusterDevice` on the python-can bus of `[can]` (`remote` ws://127.0.0.1:PORT/ across
  processes, `virtual` in-process), or over MAVLink with `MavlinkThrusterDevice`
  (SET_ACTUATOR_CONTROL_TARGET in, ACTUATOR_OUTPUT_STATUS out), as `[drivers] thruster` says.

The config is the service's own vessel config: the same `[drivers]`, `[mavlink]`, `[can]` tell the
HIL which ends to take (it mirrors the service's URLs: the service's `udpin:H:P` becomes our
`udpout:H:P` and vice versa), `[sim]` (hil_sim.sim_config) the waves, current and sensors, and
`[sim.hil]` / `[sim.hil.faults]` (below; every field with unit, range, default and doc) the rates,
the plant, the start pose and scheduled faults.  SIGTERM / SIGINT stop it cleanly (exit status 0).
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
from dataclasses import replace
from typing import Any

from autopilot.arg_types import path_text, seconds, seed32
from autopilot.clock import Clock, MonotonicClock
from autopilot.messages import ThrusterFault
from drivers.can_thruster import CanThrusterDevice
from drivers.mavlink_core import open_endpoint
from drivers.mavlink_gcs import MavlinkPeer
from drivers.mavlink_link import open_mavlink_thruster_device
from drivers.mavlink_nav import GeoOrigin
from hil_sim.hil_config import FAULT_CODES, TRUTH_COLUMNS, HilConfig, build_sim, load_hil_config
from hil_sim.sensors import GnssFix, GyroReading, HeadingReading
from hil_sim.vessel_io import Faults, NavOutput
from planner.errors import ConfigError


class NavSender:
    """Sends VesselSim outputs as MAVLink: ODOMETRY, GPS_INPUT (GNSS) and ATTITUDE (heading + last gyro)."""

    def __init__(self, peer: MavlinkPeer, origin: GeoOrigin, covariance: Any, raw: bool,
                 gnss_sd_m: float) -> None:
        self.peer = peer
        self.origin = origin
        self.cov = covariance
        self.raw = raw
        self.gnss_sd_m = gnss_sd_m
        self.last_gyro: float | None = None
        self.sent = {"ODOMETRY": 0, "GPS_INPUT": 0, "ATTITUDE": 0}

    def send(self, item: Any) -> None:
        ep = self.peer.ep
        if isinstance(item, NavOutput):
            ok = self.peer.send_odometry(item.x_m, item.y_m, item.psi_rad, item.u_mps, item.v_mps, item.r_rad_s,
                                         covariance=self.cov, time_usec=item.t_ns // 1000)
            self.sent["ODOMETRY"] += ok
        elif not self.raw:
            return
        elif isinstance(item, GyroReading):
            self.last_gyro = item.yaw_rate_rad_s
        elif isinstance(item, HeadingReading):
            if self.last_gyro is None:
                return
            msg = ep.mav.attitude_encode(item.t_ns // 1_000_000 & 0xFFFFFFFF, 0.0, 0.0, item.heading_rad, 0.0, 0.0,
                                         self.last_gyro)
            self.sent["ATTITUDE"] += ep.send(msg)
        elif isinstance(item, GnssFix):
            lat, lon = self.origin.to_e7(item.x_m, item.y_m)
            from pymavlink.dialects.v20 import common as mavlink2

            ignore = (mavlink2.GPS_INPUT_IGNORE_FLAG_VEL_HORIZ | mavlink2.GPS_INPUT_IGNORE_FLAG_VEL_VERT
                      | mavlink2.GPS_INPUT_IGNORE_FLAG_SPEED_ACCURACY | mavlink2.GPS_INPUT_IGNORE_FLAG_VERTICAL_ACCURACY)
            msg = ep.mav.gps_input_encode(item.t_ns // 1000, 0, ignore, 0, 0, 3, lat, lon, float(self.origin.alt_m),
                                          1.0, 1.0, 0.0, 0.0, 0.0, 0.0, float(self.gnss_sd_m), 0.0, 12, 0)
            self.sent["GPS_INPUT"] += ep.send(msg)


class HilRunner:
    """The real-time loop; `stop()` (from a signal handler or another thread) ends it at the next tick."""

    def __init__(self, cfg: HilConfig, clock: Clock | None = None, duration_s: float | None = None,
                 seed: int | None = None, truth_log: str | None = None) -> None:
        self.cfg = cfg
        self.clock = clock or MonotonicClock()
        self.duration_s = cfg.hil["duration_s"] if duration_s is None else duration_s
        self.sim = build_sim(cfg, seed)
        self.truth_path = cfg.hil["truth_log"] if truth_log is None else truth_log
        self._truth: Any = None
        self.truth_rows = 0
        self._stop = threading.Event()
        self._override: Faults | None = None   # set by control commands; None: the [sim.hil.faults] schedule
        self._override_lock = threading.Lock()
        self._status_requests = 0
        self.overruns = 0
        self.max_lag_ns = 0
        self.status_sent = 0
        self.device: Any = None
        self.nav: NavSender | None = None

    def stop(self) -> None:
        self._stop.set()

    def control(self, line: str) -> str | None:
        """One control command (from --control-stdin); returns an error sentence, or None.

        `fault KEY=VALUE ...` overrides the fault schedule (keys of vessel_io.Faults: thruster_failed,
        thruster_fault_code, azimuth_stuck, azimuth_stuck_reported, sensor_dropout (comma list or none),
        state_loss_pct, latency_ms); `clear` returns to the schedule; `status` prints one JSON line;
        `stop` ends the run.
        """
        words = line.split()
        if not words:
            return None
        cmd, args = words[0], words[1:]
        if cmd == "stop":
            self.stop()
            return None
        if cmd == "clear":
            with self._override_lock:
                self._override = None
            return None
        if cmd == "status":
            with self._override_lock:
                self._status_requests += 1
            return None
        if cmd != "fault":
            return f"unknown control command {cmd!r} (expected fault, clear, status, stop)"
        with self._override_lock:
            base = self._override or self.sim.faults
        changes: dict[str, Any] = {}
        for a in args:
            key, sep, value = a.partition("=")
            try:
                if not sep:
                    raise ValueError("expected KEY=VALUE")
                if key in ("thruster_failed", "azimuth_stuck", "azimuth_stuck_reported"):
                    if value not in ("0", "1", "true", "false", "on", "off"):
                        raise ValueError("expected 0/1, true/false or on/off")
                    changes[key] = value in ("1", "true", "on")
                elif key == "thruster_fault_code":
                    if value not in FAULT_CODES:
                        raise ValueError(f"expected one of {', '.join(FAULT_CODES)}")
                    changes[key] = FAULT_CODES[value]
                elif key == "sensor_dropout":
                    changes[key] = frozenset() if value == "none" else frozenset(value.split(","))
                elif key in ("state_loss_pct", "latency_ms"):
                    changes[key] = float(value)
                else:
                    raise ValueError("unknown key")
            except ValueError as exc:
                return f"fault {a!r}: {exc}"
        try:
            new = replace(base, **changes)
        except ConfigError as exc:
            return f"fault: {exc}"
        with self._override_lock:
            self._override = new
        return None

    def _status_line(self, ts_ns: int) -> str:
        st = self.sim.thruster_status()
        f = self.sim.faults
        return json.dumps({"t_s": round(ts_ns * 1e-9, 3), "x_m": self.sim.x, "y_m": self.sim.y, "psi_rad": self.sim.psi,
                           "u_mps": self.sim.u, "thrust_n": st.thrust_n, "azimuth_rad": st.azimuth_rad,
                           "fault": st.fault.name, "faults": {"thruster_failed": f.thruster_failed,
                                                              "azimuth_stuck": f.azimuth_stuck,
                                                              "sensor_dropout": sorted(f.sensor_dropout),
                                                              "state_loss_pct": f.state_loss_pct,
                                                              "latency_ms": f.latency_ms}})

    def open(self) -> None:
        cfg = self.cfg
        mav = cfg.drivers.mavlink
        kind = cfg.drivers.drivers.thruster
        ep = None
        try:
            if kind == "can":
                self.device = CanThrusterDevice.open(cfg.drivers.can, self.clock)
            elif kind == "mavlink":
                self.device = open_mavlink_thruster_device(
                    cfg.thruster_url, self.clock, cfg.vessel.thruster.max_thrust_n, cfg.drivers.can.command_timeout_ns,
                    mav.thruster_system_id, mav.thruster_component_id, mav.signing_key_file)
            ep = open_endpoint(cfg.nav_url, self.clock, cfg.hil["nav_system_id"], cfg.hil["nav_component_id"],
                               name="hil-nav", signing_key_file=mav.signing_key_file,
                               signing_link_id=mav.signing_link_id)
            if self.truth_path:
                try:
                    self._truth = open(self.truth_path, "w", encoding="utf-8", newline="")  # noqa: SIM115
                except OSError as exc:
                    raise ConfigError(f"truth log {self.truth_path}: cannot write it ({exc.strerror})") from None
                self._truth.write(",".join(TRUTH_COLUMNS) + "\n")
        except BaseException:
            if ep is not None:
                ep.close()
            self.close()
            raise
        gnss = cfg.sim.gnss
        self.nav = NavSender(MavlinkPeer(ep, self.clock), GeoOrigin(mav.origin_lat_deg, mav.origin_lon_deg,
                                                                    mav.origin_alt_m),
                             self.sim.odometry.covariance(), cfg.hil["raw_sensors"],
                             gnss.noise_sd_m if gnss is not None else 0.0)

    def close(self) -> None:
        if self.device is not None:
            self.device.close()
        if self.nav is not None:
            self.nav.peer.ep.close()
        if self._truth is not None:
            self._truth.close()
            self._truth = None

    def _log_truth(self) -> None:
        s = self.sim
        tc, ac, en = s._cmd
        row = (s.t_ns * 1e-9, s.x, s.y, s.psi, s.u, s.v, s.r, s.thrust_n, s.azimuth_rad, s.temperature_c)
        self._truth.write(",".join(f"{v:.9g}" for v in row)
                          + f",{int(s.thruster_fault())},{tc:.6g},{ac:.6g},{int(en)}\n")
        self.truth_rows += 1

    def run(self) -> dict[str, Any]:
        """Run until stop() or the duration; returns the summary counters."""
        clock, sim = self.clock, self.sim
        period = round(1e9 / self.cfg.hil["tick_hz"])
        status_period = round(1e9 / self.cfg.hil["status_hz"])
        t0 = clock.now_ns()
        end = t0 + round(self.duration_s * 1e9) if self.duration_s > 0 else None
        next_tick, next_status, next_log = t0, t0, t0
        log_period = round(1e9 / self.cfg.hil["truth_log_hz"])
        sched = self.cfg.faults
        faults = sched.at(0.0)
        sim.set_faults(faults)
        assert self.nav is not None
        while not self._stop.is_set():
            now = clock.now_ns()
            if end is not None and now >= end:
                break
            ts = now - t0
            with self._override_lock:
                f = self._override if self._override is not None else sched.at(ts * 1e-9)
                n_status, self._status_requests = self._status_requests, 0
            if f != faults:
                faults = sim.set_faults(f)
            for _ in range(n_status):
                print("hil: status " + self._status_line(ts), flush=True)
            dev = self.device
            if dev is not None:
                sp = dev.setpoint()
                sim.command(sp.thrust_n, sp.azimuth_rad, sp.enable, ts)
            for item in sim.poll_outputs(ts):
                self.nav.send(item)
            if dev is not None and now >= next_status:
                st = sim.thruster_status()
                fault = st.fault if st.fault != ThrusterFault.OK else None   # None: the device's watchdog decides
                enabled = False if sim.faults.thruster_failed else None  # None: the device's setpoint
                self.status_sent += dev.send_status(st.thrust_n, st.rpm, st.azimuth_rad, st.temperature_c, fault,
                                                    enabled)
                next_status += status_period
                if next_status <= now:
                    next_status = now + status_period
            if self._truth is not None and now >= next_log:
                self._log_truth()
                next_log += log_period
                if next_log <= now:
                    next_log = now + log_period
            next_tick += period
            lag = clock.now_ns() - next_tick
            if lag > 0:   # late: keep the absolute grid, skip the ticks already missed
                self.overruns += 1
                self.max_lag_ns = max(self.max_lag_ns, lag)
                next_tick += (lag // period + 1) * period
            clock.sleep_until_ns(next_tick)
        return self.summary(clock.now_ns() - t0)

    def summary(self, elapsed_ns: int) -> dict[str, Any]:
        dev = self.device
        st = dev.stats() if dev is not None else None
        return {
            "elapsed_s": round(elapsed_ns * 1e-9, 3),
            "sim_s": round(self.sim.t_ns * 1e-9, 3),
            "steps": self.sim.steps,
            **({k.lower(): v for k, v in self.nav.sent.items()} if self.nav else {}),
            "status": self.status_sent,
            "cmd_rx": st.rx if st else 0,
            "cmd_rejected": dict(st.rejected) if st else {},
            "cmd_timeouts": dev.timeouts if dev is not None else 0,
            "lost": self.sim.lost,
            "truth_rows": self.truth_rows,
            "overruns": self.overruns,
            "max_lag_ms": round(self.max_lag_ns * 1e-6, 3),
            "x_m": round(self.sim.x, 4),
            "y_m": round(self.sim.y, 4),
        }


def cmd_hil(args: argparse.Namespace) -> int:
    cfg = load_hil_config(args.config)
    runner = HilRunner(cfg, duration_s=args.duration, seed=args.seed, truth_log=args.truth_log)

    def on_signal(signum: int, frame: Any) -> None:
        runner.stop()

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGTERM, signal.SIGINT)}  # before opening: no window
    try:
        runner.open()
        if args.control_stdin:
            threading.Thread(target=_read_control, args=(runner,), name="hil-control", daemon=True).start()
        thr = cfg.drivers.drivers.thruster
        where = {"can": f"can:{cfg.drivers.can.interface}:{cfg.drivers.can.channel}",
                 "mavlink": f"mavlink:{cfg.thruster_url}", "none": "none"}[thr]
        print(f"hil: ready nav={cfg.nav_url} thruster={where} step_hz={cfg.hil['step_hz']:g} "
              f"tick_hz={cfg.hil['tick_hz']:g} seed={runner.sim.seed}", flush=True)
        summary = runner.run()
    finally:
        runner.close()
        for s, h in old.items():
            signal.signal(s, h)
    text = " ".join(f"{k}={json.dumps(v, separators=(',', ':')) if isinstance(v, dict) else v}"
                    for k, v in summary.items())
    print("hil: stopped " + text, flush=True)
    return 0


def _read_control(runner: HilRunner) -> None:
    """Feed stdin lines to runner.control until end of input, which stops the run."""
    for line in sys.stdin:
        err = runner.control(line)
        if err:
            print(f"hil: error: {err}", file=sys.stderr, flush=True)
    runner.stop()


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("hil", help="real-time HIL peer: play the vessel's hardware (MAVLink nav out, CAN/MAVLink "
                                   "thruster in) for a running 'riskpilot run'",
                       description="Run the simulated vessel in real time against a running service, over the "
                                   "wires the boat uses (see docs/hil.md).  SIGTERM/SIGINT stop it.")
    p.add_argument("--config", type=path_text, required=True,
                   help="vessel config with [sim], [sim.hil], [drivers], [mavlink], [can]")
    p.add_argument("--duration", type=seconds, default=None, help="seconds to run (default: sim.hil.duration_s; "
                                                                  "0: until stopped)")
    p.add_argument("--seed", type=seed32, default=None, help="seed of waves, sensors and noise (default: sim.seed)")
    p.add_argument("--truth-log", type=path_text, default=None, metavar="FILE",
                   help="write the true state as CSV (default: sim.hil.truth_log)")
    p.add_argument("--control-stdin", action="store_true",
                   help="read control commands from stdin: 'fault KEY=VALUE ...', 'clear', 'status', 'stop' "
                        "(end of input stops the run)")
    p.set_defaults(func=cmd_hil)


def main(argv: list[str] | None = None) -> int:
    """`python -m hil_sim.hil --config FILE`: the same as `riskpilot sim hil`."""
    ap = argparse.ArgumentParser(prog="python -m hil_sim.hil")
    sub = ap.add_subparsers(dest="cmd")
    register(sub)
    args = ap.parse_args(["hil", *(sys.argv[1:] if argv is None else argv)])
    from planner.errors import RiskpilotError

    try:
        return cmd_hil(args)
    except RiskpilotError as exc:
        print(f"hil: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
