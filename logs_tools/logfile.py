"""Opening a riskpilot MCAP log for analysis: checks with one-line errors, streaming JSON messages, metadata.

`LogFile(path)` refuses, with a `LogError` naming the file, anything that is not a complete MCAP
file: missing, a directory, empty, foreign (no MCAP magic), or truncated / damaged (no footer or
an unreadable summary), for which it suggests `riskpilot log recover`.  Messages are streamed
chunk by chunk (`messages()`), decoded with `json.loads` (python mcap has no JSON decoder
factory), so memory does not grow with the length of the log.

What the analysis needs beyond the loop's topics is read from metadata and attachments:
`riskpilot.config` (Recorder.add_config: the resolved vessel config, hence the vessel model and the
[loop] rate) and the world (obstacles, bounds, goal) from metadata `riskpilot.world` (see
`logs_tools.world_meta`) or a scenario TOML attachment.
"""

from __future__ import annotations

import json
import os
import struct
import tomllib
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.summary import Summary

from autopilot.loop_config import LoopConfig, loop_config_from_dict
from logs_tools.recover import MCAP_MAGIC, check_mcap_start
from planner.errors import ConfigError, RiskpilotError
from planner.vessel import VesselConfig
from planner.world import World

CONFIG_METADATA = "riskpilot.config"

# What python mcap's reader raises on damaged bytes: its own errors, and those of decoding the fields of a
# corrupt record (UnicodeDecodeError is a ValueError; struct.error for a short field).
READ_ERRORS = (McapError, ValueError, EOFError, KeyError, struct.error)


class LogError(RiskpilotError):
    """A log cannot be analysed: missing, foreign, empty, truncated or damaged (one clear sentence)."""


def _recover_hint(path: Path) -> str:
    return f"run `riskpilot log recover {path} FIXED.mcap` and analyse FIXED.mcap"


def check_mcap(path: Path) -> int:
    """Size of a complete MCAP file at `path`; LogError (naming it) for anything else."""
    size = check_mcap_start(path, LogError, "MCAP log")
    try:
        with path.open("rb") as f:
            f.seek(max(0, size - len(MCAP_MAGIC)))
            tail = f.read(len(MCAP_MAGIC))
    except OSError as exc:
        raise LogError(f"{path}: cannot be read ({exc.strerror})") from None
    if size < 2 * len(MCAP_MAGIC) + 1 or tail != MCAP_MAGIC:
        raise LogError(f"{path}: is truncated (no MCAP footer, the writer did not finish); {_recover_hint(path)}")
    return size


