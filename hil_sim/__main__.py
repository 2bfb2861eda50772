"""python -m hil_sim: the simulator's commands (montecarlo, sim ...)."""

import argparse
import sys

from autopilot.scenario_args import number_lists_joined
from hil_sim.cli import register
from planner.errors import RiskpilotError


def main() -> int:
    parser = argparse.ArgumentParser(prog="python -m hil_sim")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    register(sub)
    args = parser.parse_args(number_lists_joined(sys.argv[1:]))
    try:
        return int(args.func(args) or 0)
    except RiskpilotError as exc:
        print(f"hil_sim: error: {exc}", file=sys.stderr)
        return 2


sys.exit(main())
