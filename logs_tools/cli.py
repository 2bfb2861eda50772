"""`riskpilot log ...`: post-mission tools on MCAP logs (summary, plot, report, calibrate, replay, export, recover).

`register(subparsers)` adds the `log` group to the `riskpilot` console script; `main()` is
`python -m logs_tools`.  Implementations are imported only when their subcommand runs, so
`log summary` never loads matplotlib.  User errors are `RiskpilotError`s (LogError for bad or
foreign files): one line on stderr, exit status 2, no traceback.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from autopilot.arg_types import metres, positive_int, whole
from logs_tools.recover_cli import add_recover_parser
from planner.errors import RiskpilotError


def _progress_flag(p: argparse.ArgumentParser) -> None:
    p.add_argument("--progress", action="store_true", help="show progress on stderr even when it is not a terminal")


def _scenario_world(ref: str | None) -> Any:
    if ref is None:
        return None
    from autopilot.scenario import load_scenario

    return load_scenario(ref).world


def _dump(obj: Any) -> str:
    return json.dumps(obj, indent=2, allow_nan=False, default=str)


# --- commands ----------------------------------------------------------------------------------
def run_summary(args: argparse.Namespace) -> int:
    from logs_tools.logfile import LogFile
    from logs_tools.progress import Progress
    from logs_tools.summary import summarise
    from logs_tools.summary_text import format_summary

    with LogFile(args.file) as log:
        prog = Progress(0, "summary", Progress.wanted(args.progress))
        s = summarise(log, near_miss_m=args.near_miss_m, world=_scenario_world(args.scenario), progress=prog,
                      scenario=args.scenario)
    print(_dump(s) if args.json else format_summary(s))
    return 0


def run_plot(args: argparse.Namespace) -> int:
    from logs_tools.logfile import LogFile
    from logs_tools.plots import plot_all
    from logs_tools.summary import log_world
    from logs_tools.typed import RecordFields, missing_note

    with LogFile(args.file) as log:
        fields = RecordFields(log.path)
        scenario_world = _scenario_world(args.scenario)
        paths = plot_all(log, Path(args.out), world=scenario_world, progress=args.progress, fields=fields)
        missing = fields.missing()
        notes = [log_world(log, scenario_world, args.scenario)[2],
                 missing_note(missing, {t: log.message_count([t]) for t in missing})]
    for p in paths:
        print(p)
    for note in notes:                  # (stdout is the list of files)
        if note:
            print(f"riskpilot: note: {args.file}: {note}", file=sys.stderr)
    return 0


def run_report(args: argparse.Namespace) -> int:
    from logs_tools.logfile import LogFile
    from logs_tools.report import write_report

    with LogFile(args.file) as log:
        out = write_report(log, Path(args.out), world=_scenario_world(args.scenario), progress=args.progress,
                           near_miss_m=args.near_miss_m, scenario=args.scenario)
    print(out)
    return 0


def run_calibrate(args: argparse.Namespace) -> int:
    from logs_tools.calibrate import calibrate, format_calibration

    seen: dict[Path, tuple[int, str]] = {}
    for k, f in enumerate(args.files, 1):   # (a shell glob and a name, or two spellings of one path: counted twice)
        j, g = seen.setdefault(Path(f).resolve(), (k, f))
        if j != k:
            raise RiskpilotError(f"{f}: this log is given twice, as {g!r} (file {j}) and as {f!r} (file {k}); each "
                                 "log counts once")
    res = calibrate([Path(f) for f in args.files], world=_scenario_world(args.scenario), progress=args.progress,
                    scenario=args.scenario)
    print(_dump(res) if args.json else format_calibration(res))
    return 0


def run_replay(args: argparse.Namespace) -> int:
    from logs_tools.logfile import LogFile
    from logs_tools.replay import format_replay, replay

    with LogFile(args.file) as log:
        res = replay(log, scenario=args.scenario, max_expansions=args.max_expansions, progress=args.progress,
                     limit=args.limit)
    print(_dump(res) if args.json else format_replay(res))
    return 0 if res["all_same_plan"] or not args.strict else 1


def run_export(args: argparse.Namespace) -> int:
    from logs_tools.export import export_csv, skipped_sentence
    from logs_tools.logfile import LogFile

    with LogFile(args.file) as log:
        res = export_csv(log, args.topics, Path(args.out), progress=args.progress)
    for topic, path, rows in res.written:
        print(f"{topic} -> {path} ({rows} rows)")
    for topic, enc in res.skipped:
        print(skipped_sentence(topic, enc))
    return 0


# --- wiring --------------------------------------------------------------------------------------
def add_log_commands(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("summary", help="what happened in one mission: distance, goal, clearance, plans, "
                                       "tracking error, band shares, modes, failsafes, loop health, links")
    p.add_argument("file", metavar="FILE.mcap")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--scenario", help="scenario (file or built-in name) for a log that records no world (a world "
                                       "the log records is always used)")
    p.add_argument("--near-miss-m", type=metres, default=0.1, help="hull clearance below which a pass is a near miss")
    _progress_flag(p)
    p.set_defaults(func=run_summary)

    p = sub.add_parser("plot", help="PNG plots: Fig. 6 map view, tracking error vs predicted sd, thruster, loop timing")
    p.add_argument("file", metavar="FILE.mcap")
    p.add_argument("-o", "--out", required=True, metavar="DIR", help="directory for the PNG files")
    p.add_argument("--scenario", help="scenario for a log that records no world (a recorded world is always used)")
    _progress_flag(p)
    p.set_defaults(func=run_plot)

    p = sub.add_parser("report", help="one self-contained HTML page: the summary and the plots")
    p.add_argument("file", metavar="FILE.mcap")
    p.add_argument("-o", "--out", required=True, metavar="REPORT.html")
    p.add_argument("--scenario", help="scenario for a log that records no world (a recorded world is always used)")
    p.add_argument("--near-miss-m", type=metres, default=0.1, help="hull clearance below which a pass is a near miss")
    _progress_flag(p)
    p.set_defaults(func=run_report)

    p = sub.add_parser("calibrate", help="reliability of the predictions over one or many logs: normalised-error "
                                         "coverage and quantiles, predicted P(hit) against observed collisions")
    p.add_argument("files", nargs="+", metavar="FILE.mcap")
    p.add_argument("--json", action="store_true")
    p.add_argument("--scenario", help="scenario for the logs that record no world (for the collision check; a "
                                        "recorded world is always used)")
    _progress_flag(p)
    p.set_defaults(func=run_calibrate)

    p = sub.add_parser("replay", help="re-run the planner on each logged plan request; same decision or why not")
    p.add_argument("file", metavar="FILE.mcap")
    p.add_argument("--scenario", help="scenario for a log that records no world (its world) or no vessel "
                                        "config (its vessel); what the log records is always used")
    p.add_argument("--max-expansions", type=positive_int, default=20000, help="expansion budget of each replayed search")
    p.add_argument("--limit", type=whole(0), default=0, help="replay at most this many requests (0: all)")
    p.add_argument("--strict", action="store_true", help="exit 1 when any replayed plan differs (status or code)")
    p.add_argument("--json", action="store_true")
    _progress_flag(p)
    p.set_defaults(func=run_replay)

    p = sub.add_parser("export", help="flatten records of some topics to CSV (nested fields dotted), one file per topic")
    p.add_argument("file", metavar="FILE.mcap")
    p.add_argument("--topics", nargs="+", required=True, metavar="TOPIC", help="topics to export ('all': every one)")
    p.add_argument("--format", choices=["csv"], default="csv")
    p.add_argument("-o", "--out", default=".", metavar="DIR")
    _progress_flag(p)
    p.set_defaults(func=run_export)

    add_recover_parser(sub)


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add `log` with its subcommands to the riskpilot console script."""
    p = subparsers.add_parser("log", help="post-mission analysis of MCAP logs",
                              description="Post-mission analysis of riskpilot MCAP logs.")
    sub = p.add_subparsers(dest="log_command", metavar="SUBCOMMAND")
    sub.required = True
    add_log_commands(sub)


def main(argv: Sequence[str] | None = None) -> int:
    """`python -m logs_tools SUBCOMMAND ...` with the console script's error handling."""
    parser = argparse.ArgumentParser(prog="python -m logs_tools",
                                     description="Post-mission analysis of riskpilot MCAP logs.")
    sub = parser.add_subparsers(dest="log_command", metavar="SUBCOMMAND")
    sub.required = True
    add_log_commands(sub)
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except RiskpilotError as exc:
        print(f"riskpilot: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("riskpilot: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0
