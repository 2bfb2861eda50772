"""Helpers for the recorder tests: read MCAP back with python mcap (JSON decoder), find the npm reader."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mcap.decoder import DecoderFactory
from mcap.reader import make_reader

REPO = Path(__file__).resolve().parents[2]
MCAP_JS = REPO / "tools" / "mcap-js"


class JsonDecoderFactory(DecoderFactory):
    """python mcap has no JSON decoder built in (ECOSYSTEM §3.1)."""

    def decoder_for(self, message_encoding: str, schema: Any) -> Any:
        return json.loads if message_encoding == "json" else None


@dataclass(frozen=True)
class Rec:
    topic: str
    log_time_ns: int
    publish_time_ns: int
    sequence: int
    data: Any
    schema_name: str
    schema_encoding: str


def read_mcap(path: str | Path) -> list[Rec]:
    """All messages of an indexed MCAP file in file order, decoded (uses the summary: fails on a cut file)."""
    with open(path, "rb") as f:
        r = make_reader(f, decoder_factories=[JsonDecoderFactory()])
        r.get_summary()  # raises on a file without a valid summary
        out = []
        for schema, channel, message, decoded in r.iter_decoded_messages(log_time_order=False):
            out.append(
                Rec(
                    channel.topic,
                    message.log_time,
                    message.publish_time,
                    message.sequence,
                    decoded,
                    schema.name if schema else "",
                    schema.encoding if schema else "",
                )
            )
        return out


def read_metadata(path: str | Path) -> dict[str, dict[str, str]]:
    with open(path, "rb") as f:
        return {m.name: dict(m.metadata) for m in make_reader(f).iter_metadata()}