class LogFile:
    """One complete MCAP log, opened for streaming analysis (a context manager)."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self.size = check_mcap(self.path)
        self._f = self.path.open("rb")
        try:
            self._reader = make_reader(self._f)
            summary = self._reader.get_summary()
        except READ_ERRORS as exc:
            self._f.close()
            raise LogError(f"{self.path}: is damaged (its summary cannot be read: {type(exc).__name__}); "
                           f"{_recover_hint(self.path)}") from None
        if summary is None:
            self._f.close()
            raise LogError(f"{self.path}: has no summary section; {_recover_hint(self.path)}")
        self.summary: Summary = summary
        self._meta: dict[str, dict[str, str]] | None = None

    def close(self) -> None:
        self._f.close()

    def __enter__(self) -> LogFile:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- what is in it ------------------------------------------------------------------------
    def topics(self) -> dict[str, str]:
        """topic -> schema name."""
        s = self.summary
        out = {}
        for ch in s.channels.values():
            sch = s.schemas.get(ch.schema_id)
            out[ch.topic] = sch.name if sch is not None else ""
        return out

    def message_encodings(self) -> dict[str, str]:
        """topic -> the message encoding of its channels ("json" when any channel of the topic is JSON: the only
        encoding `messages()` decodes; else e.g. "cdr", "protobuf", "ros1", or "" when the channel names none)."""
        out: dict[str, str] = {}
        for ch in self.summary.channels.values():
            if out.get(ch.topic) != "json":
                out[ch.topic] = ch.message_encoding
        return out

    def topics_with_schema(self, suffix: str) -> list[str]:
        return sorted(t for t, name in self.topics().items() if name.endswith(suffix))

    def schema_json(self, topic: str) -> dict[str, Any] | None:
        s = self.summary
        for ch in s.channels.values():
            if ch.topic == topic:
                sch = s.schemas.get(ch.schema_id)
                if sch is not None and sch.encoding == "jsonschema":
                    try:
                        out: dict[str, Any] | None = json.loads(sch.data)
                        return out
                    except ValueError:
                        return None
        return None

    def message_count(self, topics: Iterable[str] | None = None) -> int:
        st = self.summary.statistics
        if st is None:
            return 0
        if topics is None:
            return int(st.message_count)
        wanted = set(topics)
        ids = {cid for cid, ch in self.summary.channels.items() if ch.topic in wanted}
        return int(sum(n for cid, n in st.channel_message_counts.items() if cid in ids))

    def time_range_ns(self) -> tuple[int, int] | None:
        st = self.summary.statistics
        if st is None or st.message_count == 0:
            return None
        return int(st.message_start_time), int(st.message_end_time)

    def messages(self, topics: Iterable[str] | None = None,
                 decoders: dict[str, Callable[[bytes], Any]] | None = None) -> Iterator[tuple[str, int, Any]]:
        """(topic, log_time_ns, decoded JSON) in file order (chunks by start time; the recorder writes in
        log-time order); non-JSON channels are skipped.  Chunked files go through `logs_tools.chunks`
        (much faster than mcap's reader, see there); others through mcap's reader."""
        from logs_tools.chunks import iter_json_messages

        tlist = None if topics is None else list(topics)
        if self.summary.chunk_indexes:
            wanted = None if tlist is None else set(tlist)
            ids = {cid: ch.topic for cid, ch in self.summary.channels.items()
                   if ch.message_encoding == "json" and (wanted is None or ch.topic in wanted)}
            yield from iter_json_messages(self._f, self.path, self.summary.chunk_indexes, ids, decoders)
            return
        decoders = decoders or {}
        try:
            for _schema, channel, msg in self._reader.iter_messages(topics=tlist, log_time_order=False):
                if channel.message_encoding != "json":
                    continue
                try:
                    obj = decoders.get(channel.topic, json.loads)(msg.data)
                except ValueError as exc:
                    from logs_tools.typed import decode_error

                    raise LogError(decode_error(self.path, channel.topic, msg.log_time, exc)) from None
                yield channel.topic, msg.log_time, obj
        except READ_ERRORS as exc:
            raise LogError(f"{self.path}: is damaged ({type(exc).__name__} while reading messages); "
                           f"{_recover_hint(self.path)}") from None

    def metadata(self) -> dict[str, dict[str, str]]:
        """Metadata records by name (the last one of a name wins)."""
        if self._meta is None:
            out: dict[str, dict[str, str]] = {}
            try:
                for m in self._reader.iter_metadata():
                    out[m.name] = dict(m.metadata)
            except READ_ERRORS as exc:
                raise LogError(f"{self.path}: its metadata cannot be read ({type(exc).__name__}); "
                               f"{_recover_hint(self.path)}") from None
            self._meta = out
        return self._meta

    def attachments(self) -> Iterator[tuple[str, str, bytes]]:
        try:
            for a in self._reader.iter_attachments():
                yield a.name, a.media_type, bytes(a.data)
        except READ_ERRORS as exc:
            raise LogError(f"{self.path}: its attachments cannot be read ({type(exc).__name__}); "
                           f"{_recover_hint(self.path)}") from None

    # --- what the analysis needs from the metadata ----------------------------------------------
    def config(self) -> dict[str, Any] | None:
        meta = self.metadata().get(CONFIG_METADATA)
        if meta is None or "config_json" not in meta:
            return None
        try:
            cfg = json.loads(meta["config_json"])
        except ValueError:
            raise LogError(f"{self.path}: metadata {CONFIG_METADATA}.config_json is not valid JSON") from None
        return cfg if isinstance(cfg, dict) else None

    def software_version(self) -> str:
        return self.metadata().get(CONFIG_METADATA, {}).get("software_version", "")

    def vessel_with_source(self) -> tuple[VesselConfig | None, str]:
        """(vessel model, where it came from).  The recorded config is either a vessel config itself (sections
        hull, model, ...) or holds one under 'vessel' as plain data (dataclasses.asdict of the VesselConfig: the
        service's resolved config, ServiceConfig.resolved, and the lockstep simulator's record), which is the
        vessel config's own tables.  (None, "") without a config."""
        from autopilot.config import SERVICE_SECTIONS
        from planner.vessel import vessel_from_dict

        cfg = self.config()
        if cfg is None:
            return None, ""
        where = f"{self.path}:{CONFIG_METADATA}"
        nested = cfg.get("vessel")
        try:
            if isinstance(nested, dict):
                return vessel_from_dict(nested, f"{where} vessel"), f"metadata {CONFIG_METADATA} (vessel)"
            return vessel_from_dict(cfg, where, SERVICE_SECTIONS), f"metadata {CONFIG_METADATA}"
        except ConfigError as exc:
            raise LogError(f"{self.path}: the recorded vessel config is not usable ({exc})") from None

    def loop_config(self) -> LoopConfig | None:
        cfg = self.config()
        if cfg is None or not isinstance(cfg.get("loop"), dict):
            return None
        try:
            return loop_config_from_dict(cfg["loop"], f"{self.path}:{CONFIG_METADATA}")
        except ConfigError:
            return None

    def world(self) -> tuple[World | None, str]:
        """(world, where it came from) from metadata riskpilot.world or a scenario attachment."""
        from logs_tools.world_meta import WORLD_METADATA, world_from_metadata

        meta = self.metadata().get(WORLD_METADATA)
        if meta is not None:
            return world_from_metadata(meta, f"{self.path}:{WORLD_METADATA}"), f"metadata {WORLD_METADATA}"
        for name, media, data in self.attachments():
            if not (name.endswith(".toml") or "toml" in media):
                continue
            try:
                from autopilot.scenario import scenario_from_dict

                sc = scenario_from_dict(tomllib.loads(data.decode("utf-8")), f"{self.path}:{name}")
            except (ConfigError, ValueError, UnicodeDecodeError):
                continue  # another TOML (the vessel config, ...)
            return sc.world, f"attachment {name}"
        return None, ""


def open_log(path: str | os.PathLike[str]) -> LogFile:
    return LogFile(path)
