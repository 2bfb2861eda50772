"""Salvage of truncated MCAP files (power loss, kill -9): every complete record into a valid, indexed file.

python mcap has no recovery mode (ECOSYSTEM.md §3.3).  The method: read the broken file as a
stream, record by record, with chunks emitted whole; decompress each chunk on its own so a
damaged chunk is skipped and counted rather than ending the salvage; stop at the first record
that cannot be framed (the cut).  Schemas, channels, messages (with their log/publish times and
sequence numbers), metadata and attachments are written to a new file with a fresh summary and
indexes.  A chunk cut in the middle is lost whole: it is compressed as one unit.
"""

from __future__ import annotations

import contextlib
import os
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import IO

from mcap.exceptions import McapError
from mcap.records import Attachment, Channel, Chunk, DataEnd, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType, Writer

from planner.errors import RiskpilotError

MCAP_MAGIC = b"\x89MCAP0\r\n"


class RecoverError(RiskpilotError):
    """The input cannot be recovered: missing, a directory, empty, or not an MCAP file."""


@dataclass(frozen=True)
class RecoverReport:
    """What was salvaged from `source` into `target`, and what was lost."""

    source: str
    target: str
    messages: int
    chunks: int  # complete chunks read
    bad_chunks: int  # chunks framed correctly but not decodable (skipped)
    bad_chunk_bytes: int  # compressed bytes of those skipped chunks
    schemas: int
    channels: int
    metadata: int
    attachments: int
    input_bytes: int
    salvaged_bytes: int  # bytes of the input up to the end of the last complete record
    lost_bytes: int  # input bytes after that point (the partial chunk, a torn record ...)
    orphan_messages: int  # messages whose channel was never seen (dropped)
    complete: bool  # the input already had a footer: nothing was cut
    stopped_because: str  # why reading stopped ("" when the footer was reached)

    def summary(self) -> str:
        state = "input was complete" if self.complete else f"stopped at byte {self.salvaged_bytes}"
        return (
            f"recovered {self.messages} messages in {self.chunks} chunks, {self.channels} channels, "
            f"{self.schemas} schemas, {self.metadata} metadata, {self.attachments} attachments "
            f"into {self.target}; {state}, {self.lost_bytes} bytes lost"
            + (f", {self.bad_chunks} damaged chunks ({self.bad_chunk_bytes} B) skipped" if self.bad_chunks else "")
        )


def check_mcap_start(path: Path, error: type[RiskpilotError], noun: str) -> int:
    """Size of the file at `path` if it exists, is readable and starts with the MCAP magic; else `error`
    naming it (one sentence).  `noun` names what was expected ("MCAP file", "MCAP log")."""
    if not path.exists():
        raise error(f"{path}: no such file")
    if path.is_dir():
        raise error(f"{path}: is a directory, expected an MCAP file")
    size = path.stat().st_size
    if size == 0:
        raise error(f"{path}: is empty (0 bytes), not an {noun}")
    try:
        with path.open("rb") as f:
            head = f.read(len(MCAP_MAGIC))
    except OSError as exc:
        raise error(f"{path}: cannot be read ({exc.strerror})") from None
    if head != MCAP_MAGIC:
        raise error(f"{path}: is not an MCAP file (it does not start with the MCAP magic bytes)")
    return size


class _Copier:
    """Feeds salvaged records into a new Writer, mapping source schema/channel ids to the new ones."""

    def __init__(self, out: IO[bytes], compression: CompressionType) -> None:
        self.w = Writer(out, compression=compression)
        self.started = False
        self.schemas: dict[int, int] = {}
        self.channels: dict[int, int] = {}
        self.messages = self.metadata = self.attachments = self.orphans = 0

    def start(self, profile: str = "", library: str = "riskpilot-recover") -> None:
        if not self.started:
            self.w.start(profile=profile, library=library)
            self.started = True

    def record(self, rec: object) -> None:
        if isinstance(rec, Header):
            self.start(rec.profile, rec.library)
            return
        self.start()
        if isinstance(rec, Schema):
            if rec.id not in self.schemas:
                self.schemas[rec.id] = self.w.register_schema(rec.name, rec.encoding, rec.data)
        elif isinstance(rec, Channel):
            if rec.id not in self.channels:
                sid = self.schemas.get(rec.schema_id, 0)
                self.channels[rec.id] = self.w.register_channel(rec.topic, rec.message_encoding, sid, dict(rec.metadata))
        elif isinstance(rec, Message):
            cid = self.channels.get(rec.channel_id)
            if cid is None:
                self.orphans += 1
                return
            self.w.add_message(cid, rec.log_time, rec.data, rec.publish_time, rec.sequence)
            self.messages += 1
        elif isinstance(rec, Metadata):
            self.w.add_metadata(rec.name, dict(rec.metadata))
            self.metadata += 1
        elif isinstance(rec, Attachment):
            self.w.add_attachment(rec.create_time, rec.log_time, rec.name, rec.media_type, rec.data)
            self.attachments += 1


