"""The `riskpilot` console script: gathers each package's subcommands; user errors become one line."""

from __future__ import annotations

import argparse
import errno
import sys
from collections.abc import Sequence

from planner.errors import RiskpilotError


def build_parser() -> argparse.ArgumentParser:
    from riskpilot import __version__, commands

    parser = argparse.ArgumentParser(
        prog="riskpilot",
        description="Risk-aware autopilot for a small underactuated surface vessel (Greytak & Hover, CDC 2009).",
    )
    parser.add_argument("--version", action="version", version=f"riskpilot {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    commands.register_all(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    from autopilot.blas_threads import limit_blas_threads

    limit_blas_threads(1)  # 6x6..13x13 linear algebra: BLAS threads only contend (autopilot/blas_threads.py)
    from autopilot.scenario_args import number_lists_joined

    parser = build_parser()
    args = parser.parse_args(number_lists_joined(sys.argv[1:] if argv is None else argv))
    try:
        rc = args.func(args)
    except RiskpilotError as exc:
        print(f"riskpilot: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("riskpilot: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0
    except OSError as exc:
        if exc.errno not in (errno.ENOSPC, errno.EFBIG, errno.EDQUOT):
            raise
        # (e.g. standard output on a full disk: a user's situation, not a bug)
        print(f"riskpilot: error: cannot write the output ({exc.strerror})", file=sys.stderr)
        return 2
    return int(rc or 0)


if __name__ == "__main__":   # python -m riskpilot.cli, as python -m riskpilot
    sys.exit(main())
