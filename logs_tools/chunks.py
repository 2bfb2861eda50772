"""A fast reader of the JSON messages in an indexed MCAP file: chunk by chunk, straight from the bytes.

python mcap's `iter_messages` spent most of a one-hour summary (21 s of it, with its log-time heap
merge across chunks and a record object per message); this reads each chunk named by the summary's chunk
indexes, checks its CRC, decompresses it (zstd, lz4 or none) and walks its records with
`struct`, decoding only the Message records of the wanted channels (msgspec's JSON decoder when
installed, else the stdlib's).  Chunks are visited in order of their first log time, so a file
written in log-time order (the recorder's) comes out in log-time order; memory holds one chunk.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import IO, Any

from logs_tools.typed import decode_error
from planner.errors import RiskpilotError

_loads: Callable[[bytes], Any]
try:  # msgspec decodes JSON about twice as fast; optional
    import msgspec

    _loads = msgspec.json.decode
    _DecodeError: tuple[type[Exception], ...] = (msgspec.DecodeError, ValueError)
except ImportError:  # pragma: no cover - depends on the environment
    import json

    _loads = json.loads
    _DecodeError = (ValueError,)

OP_MESSAGE = 0x05
OP_CHUNK = 0x06
_CHUNK_HEAD = struct.Struct("<QQQI")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_REC = struct.Struct("<BQ")
_MSG = struct.Struct("<HIQQ")


class ChunkError(RiskpilotError):
    """A chunk of an otherwise complete file is damaged."""


def _decompress(comp: str, data: bytes, size: int, path: Path) -> bytes:
    if comp == "":
        return data
    if comp == "zstd":
        import zstandard

        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if comp == "lz4":
        import lz4.frame

        out: bytes = lz4.frame.decompress(data)
        return out
    raise ChunkError(f"{path}: uses the compression {comp!r}, which riskpilot log cannot read")


def _hint(path: Path) -> str:
    return f"run `riskpilot log recover {path} FIXED.mcap` to salvage the other chunks"


def iter_json_messages(f: IO[bytes], path: Path, chunk_indexes: Iterable[Any], ids: dict[int, str],
                       decoders: dict[str, Callable[[bytes], Any]] | None = None) -> Iterator[tuple[str, int, Any]]:
    """(topic, log_time_ns, decoded JSON) of the channels in `ids` (channel id -> topic); `decoders`
    overrides the JSON decoder per topic (e.g. a typed msgspec decoder that keeps only some fields)."""
    wanted = set(ids)
    dec = {cid: (decoders or {}).get(topic, _loads) for cid, topic in ids.items()}
    for ci in sorted(chunk_indexes, key=lambda c: (c.message_start_time, c.chunk_start_offset)):
        offsets = ci.message_index_offsets
        if offsets and not (wanted & offsets.keys()):
            continue                                    # no wanted channel in this chunk
        f.seek(ci.chunk_start_offset)
        buf = f.read(ci.chunk_length)
        try:
            op, length = _REC.unpack_from(buf, 0)
            if op != OP_CHUNK:
                raise ValueError("not a chunk record")
            _start, _end, usize, crc = _CHUNK_HEAD.unpack_from(buf, 9)
            p = 9 + _CHUNK_HEAD.size
            (clen,) = _U32.unpack_from(buf, p)
            comp = bytes(buf[p + 4:p + 4 + clen]).decode("ascii")
            p += 4 + clen
            (rlen,) = _U64.unpack_from(buf, p)
            data = _decompress(comp, buf[p + 8:p + 8 + rlen], usize, path)
        except (struct.error, ValueError, UnicodeDecodeError, Exception) as exc:
            if isinstance(exc, ChunkError):
                raise
            raise ChunkError(f"{path}: the chunk at byte {ci.chunk_start_offset} is damaged "
                             f"({type(exc).__name__}); {_hint(path)}") from None
        if crc and zlib.crc32(data) != crc:
            raise ChunkError(f"{path}: the chunk at byte {ci.chunk_start_offset} fails its CRC check; {_hint(path)}")
        q, n = 0, len(data)
        while q + 9 <= n:
            op, ln = _REC.unpack_from(data, q)
            body = q + 9
            if op == OP_MESSAGE:
                cid, _seq, log_time, _pub = _MSG.unpack_from(data, body)
                topic = ids.get(cid)
                if topic is not None:
                    try:
                        obj = dec[cid](data[body + _MSG.size:body + ln])
                    except _DecodeError as exc:
                        raise ChunkError(decode_error(path, topic, log_time, exc)) from None
                    yield topic, log_time, obj
            q = body + ln
