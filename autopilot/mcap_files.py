"""The series of MCAP files of one recording: naming, opening, channels, rotation, sync. Writer thread only.

Used by ``autopilot.recorder``; nothing here is thread-safe or meant for the control thread.
OSError from the file system propagates to the caller (the recorder turns it into its FAILED
state).
"""

from __future__ import annotations

import contextlib
import os
import re
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from mcap.writer import CompressionType, Writer


@dataclass(frozen=True)
class LogTopic:
    """A registered topic: its schema (name + jsonschema bytes) and the encoder of its messages."""

    name: str
    schema_name: str
    schema: bytes
    encode: Callable[[Any], bytes]
    metadata: Mapping[str, str]


class CountingFile:
    """The data file as the mcap Writer sees it: counts bytes written, keeps fileno for fsync."""

    def __init__(self, raw: IO[bytes]) -> None:
        self._raw = raw
        self.count = 0

    def write(self, data: bytes) -> int:
        n = self._raw.write(data)
        self.count += len(data)
        return n if n is not None else len(data)

    def tell(self) -> int:
        return self.count

    def flush(self) -> None:
        self._raw.flush()

    def sync(self) -> None:
        self._raw.flush()
        try:
            fd = self._raw.fileno()
        except (AttributeError, OSError, ValueError):
            return
        os.fsync(fd)

    def close(self) -> None:
        self._raw.close()


class McapFileSeries:
    """``<dir>/<prefix>_NNNN.mcap`` files (or one exact ``.mcap`` path), each complete on its own."""

    def __init__(
        self,
        target: Path,
        *,
        prefix: str,
        rotating: bool,
        overwrite: bool,
        chunk_size: int,
        compression: CompressionType,
        library: str,
        opener: Callable[[str], IO[bytes]] | None = None,
    ) -> None:
        self._target = target
        self._prefix = prefix
        self._rotating = rotating
        self._overwrite = overwrite
        self._chunk_size = chunk_size
        self._compression = compression
        self._library = library
        self._opener = opener
        self.paths: list[str] = []
        self.bytes_closed = 0
        self.file_start_ns: int | None = None  # log time of the current file's first message
        self._next_index = 0
        self._writer: Writer | None = None
        self._file: CountingFile | None = None
        self._channels: dict[str, int] = {}
        self._sequence: dict[str, int] = {}

    # --- naming ---------------------------------------------------------------------------------

    @property
    def single_file(self) -> bool:
        return not self._rotating and self._target.suffix == ".mcap"

    def _stem_dir(self) -> tuple[Path, str]:
        if self._target.suffix == ".mcap":
            return self._target.parent, self._target.stem
        return self._target, self._prefix

    def scan_first_index(self) -> None:
        """Continue after the highest index already on disk (a restarted service never overwrites)."""
        directory, stem = self._stem_dir()
        pattern = re.compile(re.escape(stem) + r"_(\d{4,})\.mcap$")
        try:
            names = os.listdir(directory)
        except OSError:
            names = []
        found = [int(m.group(1)) for n in names if (m := pattern.match(n))]
        self._next_index = max(found) + 1 if found else 0

    def _path_for(self, index: int) -> str:
        if self.single_file:
            return str(self._target)
        directory, stem = self._stem_dir()
        return str(directory / f"{stem}_{index:04d}.mcap")

    # --- the current file -----------------------------------------------------------------------

    @property
    def current(self) -> str:
        return self.paths[-1] if self.paths else str(self._target)

    @property
    def is_open(self) -> bool:
        return self._writer is not None

    @property
    def bytes_written(self) -> int:
        f = self._file
        return self.bytes_closed + (f.count if f is not None else 0)

    @property
    def current_bytes(self) -> int:
        return self._file.count if self._file is not None else 0

    def open_next(self, topics: Iterable[LogTopic], metadata: Iterable[tuple[str, dict[str, str]]]) -> None:
        """Open the next file and write every known schema, channel and metadata record into it."""
        path = self._path_for(self._next_index)
        self._next_index += 1
        if self._opener is not None:
            raw = self._opener(path)
        else:
            os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
            mode = "wb" if (self._overwrite and self.single_file) else "xb"
            raw = open(path, mode)  # noqa: SIM115 - owned here until finish()/abandon()
        self.paths.append(path)
        self._file = CountingFile(raw)
        w = Writer(self._file, chunk_size=self._chunk_size, compression=self._compression)  # type: ignore[arg-type]
        w.start(profile="", library=self._library)
        self._writer = w
        self._channels = {}
        self.file_start_ns = None
        for t in topics:
            self._register(w, t)
        for name, data in metadata:
            w.add_metadata(name, data)

    def _register(self, w: Writer, t: LogTopic) -> int:
        sid = w.register_schema(t.schema_name, "jsonschema", t.schema)
        cid = w.register_channel(t.name, "json", sid, dict(t.metadata))
        self._channels[t.name] = cid
        return cid

    def _w(self) -> Writer:
        if self._writer is None:
            raise OSError(f"no open log file ({self.current})")
        return self._writer

    def add_message(self, topic: LogTopic, log_time_ns: int, publish_time_ns: int, data: bytes) -> None:
        w = self._w()
        cid = self._channels.get(topic.name)
        if cid is None:
            cid = self._register(w, topic)
        seq = self._sequence.get(topic.name, 0)
        self._sequence[topic.name] = seq + 1
        w.add_message(cid, log_time_ns, data, publish_time_ns, seq)
        if self.file_start_ns is None:
            self.file_start_ns = log_time_ns

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self._w().add_metadata(name, data)

    def add_attachment(self, name: str, media_type: str, data: bytes, log_time_ns: int) -> None:
        self._w().add_attachment(log_time_ns, log_time_ns, name, media_type, data)

    def flush_and_sync(self) -> None:
        """Close the open chunk, write it out and fsync: what is on disk now survives a kill -9."""
        self._w().flush()  # type: ignore[no-untyped-call]
        assert self._file is not None
        self._file.sync()

    def finish(self) -> None:
        """Write the summary and indexes, fsync and close the current file."""
        w, f = self._writer, self._file
        if w is None or f is None:
            return
        w.finish()  # type: ignore[no-untyped-call]
        f.sync()
        f.close()
        self.bytes_closed += f.count
        self._writer, self._file = None, None

    def abandon(self) -> None:
        """After an I/O error: drop the writer, close the file without a summary (recover salvages it)."""
        f = self._file
        self._writer = None
        if f is not None:
            self.bytes_closed += f.count
            self._file = None
            with contextlib.suppress(OSError):
                f.close()
