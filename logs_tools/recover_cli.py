"""`riskpilot log recover BROKEN FIXED`: argparse wiring of logs_tools.recover (the group lives in cli.py)."""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict

from logs_tools.recover import recover


def add_recover_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:  # type: ignore[type-arg]
    """Register `recover BROKEN FIXED [--json] [--force]` on a subparsers object; sets `func` to run_recover."""
    p: argparse.ArgumentParser = subparsers.add_parser(
        "recover",
        help="salvage a truncated MCAP file (power loss, kill -9) into a valid indexed file",
        description=(
            "Copy every complete record (schemas, channels, messages, metadata, attachments) of a "
            "truncated or damaged MCAP file into a new, valid, indexed MCAP file. A chunk cut in the "
            "middle is lost whole."
        ),
    )
    p.add_argument("broken", metavar="BROKEN", help="the truncated .mcap file")
    p.add_argument("fixed", metavar="FIXED", help="where to write the recovered .mcap file")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument("--force", action="store_true", help="overwrite FIXED if it exists (refused otherwise)")
    p.set_defaults(func=run_recover)
    return p


def run_recover(args: argparse.Namespace) -> int:
    """Run the recovery; RecoverError (a RiskpilotError) propagates to the CLI's one-line error handler."""
    report = recover(args.broken, args.fixed, overwrite=args.force)
    if args.json:
        print(json.dumps(asdict(report), indent=2))
    else:
        print(report.summary())
    return 0


def main(argv: list[str] | None = None) -> int:
    """Standalone entry (`python -m logs_tools.recover_cli BROKEN FIXED`) with the same one-line errors."""
    from planner.errors import RiskpilotError

    parser = argparse.ArgumentParser(prog="riskpilot log")
    add_recover_parser(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except RiskpilotError as exc:
        print(f"riskpilot: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
