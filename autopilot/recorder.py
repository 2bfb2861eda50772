"""MCAP recorder for the control loop: non-blocking write(), one named writer thread, fsync, rotation.

Threads: exactly one, ``riskpilot-recorder``, created by ``start()`` and joined by ``close()``.
It owns the ``mcap.writer.Writer`` and the file and polls the queue every ``poll_period_ns``; the
control thread only appends ``(topic, log_time_ns, message)`` to a bounded deque (no lock, no
wake-up; a full queue is a counted drop, never a wait).  Encoding (JSON, see
``autopilot.schemas``), compression (zstd chunks),
``Writer.flush()`` + ``os.fsync`` about once per ``flush_period_ns`` of the injected clock, file
rotation and error handling all happen on the writer thread, so a ``kill -9`` loses at most about
one flush period and a full disk (ENOSPC, EIO, ...) stops logging with ``state == FAILED`` and a
reason in ``health()``; nothing is ever raised into the control thread except programming
errors (an unregistered topic).

Log time always comes from the injected clock (or the caller's ``log_time_ns``).

Files: a directory gives ``<prefix>_0000.mcap``, ``<prefix>_0001.mcap`` ... (continuing after the
highest index already there, so a restarted service never overwrites the file of the crashed
run); a ``.mcap`` path gives exactly that file, or ``<stem>_0000.mcap`` ... when rotation is on.
Each rotated file gets every registered schema and channel and all metadata again, so each file
stands alone.
"""

from __future__ import annotations

import collections
import enum
import errno
import json
import logging
import os
import threading
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from mcap.writer import CompressionType

from autopilot import foxglove
from autopilot.clock import Clock
from autopilot.mcap_files import LogTopic, McapFileSeries
from autopilot.schemas import Encoder, encode_data, schema_bytes, schema_name
from planner.errors import RiskpilotError

log = logging.getLogger(__name__)

THREAD_NAME = "riskpilot-recorder"
STATUS_TOPIC = "/riskpilot/recorder"
LIBRARY = "riskpilot-recorder"


class RecorderError(RiskpilotError):
    """The recorder cannot be set up as asked (a log file exists and overwrite was not requested)."""


class RecorderState(enum.StrEnum):
    IDLE = "idle"
    RECORDING = "recording"
    FAILED = "failed"
    CLOSED = "closed"


@dataclass(frozen=True)
class RecorderStatus:
    """Recorder health, logged by the writer thread at each flush so drops are visible in the file itself."""

    t_ns: int
    written_count: int = field(metadata={"unit": "1", "doc": "messages handed to the MCAP writer so far"})
    dropped_full_count: int = field(metadata={"unit": "1", "doc": "write() calls refused: queue full"})
    dropped_failed_count: int = field(metadata={"unit": "1", "doc": "write() calls refused: logging stopped"})
    encode_error_count: int = field(metadata={"unit": "1", "doc": "messages that could not be encoded"})
    queue_depth_count: int = field(metadata={"unit": "1", "doc": "messages waiting in the queue"})
    file_index_count: int = field(metadata={"unit": "1", "doc": "index of the current file in the rotation"})
    bytes_written_bytes: int = field(metadata={"doc": "bytes written to all files so far"})


@dataclass(frozen=True)
class RecorderHealth:
    """A snapshot the loop can read at any time (cheap; no locks)."""

    state: RecorderState
    written: int
    dropped_full: int
    dropped_failed: int
    encode_errors: int
    write_errors: int
    queued: int
    flushes: int
    bytes_written: int
    files: tuple[str, ...]
    error: str

    @property
    def dropped(self) -> int:
        return self.dropped_full + self.dropped_failed


def _metadata_strings(data: Mapping[str, Any]) -> dict[str, str]:
    return {str(k): v if isinstance(v, str) else json.dumps(v, sort_keys=True, default=str) for k, v in data.items()}


def _describe(exc: BaseException, path: str) -> str:
    if isinstance(exc, OSError) and exc.errno is not None:
        name = errno.errorcode.get(exc.errno, str(exc.errno))
        return f"{name}: {exc.strerror} while writing {path}"
    return f"{type(exc).__name__}: {exc} while writing {path}"


