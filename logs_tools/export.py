"""`riskpilot log export`: records of chosen topics flattened to CSV, one file per topic, streamed.

Columns come from the channel's JSON schema (so every row has the same columns, in schema order,
whatever the first message holds): `log_time_ns` first, then each field, nested objects dotted
(`state.x_m`), fixed-length arrays indexed (`pair.0`, `pair.1`).  Variable-length arrays (plan
maneuvers, reference, envelope, covariance) and maps (rejected-by-reason counters) go into one
cell as JSON text.  JSON null (a NaN in the log) is an empty cell.  Header names carry the unit
from the schema: `state.x_m [m]`.  Without a JSON schema the first message sets the columns.
Topics whose messages are not JSON (CDR, protobuf, ...) are skipped and named, never exported as 0 rows.
"""

from __future__ import annotations

import contextlib
import csv
import json
import os
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from autopilot.output_dir import prepare_output_dir
from logs_tools.logfile import LogError, LogFile
from logs_tools.progress import Progress
from planner.errors import RiskpilotError

Column = tuple[str, tuple[Any, ...], bool, str]      # name, path, as_json, unit


def _is_object(s: dict[str, Any]) -> bool:
    t = s.get("type")
    return t == "object" or (isinstance(t, list) and "object" in t)


def columns_from_schema(schema: dict[str, Any], prefix: str = "", path: tuple[Any, ...] = ()) -> list[Column]:
    out: list[Column] = []
    for name, prop in schema.get("properties", {}).items():
        full, p = prefix + name, (*path, name)
        unit = str(prop.get("x-unit", ""))
        if _is_object(prop) and "properties" in prop:
            out += columns_from_schema(prop, full + ".", p)
        elif (prop.get("type") == "array" and prop.get("minItems") is not None
              and prop.get("minItems") == prop.get("maxItems") and not _is_object(prop.get("items", {}))):
            out += [(f"{full}.{i}", (*p, i), False, unit) for i in range(int(prop["minItems"]))]
        elif prop.get("type") == "array" or _is_object(prop):
            out.append((full, p, True, unit))
        else:
            out.append((full, p, False, unit))
    return out


def columns_from_message(d: Any, prefix: str = "", path: tuple[Any, ...] = ()) -> list[Column]:
    out: list[Column] = []
    for k, v in d.items():
        if isinstance(v, dict):
            out += columns_from_message(v, prefix + k + ".", (*path, k))
        elif isinstance(v, list):
            out.append((prefix + k, (*path, k), True, ""))
        else:
            out.append((prefix + k, (*path, k), False, ""))
    return out


def _get(d: Any, path: tuple[Any, ...]) -> Any:
    for p in path:
        if isinstance(p, int):
            if not isinstance(d, list) or p >= len(d):
                return None
        elif not isinstance(d, dict):
            return None
        d = d[p] if isinstance(p, int) else d.get(p)
    return d


def _cell(v: Any, as_json: bool) -> Any:
    if v is None:
        return ""
    if as_json:
        return json.dumps(v, separators=(",", ":"))
    if isinstance(v, bool):
        return int(v)
    return v


def file_name(topic: str) -> str:
    """The plain file name of a topic: `/riskpilot/cycle` -> `riskpilot_cycle.csv` (see `file_names`)."""
    return (topic.strip("/").replace("/", "_") or "root") + ".csv"


def file_names(topics: Iterable[str]) -> dict[str, str]:
    """A file name for every topic of a log, unique and deterministic: topics are taken in sorted order, the
    first to claim a plain name (`file_name`) gets it, a later one whose plain name is taken (`/a/b` and `/a_b`
    are both `a_b.csv`; names are compared case-folded, for case-insensitive file systems) gets the first free
    `<name>_2.csv`, `<name>_3.csv`, ...  Computed over all the log's topics, so a topic's file does not depend on
    which others are exported with it."""
    out: dict[str, str] = {}
    taken: set[str] = set()
    for t in sorted(set(topics)):
        stem = file_name(t).removesuffix(".csv")
        name, k = f"{stem}.csv", 1
        while name.casefold() in taken:
            k += 1
            name = f"{stem}_{k}.csv"
        taken.add(name.casefold())
        out[t] = name
    return out


def skipped_sentence(topic: str, encoding: str) -> str:
    """What `log export` says of a topic it does not export (its messages are not JSON)."""
    enc = f"{encoding}-encoded" if encoding else "of no named message encoding"
    return f"{topic}: skipped, its messages are {enc}, not JSON (export writes JSON-encoded topics only)"


@dataclass
class Exported:
    """What `export_csv` did: (topic, file, rows) of each exported topic, (topic, message encoding) of each topic
    skipped because its messages are not JSON."""

    written: list[tuple[str, Path, int]] = field(default_factory=list)
    skipped: list[tuple[str, str]] = field(default_factory=list)


