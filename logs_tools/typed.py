"""Reading a log's records as another software version may have written them, and typed decoders for the hot topics.

`RecordFields` is the one way the log tools read a field of a decoded record (a JSON dict): `need` for a field
without which the record means nothing (its time, a plan event's kind and request id, a cycle's position): when it
is missing, a `LogError` says in one sentence which file, topic and field; `get` for every other field: when it is
missing the record's default stands in (NaN, "", -1: the tools show n/a) and the miss is counted per topic and
field, for the summary to report (`missing_note`).  A record written by this version has every field.

The msgspec decoders decode only the fields the analysis uses (about 3x faster than a dict); `cycle_decoder()` is
None when msgspec is not installed (callers then use dicts and `RecordFields`).  In `CycleLite` the needed fields
have no default (msgspec then refuses the record, and `decode_error` words it like `RecordFields.need`), the
sub-records the summary can do without default to None (counted as missing by the summary).
"""

from __future__ import annotations

import re
from collections import Counter
from collections.abc import Callable, Mapping
from typing import Any

from logs_tools.logfile import LogError

try:
    import msgspec
except ImportError:  # pragma: no cover - depends on the environment
    msgspec = None  # type: ignore[assignment]

_ABSENT = object()


def _missing_sentence(path: object, topic: str, key: str, log_time_ns: int | None) -> str:
    when = "" if log_time_ns is None else f" (log time {log_time_ns} ns)"
    return (f"{path}: a message on {topic}{when} has no field {key!r}, which the log tools need; "
            "the log was written by another software version or is damaged")


class RecordFields:
    """Fields of the decoded records of one log (see the module docstring); `path` names the log in errors."""

    def __init__(self, path: object = "the log") -> None:
        self.path = path
        self.counts: dict[str, Counter[str]] = {}

    def need(self, topic: str, d: Any, key: str, log_time_ns: int | None = None) -> Any:
        """d[key]; LogError naming the file, topic and field when `d` has no such field, it is null, or `d` is not
        an object."""
        v = d.get(key, _ABSENT) if isinstance(d, Mapping) else _ABSENT
        if v is _ABSENT or v is None:          # (null: no value either)
            raise LogError(_missing_sentence(self.path, topic, key, log_time_ns))
        return v

    def get(self, topic: str, d: Any, key: str, default: Any = None) -> Any:
        """d[key], or `default` when `d` has no such field (counted as missing)."""
        v = d.get(key, _ABSENT) if isinstance(d, Mapping) else _ABSENT
        if v is _ABSENT:
            self.count(topic, key)
            return default
        return v

    def count(self, topic: str, key: str, n: int = 1) -> None:
        """Count `n` records of `topic` without `key` (for a reader that checks presence itself)."""
        if n:
            self.counts.setdefault(topic, Counter())[key] += n

    def missing(self) -> dict[str, dict[str, int]]:
        """topic -> field -> records without it (only what was missing)."""
        return {t: dict(sorted(c.items())) for t, c in sorted(self.counts.items()) if c}


def missing_note(missing: Mapping[str, Mapping[str, int]], totals: Mapping[str, int] | None = None) -> str | None:
    """One sentence on the missing fields (RecordFields.missing()), or None when nothing was missing; `totals`
    gives the number of messages per topic."""
    if not missing:
        return None
    parts = []
    for topic, fields in missing.items():
        of = f" (of {totals[topic]} on the topic)" if totals and topic in totals else ""
        parts.append(f"{topic} " + ", ".join(f"{k!r} missing in {n} messages" for k, n in fields.items()) + of)
    return ("records without fields the tools read (a log of another software version?), shown as n/a: "
            + "; ".join(parts))


_MISSING_RE = re.compile(r"Object missing required field `([^`]+)`(?: - at `\$\.([^`]+)`)?")


def decode_error(path: object, topic: str, log_time_ns: int, exc: Exception) -> str:
    """The sentence for a message a typed decoder refused: a missing needed field as `RecordFields.need` says it,
    anything else as not valid JSON or not the record the tools read."""
    m = _MISSING_RE.fullmatch(str(exc))
    if m is not None:
        return _missing_sentence(path, topic, f"{m.group(2)}.{m.group(1)}" if m.group(2) else m.group(1), log_time_ns)
    if msgspec is not None and isinstance(exc, msgspec.ValidationError):
        return (f"{path}: a message on {topic} (log time {log_time_ns} ns) is not the record the log tools read "
                f"({exc}); the log was written by another software version or is damaged")
    return f"{path}: a message on {topic} is not valid JSON (log time {log_time_ns} ns)"


if msgspec is not None:
    F = float | None

    class _State(msgspec.Struct):
        x_m: F = None
        y_m: F = None

    class _Err(msgspec.Struct):
        u_mps: F = None
        v_mps: F = None
        r_radps: F = None
        x_m: F = None
        y_m: F = None
        psi_rad: F = None

    class CycleLite(msgspec.Struct):
        """The ControlCycle fields logs_tools.summary reads: t_ns, cycle and state are needed."""

        t_ns: int
        cycle: int
        state: _State
        mode: str = ""
        plan_id: int = -1
        maneuver_index: int = -1
        error: _Err | None = None
        predicted_mean: _Err | None = None
        predicted_sd: _Err | None = None
        cmd_thrust_n: F = None
        cmd_limited: bool = False
        cmd_sent: bool = True
        cmd_enable: bool = False
        lateness_ns: int = 0
        compute_ns: int = 0

    NO_ERROR = _Err()       # stands in for a sub-record the cycle lacks (every axis None: not recorded)


def cycle_decoder() -> Callable[[bytes], Any] | None:
    if msgspec is None:
        return None
    return msgspec.json.Decoder(CycleLite).decode