def recover(broken_path: str | os.PathLike[str], fixed_path: str | os.PathLike[str],
            overwrite: bool = False) -> RecoverReport:
    """Copy every complete record of `broken_path` into a valid indexed MCAP at `fixed_path` (`_salvage`), and
    report what was salvaged and lost.  RecoverError when the input is not an MCAP file, when `fixed_path` is
    `broken_path`, when `fixed_path` exists and `overwrite` is not given (it may be a good log, or the original
    with the arguments swapped), or when either cannot be opened."""
    src, dst = Path(broken_path), Path(fixed_path)
    size = check_mcap_start(src, RecoverError, "MCAP file")
    existed = dst.exists()
    if existed and os.path.samefile(dst, src):      # the same path, a symbolic or a hard link
        raise RecoverError(f"{dst}: the recovered file must not overwrite the broken one")
    if existed and not overwrite:
        raise RecoverError(f"{dst}: already exists; give a new file name for the recovered log, or --force to "
                           "overwrite it")
    compression = CompressionType.ZSTD
    try:
        fin = src.open("rb")
    except OSError as exc:
        raise RecoverError(f"{exc.filename}: cannot be opened ({exc.strerror})") from None
    try:
        fout = dst.open("wb")
    except OSError as exc:
        fin.close()
        raise RecoverError(f"{exc.filename}: cannot be opened ({exc.strerror})") from None
    try:
        with fin, fout:
            copier = _Copier(fout, compression)
            scan = _salvage(fin, copier, size)
            copier.start()
            copier.w.finish()  # type: ignore[no-untyped-call]
    except OSError as exc:      # a full disk, a file size limit: no half-written log that looks recovered
        if not existed:
            with contextlib.suppress(OSError):
                dst.unlink()
        raise RecoverError(f"{dst}: cannot write the recovered log ({exc.strerror}); the broken file is "
                           "unchanged") from None
    if scan.complete:
        scan.salvaged = size
    return _report(src, dst, size, copier, scan)


@dataclass
class _Scan:
    """How far the stream read of the broken file got."""

    salvaged: int  # input bytes up to the end of the last complete record
    chunks: int = 0
    bad_chunks: int = 0
    bad_chunk_bytes: int = 0
    complete: bool = False  # the footer was reached
    stopped: str = ""  # why reading stopped early ("" at the end of the stream)


def _salvage(fin: IO[bytes], copier: _Copier, size: int) -> _Scan:
    """Read `fin` record by record (chunks whole) into `copier` until the end of the stream or the first record
    that cannot be framed; each chunk is decoded on its own (`_copy_chunk`)."""
    scan = _Scan(salvaged=len(MCAP_MAGIC))
    reader = StreamReader(fin, emit_chunks=True, record_size_limit=size)
    records = reader.records
    while True:
        try:
            rec = next(records)
        except StopIteration:
            break
        except (McapError, ValueError, EOFError, OSError, MemoryError, struct.error) as exc:
            # (struct.error: a record header cut short near the end of the file, from the stream reader)
            scan.stopped = f"{type(exc).__name__} {exc}".strip()
            break
        if isinstance(rec, Chunk):
            _copy_chunk(rec, copier, scan)
        elif isinstance(rec, Footer):
            scan.complete = True
        elif not isinstance(rec, DataEnd):
            copier.record(rec)
        scan.salvaged = fin.tell()
    return scan


def _copy_chunk(rec: Chunk, copier: _Copier, scan: _Scan) -> None:
    """The records of one chunk into `copier`; a chunk that does not decode (CRC, compression) is counted in
    `scan` as damaged and skipped."""
    try:
        inner = breakup_chunk(rec, validate_crc=True)
    except Exception:  # noqa: BLE001 - any decoding failure means this one chunk is damaged
        scan.bad_chunks += 1
        scan.bad_chunk_bytes += len(rec.data)
    else:
        scan.chunks += 1
        for r in inner:
            copier.record(r)


def _report(src: Path, dst: Path, size: int, copier: _Copier, scan: _Scan) -> RecoverReport:
    """The report of a finished salvage from the copier's counts and the scan."""
    return RecoverReport(
        source=str(src),
        target=str(dst),
        messages=copier.messages,
        chunks=scan.chunks,
        bad_chunks=scan.bad_chunks,
        bad_chunk_bytes=scan.bad_chunk_bytes,
        schemas=len(copier.schemas),
        channels=len(copier.channels),
        metadata=copier.metadata,
        attachments=copier.attachments,
        input_bytes=size,
        salvaged_bytes=scan.salvaged,
        lost_bytes=size - scan.salvaged,
        orphan_messages=copier.orphans,
        complete=scan.complete,
        stopped_because=scan.stopped,
    )
