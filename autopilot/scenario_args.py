"""`--start` and `--goal` of the planning and simulation commands: plan or fly a scenario's map from another
start pose or to another goal without writing a new scenario file.

The values are checked against the scenario loader's own [start] / [goal] field tables (units and ranges of
docs/scenario.md), so a value a scenario file would refuse is refused here too, in one sentence naming the
option.  Whether the new start or goal is free of obstacles is the planner's answer (status invalid_start /
invalid_goal), as for a scenario file.
"""

from __future__ import annotations

import argparse
import math
import re
from collections.abc import Sequence
from dataclasses import replace

from autopilot.scenario import GOAL_FIELDS, START_FIELDS, Scenario, goal_of, load_scenario, start_of
from planner.errors import ConfigError
from planner.schema import parse_table

START_FORM = "X_M,Y_M,HEADING_DEG[,U_MPS,V_MPS,R_DEG_S]"
GOAL_FORM = "X_M,Y_M[,RADIUS_M[,HEADING_DEG]]"


NUMBER_LIST_OPTIONS = ("--start", "--goal")
_NUMBER_WORD = re.compile(r"^[-+]?(\d|\.\d)[0-9eE.,+-]*$")   # "-1,2,90", "-1,", "2", "1e-3" (checked later)


def number_lists_joined(argv: Sequence[str]) -> list[str]:
    """argv with each --start / --goal and the words after it up to the next option joined into one
    `--start=...` word.

    argparse takes a word that begins with a minus for an option unless it is a plain negative number
    ("-1" is a value, "-1,2,90" an unknown option), so `--start -1,2,90` would fail with a message about
    missing values; joined, every spelling of docs/scenario.md works: `--start -1,2,90`,
    `--start -1, 2, 90`, `--start -1 2 90`, `--start=-1,2,90`; and a positional may follow (`--goal 3,0
    SCENARIO`: the words at the end of the list that are not numbers are left to the positionals).  Words
    after `--` are left alone."""
    out: list[str] = []
    i = 0
    while i < len(argv):
        word = argv[i]
        i += 1
        if word == "--":
            out += argv[i - 1:]
            break
        if word in NUMBER_LIST_OPTIONS:
            nums = []
            # the words argparse's nargs="+" would take (up to the next option), and number words beginning
            # with a minus, which it would take for options ...
            while i < len(argv) and (not argv[i].startswith("-") or _NUMBER_WORD.match(argv[i])):
                nums.append(argv[i])
                i += 1
            # ... less the words at the end that are not numbers (one at least stays), which are the positionals:
            # `plan --goal 3,0 two-islands` said "the following arguments are required: scenario"
            while len(nums) > 1 and not _NUMBER_WORD.match(nums[-1]):
                nums.pop()
                i -= 1
            if nums:
                word = f"{word}={' '.join(nums)}"
        out.append(word)
    return out


def add_start_goal_options(p: argparse.ArgumentParser) -> None:
    """The numbers go with commas or spaces: `--start 1,2,90`, `--start 1 -2 90`, `--start -1,2,90` (the
    command lines' main joins the words first: number_lists_joined)."""
    p.add_argument("--start", default=None, nargs="+", metavar="V",
                   help=f"start here instead of at the scenario's start: {START_FORM}, i.e. north and east (m), "
                        "heading (deg clockwise from north), optionally surge and sway (m/s) and yaw rate (deg/s); "
                        "default at rest. Commas or spaces")
    p.add_argument("--goal", default=None, nargs="+", metavar="V",
                   help=f"go here instead of to the scenario's goal: {GOAL_FORM}, i.e. north and east (m), "
                        "optionally the goal radius (m; default the scenario's) and the heading to arrive on "
                        "(deg clockwise from north, within the scenario's heading_tol_deg; default any heading)")


def _numbers(option: str, given: str | list[str], form: str, sizes: tuple[int, ...]) -> list[float]:
    words = [w for item in ([given] if isinstance(given, str) else given) for w in item.split()]
    text = " ".join(words)
    parts: list[str] = []
    for word in words:      # "1,2,90", "1 2 90" and "1, 2, 90" alike; an empty item ("1,,90") is an error
        pieces = word.strip().split(",")
        parts += pieces[:-1] if len(pieces) > 1 and pieces[-1] == "" else pieces
    try:
        values = [float(p) for p in parts]
    except ValueError:
        values = []
    if len(values) not in sizes:
        raise ConfigError(f"{option} {text!r}: expected {form}, numbers separated by commas or spaces")
    if not all(math.isfinite(v) for v in values):
        raise ConfigError(f"{option} {text!r}: every number must be finite")
    return values


def with_start_goal(sc: Scenario, start: str | list[str] | None, goal: str | list[str] | None) -> Scenario:
    """`sc` with the start pose (and start velocity: at rest unless given) and/or the goal replaced; each given
    as one text or as the option's words (argparse nargs='+'), the numbers separated by commas or spaces."""
    world, start_nu = sc.world, sc.start_nu
    if start is not None:
        keys = [f.key for f in START_FIELDS]
        values = _numbers("--start", start, START_FORM, (3, 6))
        st = parse_table(dict(zip(keys, values)), START_FIELDS, "--start", "start")
        pose, start_nu = start_of(st)
        world = replace(world, start=pose)
    if goal is not None:
        values = _numbers("--goal", goal, GOAL_FORM, (2, 3, 4))
        if len(values) == 2:
            values.append(world.goal.radius_m)
        gl = parse_table(dict(zip([f.key for f in GOAL_FIELDS], values)), GOAL_FIELDS, "--goal", "goal")
        # no heading given: any; the heading tolerance stays the scenario's
        world = replace(world, goal=replace(goal_of(gl), heading_tol_rad=world.goal.heading_tol_rad))
    if world is sc.world:
        return sc
    return replace(sc, world=world, start_nu=start_nu)


def load_scenario_for(args: argparse.Namespace) -> Scenario:
    """The command's scenario (args.scenario) with its --start / --goal applied."""
    return with_start_goal(load_scenario(args.scenario), getattr(args, "start", None), getattr(args, "goal", None))
