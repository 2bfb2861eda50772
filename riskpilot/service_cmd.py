"""`riskpilot run --config FILE [--scenario S] [--log-dir DIR] [--duration S]`: the onboard service (systemd unit).

The wiring is riskpilot.service; the config reading riskpilot.service_config.  A bad config file,
a log directory that cannot be used or a driver that cannot be opened as configured is one line on
stderr and exit status 2 (riskpilot.cli); a CAN bus that cannot be reached yet is not an error (the
thruster link keeps trying, the loop stays disarmed meanwhile); SIGTERM / SIGINT stop it cleanly with
exit status 0.
"""

from __future__ import annotations

import argparse

from autopilot.arg_types import path_text, positive_seconds


def cmd_run(args: argparse.Namespace) -> int:
    from riskpilot.service import Service
    from riskpilot.service_config import load_service_config

    cfg = load_service_config(args.config, scenario=args.scenario, log_dir=args.log_dir)
    return Service(cfg, duration_s=args.duration).run()


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("run", help="the onboard service: drivers from the config, control loop, planner, MCAP log",
                       description="Run the onboard autopilot (as the systemd unit deploy/riskpilot.service does): "
                                   "open the drivers named in the vessel config, plan in a worker process, fly "
                                   "goals from the ground station, record every cycle to MCAP.  SIGTERM/SIGINT "
                                   "stop it cleanly.  See docs/service.md.")
    p.add_argument("--config", type=path_text, required=True, metavar="FILE",
                   help="vessel config TOML (e.g. deploy/vessel.toml)")
    p.add_argument("--scenario", type=path_text, default=None, metavar="S",
                   help="operating world (obstacles, bounds): scenario file or built-in name; "
                        "overrides [mission] scenario")
    p.add_argument("--log-dir", type=path_text, default=None, metavar="DIR",
                   help="MCAP log directory (default: $LOGS_DIRECTORY, else [logging] dir)")
    p.add_argument("--duration", type=positive_seconds, default=None, metavar="S",
                   help="stop cleanly after this many seconds (default: run until SIGTERM/SIGINT)")
    p.set_defaults(func=cmd_run)