class Recorder:
    """Records registered topics to MCAP without ever blocking or raising into the caller's thread.

    ``lossless=True`` is for lockstep simulation only, where the loop outruns the disk and there is
    no deadline to miss: write() then waits (up to 5 s) for queue space instead of dropping.
    Never set it on the vessel.

    Use: ``rec = Recorder(dir, clock)``; ``rec.register("/cycle", ControlCycle)``;
    ``rec.add_metadata(...)``; ``rec.start()``; each cycle ``rec.write("/cycle", msg)``;
    read ``rec.health()`` for the loop's health checks; ``rec.close()`` at shutdown.
    """

    def __init__(
        self,
        path_or_dir: str | os.PathLike[str],
        clock: Clock,
        *,
        chunk_size: int = 256 * 1024,
        compression: CompressionType = CompressionType.ZSTD,
        flush_period_ns: int = 1_000_000_000,
        queue_size: int = 1024,
        rotate_bytes: int | None = None,
        rotate_ns: int | None = None,
        prefix: str = "riskpilot",
        overwrite: bool = False,
        status_topic: str | None = STATUS_TOPIC,
        opener: Callable[[str], IO[bytes]] | None = None,
        library: str = LIBRARY,
        lossless: bool = False,
        poll_period_ns: int = 20_000_000,
    ) -> None:
        self._target = Path(path_or_dir)
        self._clock = clock
        self._flush_period_ns = int(flush_period_ns)
        self._rotate_bytes = rotate_bytes
        self._rotate_ns = rotate_ns
        self._overwrite = overwrite
        self._lossless = lossless
        self._files = McapFileSeries(
            self._target,
            prefix=prefix,
            rotating=rotate_bytes is not None or rotate_ns is not None,
            overwrite=overwrite,
            chunk_size=int(chunk_size),
            compression=compression,
            library=library,
            opener=opener,
        )
        # A deque, not queue.Queue: append/popleft need no lock and wake nobody, so write() costs
        # about a microsecond and the writer (which polls every poll_period_ns) never contends for
        # the GIL right after each write.  The bound is checked before the append.
        self._q: collections.deque[tuple[Any, ...]] = collections.deque()
        self._queue_size = int(queue_size)
        self._poll_s = poll_period_ns / 1e9
        self._topics: dict[str, LogTopic] = {}
        self._stop = threading.Event()
        self._nap = threading.Event()  # never set: a GIL-releasing 1 ms pause for lossless mode
        self._wake = threading.Event()
        self._thread: threading.Thread | None = None
        self._state = RecorderState.IDLE
        self._error = ""
        # control-side counters (written only by producers)
        self._dropped_full = 0
        self._dropped_failed = 0
        # writer-side state (touched only by the writer thread once started)
        self._written = 0
        self._discarded = 0  # queued before logging stopped, thrown away after
        self._encode_errors = 0
        self._write_errors = 0
        self._flushes = 0
        self._metadata: list[tuple[str, dict[str, str]]] = []
        self._unflushed = 0
        self._last_flush_ns = 0
        self._status_topic = status_topic
        if status_topic is not None:
            self.register(status_topic, RecorderStatus)

    # --- setup (control thread, before or after start) ------------------------------------------

    def register(
        self,
        topic: str,
        message_type: type,
        metadata: Mapping[str, str] | None = None,
        strict_units: bool = True,
    ) -> None:
        """Declare a topic carrying one frozen message dataclass; its JSON schema is generated here.

        strict_units=False accepts numeric fields without a unit (marked "unspecified" in the schema).
        """
        enc = Encoder(message_type, strict=strict_units)
        schema = schema_bytes(message_type, strict=strict_units)
        self._add_topic(LogTopic(topic, schema_name(message_type), schema, enc, metadata or {}))

    def register_foxglove(self, topic: str, schema: str) -> None:
        """Declare a topic carrying dicts of a Foxglove well-known schema (see autopilot.foxglove)."""
        self._add_topic(LogTopic(topic, schema, foxglove.schema_bytes(schema), encode_data, {}))

    def _add_topic(self, t: LogTopic) -> None:
        old = self._topics.get(t.name)
        if old is not None and old.schema != t.schema:
            raise ValueError(f"topic {t.name!r} is already registered with schema {old.schema_name}")
        self._topics = {**self._topics, t.name: t}  # copy-on-write: the writer thread may be iterating

    def add_metadata(self, name: str, data: Mapping[str, Any]) -> None:
        """Add an MCAP metadata record (non-str values JSON-encoded); repeated in every rotated file."""
        self._enqueue(("meta", name, _metadata_strings(data)))

    def add_config(self, config: Mapping[str, Any], software_version: str, name: str = "riskpilot.config") -> str:
        """Record the resolved config, its sha256 and the software version as metadata; returns the hash."""
        import hashlib

        text = json.dumps(config, sort_keys=True, separators=(",", ":"), default=str)
        digest = hashlib.sha256(text.encode("utf-8")).hexdigest()
        self.add_metadata(name, {"config_json": text, "config_sha256": digest, "software_version": software_version})
        return digest

    def add_attachment(self, name: str, media_type: str, data: bytes, log_time_ns: int | None = None) -> None:
        """Attach a file (e.g. the scenario or config text) to the log."""
        t = self._clock.now_ns() if log_time_ns is None else int(log_time_ns)
        self._enqueue(("att", name, media_type, bytes(data), t))

    def start(self) -> None:
        """Start the writer thread ``riskpilot-recorder``; the first file is opened on that thread."""
        if self._thread is not None:
            raise RuntimeError("Recorder.start() called twice")
        self._files.scan_first_index()
        if self._files.single_file and self._target.exists() and not self._overwrite:
            raise RecorderError(f"log file {self._target} already exists (pass overwrite=True or choose another path)")
        self._state = RecorderState.RECORDING
        self._last_flush_ns = self._clock.now_ns()
        self._thread = threading.Thread(target=self._run, name=THREAD_NAME, daemon=True)
        self._thread.start()

    def close(self, timeout_s: float = 10.0) -> RecorderHealth:
        """Drain the queue, finish the file (indexes, summary), fsync and join the writer thread."""
        self._stop.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
            if self._thread.is_alive():
                self._fail(f"writer thread did not finish within {timeout_s:g} s")
        if self._state is not RecorderState.FAILED:
            self._state = RecorderState.CLOSED
        return self.health()

    def __enter__(self) -> Recorder:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- the control thread's hot path ------------------------------------------------------------

    def write(self, topic: str, msg: Any, log_time_ns: int | None = None) -> bool:
        """Queue one message; never blocks. Returns False (and counts a drop) when it cannot be recorded."""
        t = self._topics.get(topic)
        if t is None:
            raise KeyError(f"topic {topic!r} is not registered with the recorder")
        if self._state is not RecorderState.RECORDING:
            self._dropped_failed += 1
            return False
        if log_time_ns is None:
            log_time_ns = self._clock.now_ns()
        q = self._q
        if len(q) >= self._queue_size and not (self._lossless and self._wait_for_room()):
            self._dropped_full += 1
            return False
        q.append(("msg", t, log_time_ns, msg))
        return True

    def _wait_for_room(self) -> bool:
        """lossless mode only (lockstep sims): wait up to 5 s for the writer to make room."""
        self._wake.set()
        for _ in range(5000):
            if len(self._q) < self._queue_size or self._state is not RecorderState.RECORDING:
                break
            self._nap.wait(0.001)
        return len(self._q) < self._queue_size

    @property
    def state(self) -> RecorderState:
        return self._state

    def health(self) -> RecorderHealth:
        return RecorderHealth(
            state=self._state,
            written=self._written,
            dropped_full=self._dropped_full,
            dropped_failed=self._dropped_failed + self._discarded,
            encode_errors=self._encode_errors,
            write_errors=self._write_errors,
            queued=len(self._q),
            flushes=self._flushes,
            bytes_written=self._files.bytes_written,
            files=tuple(self._files.paths),
            error=self._error,
        )

    def _enqueue(self, item: tuple[Any, ...]) -> None:
        if self._state in (RecorderState.FAILED, RecorderState.CLOSED):
            self._dropped_failed += 1
            return
        if len(self._q) >= self._queue_size:
            self._dropped_full += 1
        else:
            self._q.append(item)

    # --- the writer thread --------------------------------------------------------------------------

    def _run(self) -> None:
        try:
            self._files.open_next(self._topics.values(), self._metadata)
            q = self._q
            while True:
                stopping = self._stop.is_set()
                for _ in range(256):  # drain what is there, bounded so flushes stay on time
                    try:
                        item = q.popleft()
                    except IndexError:
                        break
                    self._handle(item)
                if (
                    self._state is RecorderState.RECORDING
                    and self._unflushed
                    and self._clock.now_ns() - self._last_flush_ns >= self._flush_period_ns
                ):
                    self._guarded(self._flush)
                if stopping and not q:
                    break
                if not q:
                    self._wake.wait(self._poll_s)  # close() (and lossless writers) wake it at once
                    self._wake.clear()
            if self._state is RecorderState.RECORDING:
                self._guarded(self._finish)
        except BaseException as exc:  # the writer must never die silently
            self._io_error(exc)

    def _guarded(self, step: Callable[[], None]) -> None:
        try:
            step()
        except OSError as exc:
            self._io_error(exc)

    def _io_error(self, exc: BaseException) -> None:
        self._write_errors += 1
        self._fail(_describe(exc, self._files.current))
        self._files.abandon()

    def _handle(self, item: tuple[Any, ...]) -> None:
        if self._state is not RecorderState.RECORDING:
            self._discarded += 1
            return
        kind = item[0]
        if kind == "msg":
            self._guarded(lambda: self._write_message(item[1], item[2], item[3]))
        elif kind == "meta":
            self._metadata.append((item[1], item[2]))
            self._guarded(lambda: self._files.add_metadata(item[1], item[2]))
        elif kind == "att":
            self._guarded(lambda: self._files.add_attachment(item[1], item[2], item[3], item[4]))

    def _write_message(self, topic: LogTopic, log_time_ns: int, msg: Any) -> None:
        try:
            data = topic.encode(msg)
        except (TypeError, ValueError, AttributeError) as exc:
            self._encode_errors += 1
            self._error = f"cannot encode a message on {topic.name}: {exc}"
            return
        files = self._files
        if (
            self._rotate_ns is not None
            and files.file_start_ns is not None
            and log_time_ns - files.file_start_ns >= self._rotate_ns
        ):
            self._rotate()
        pub = getattr(msg, "t_ns", log_time_ns)
        if not isinstance(pub, int) or pub < 0:
            pub = log_time_ns
        files.add_message(topic, log_time_ns, pub, data)
        self._written += 1
        self._unflushed += 1
        if self._rotate_bytes is not None and files.current_bytes >= self._rotate_bytes:
            self._rotate()

    def _rotate(self) -> None:
        self._finish()
        self._files.open_next(self._topics.values(), self._metadata)

    def _finish(self) -> None:
        self._files.finish()
        self._flushes += 1
        self._unflushed = 0

    def _flush(self) -> None:
        if self._status_topic is not None:
            self._write_message(self._topics[self._status_topic], self._clock.now_ns(), self._status())
        self._files.flush_and_sync()
        self._flushes += 1
        self._unflushed = 0
        self._last_flush_ns = self._clock.now_ns()
        if self._dropped_full:
            log.warning("recorder: %d messages dropped so far (queue full)", self._dropped_full)

    def _status(self) -> RecorderStatus:
        h = self.health()
        return RecorderStatus(
            t_ns=max(self._clock.now_ns(), 0),
            written_count=h.written,
            dropped_full_count=h.dropped_full,
            dropped_failed_count=h.dropped_failed,
            encode_error_count=h.encode_errors,
            queue_depth_count=h.queued,
            file_index_count=len(h.files) - 1,
            bytes_written_bytes=h.bytes_written,
        )

    def _fail(self, reason: str) -> None:
        if self._state is not RecorderState.FAILED:
            log.error("recorder: logging stopped: %s", reason)
        self._error = reason
        self._state = RecorderState.FAILED
