"""argparse value types of every command line (planner, service, simulator, log tools, demo): a meaningless value is a
usage error naming the option, before anything runs.  Here because every command package may import
autopilot (ARCHITECTURE.md's dependency rule); no I/O."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable


def whole(minimum: int, maximum: int | None = None) -> Callable[[str], int]:
    """A whole number >= `minimum` (and <= `maximum` when given)."""
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
        if v < minimum:
            raise argparse.ArgumentTypeError(f"must be at least {minimum}, got {v}")
        if maximum is not None and v > maximum:
            raise argparse.ArgumentTypeError(f"must be at most {maximum}, got {v}")
        return v
    return parse


def finite(what: str, unit: str, minimum: float, strict: bool, maximum: float | None = None) -> Callable[[str], float]:
    """A finite number > `minimum` (`strict`) or >= `minimum` (and <= `maximum` when given): a `what` (noun) in
    `unit`."""
    relation = ">" if strict else ">="

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a {what} in {unit}, got {text!r}") from None
        if not (math.isfinite(v) and (v > minimum if strict else v >= minimum)):
            raise argparse.ArgumentTypeError(f"must be a finite {what} {relation} {minimum:g} {unit}, got {text}")
        if maximum is not None and v > maximum:
            raise argparse.ArgumentTypeError(f"must be at most {maximum:g} {unit}, got {text}")
        return v
    return parse


positive_int = whole(1)
seed = whole(0)                                           # random seeds: 0 and up
seed32 = whole(0, 2**32 - 1)                              # seeds the simulator's config also takes (sim.seed)
# Durations become nanosecond deadlines (int(s * 1e9) on int64 clocks): a finite float above ~1.8e299 s overflows
# that conversion, and anything above ~9.2e9 s the int64; 1e9 s (about 31 years) is longer than any mission.
MAX_SECONDS = 1e9
positive_seconds = finite("duration", "s", 0.0, strict=True, maximum=MAX_SECONDS)
seconds = finite("duration", "s", 0.0, strict=False, maximum=MAX_SECONDS)     # 0 allowed (e.g. 'until stopped')
metres = finite("distance", "m", 0.0, strict=False)


def path_text(text: str) -> str:
    """A file or directory path: not empty (an empty one would quietly mean the working directory, or be taken
    as not given)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("must not be empty (give a path)")
    return text