def export_csv(log: LogFile, topics: list[str], out: Path, progress: bool = False) -> Exported:
    """Write DIR/<topic>.csv for each JSON topic of `topics` ('all': every topic; file names from `file_names`).
    A topic whose messages are not JSON (CDR, protobuf, ...) is skipped and listed in `skipped`; when that leaves
    nothing to export, a LogError says so."""
    have = log.topics()
    names = file_names(have)
    asked = sorted(have) if topics == ["all"] else list(dict.fromkeys(topics))
    missing = [t for t in asked if t not in have]
    if missing:
        raise LogError(f"{log.path}: has no topic {', '.join(missing)} (topics: {', '.join(sorted(have))})")
    enc = log.message_encodings()
    res = Exported(skipped=[(t, enc[t]) for t in asked if enc[t] != "json"])
    wanted = [t for t in asked if enc[t] == "json"]
    if not wanted:
        raise LogError(f"{log.path}: nothing to export, " + "; ".join(skipped_sentence(t, e) for t, e in res.skipped))
    created = prepare_output_dir(out, str(out), "one CSV file per topic is written into it", LogError)
    cols: dict[str, list[Column]] = {}
    for t in wanted:
        sch = log.schema_json(t)
        if sch is not None and "properties" in sch:
            cols[t] = columns_from_schema(sch)
    # each CSV is written to a temporary file beside its final one and renamed into place only when the whole log
    # has been read: a damaged log (a chunk failing its CRC check half-way) leaves an earlier export untouched
    files: dict[str, Any] = {}
    temps: dict[str, Path] = {}
    writers: dict[str, Any] = {}
    rows: dict[str, int] = dict.fromkeys(wanted, 0)
    prog = Progress(log.message_count(wanted), "export", Progress.wanted(progress))
    done = False
    try:
        for t in wanted:
            temps[t], files[t] = _open_temp(out, names[t])
            writers[t] = csv.writer(files[t])
        for i, (t, log_time, d) in enumerate(_read(log, wanted)):
            if i & 1023 == 0:
                prog.update(i)
            c = cols.get(t)
            if c is None:
                c = cols[t] = columns_from_message(d) if isinstance(d, dict) else [("value", (), True, "")]
            if rows[t] == 0:
                writers[t].writerow(["log_time_ns"] + [f"{n} [{u}]" if u else n for n, _p, _j, u in c])
            writers[t].writerow([log_time] + [_cell(_get(d, p), j) for _n, p, j, _u in c])
            rows[t] += 1
        for t in wanted:
            if rows[t] == 0 and t in cols:
                writers[t].writerow(["log_time_ns"] + [f"{n} [{u}]" if u else n for n, _p, _j, u in cols[t]])
        for f in files.values():
            f.close()
        for t in wanted:
            os.replace(temps[t], out / names[t])
        done = True
    except OSError as exc:
        raise LogError(f"{out}: cannot write the CSV files ({exc.strerror}); no file in it was replaced by a "
                       "partial one") from None
    except RiskpilotError as exc:       # the log is damaged part-way (logs_tools.chunks.ChunkError, LogError)
        raise LogError(f"{exc}; export wrote no CSV file (the files already in {out} are unchanged)") from None
    finally:
        for f in files.values():
            f.close()
        prog.done()
        if not done:
            for tmp in temps.values():
                with contextlib.suppress(OSError):
                    tmp.unlink()
            if created:
                with contextlib.suppress(OSError):
                    out.rmdir()         # only when empty: nothing exported, no directory left behind
    res.written = [(t, out / names[t], rows[t]) for t in wanted]
    return res


def _read(log: LogFile, topics: list[str]) -> Iterator[tuple[str, int, Any]]:
    """log.messages(topics), an OSError reading the log (EIO, a file on a dropped network share) a LogError that says
    reading failed: the export's `except OSError` is about writing the CSV files."""
    it = iter(log.messages(topics))
    while True:
        try:
            item = next(it)
        except StopIteration:
            return
        except OSError as exc:
            raise LogError(f"{log.path}: cannot read the log ({exc.strerror or exc})") from None
        yield item


def _open_temp(out: Path, name: str) -> tuple[Path, IO[str]]:
    """A new hidden file `.<name>.<pid>[.k].part` in `out` (created exclusively, with the permissions a plain
    open gives), open for the CSV writer."""
    for k in range(1000):
        tmp = out / f".{name}.{os.getpid()}{'' if k == 0 else f'.{k}'}.part"
        try:
            return tmp, tmp.open("x", newline="", encoding="utf-8")
        except FileExistsError:
            continue
    raise LogError(f"{out}: cannot create a temporary file for {name} (1000 names taken)")
