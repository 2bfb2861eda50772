"""Declarative field specs (unit, range, doc) and the validation of one TOML table against them. Pure."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from planner.errors import ConfigError


@dataclass(frozen=True)
class Field:
    """One config field: name, unit, valid range (floats/ints) or choices (str), and a one-line doc."""

    key: str
    unit: str
    doc: str
    kind: type = float
    lo: float = -math.inf
    hi: float = math.inf
    choices: tuple[str, ...] = ()
    default: Any = None  # None: required

    def describe_range(self) -> str:
        if self.kind is str:
            return " | ".join(repr(c) for c in self.choices) if self.choices else "text"
        if self.kind is bool:
            return "true | false"
        if self.kind is int:
            lo = "-inf" if self.lo == -math.inf else f"{int(self.lo)}"
            hi = "inf" if self.hi == math.inf else f"{int(self.hi)}"
            return f"[{lo}, {hi}]"
        lo = "-inf" if self.lo == -math.inf else f"{self.lo:g}"
        hi = "inf" if self.hi == math.inf else f"{self.hi:g}"
        return f"[{lo}, {hi}]"


def parse_table(
    table: Any, fields: Sequence[Field], source: str, section: str, partial: bool = False
) -> dict[str, Any]:
    """Validate `table` (one TOML table) against `fields`; return the values by key.

    Unknown keys, missing keys (fields without a default, unless `partial`), wrong types and
    out-of-range values raise ConfigError naming `source` (the file) and `section.key`.
    """
    if not isinstance(table, Mapping):
        raise ConfigError(f"{source}: [{section}] must be a table, got {type(table).__name__}")
    known = {f.key: f for f in fields}
    for key in table:
        if key not in known:
            raise ConfigError(
                f"{source}: unknown key '{section}.{key}' (expected one of: {', '.join(sorted(known))})"
            )
    out: dict[str, Any] = {}
    for f in fields:
        where = f"{source}: '{section}.{f.key}'"
        if f.key not in table:
            if partial:
                continue
            if f.default is None:
                raise ConfigError(f"{where} is missing ({f.doc}; unit {f.unit}, range {f.describe_range()})")
            out[f.key] = f.default
            continue
        value = table[f.key]
        if f.kind is bool:
            if not isinstance(value, bool):
                raise ConfigError(f"{where} must be true or false, got {value!r}")
        elif f.kind is str:
            if not isinstance(value, str):
                raise ConfigError(f"{where} must be a string, got {value!r}")
            if f.choices and value not in f.choices:
                raise ConfigError(f"{where} must be one of {f.describe_range()}, got {value!r}")
        elif f.kind is int:
            if isinstance(value, bool) or not isinstance(value, int):
                raise ConfigError(f"{where} must be an integer ({f.unit}), got {value!r}")
            if not (f.lo <= value <= f.hi):
                raise ConfigError(f"{where} = {value} is out of range {f.describe_range()} {f.unit}")
        else:
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ConfigError(f"{where} must be a number ({f.unit}), got {value!r}")
            value = float(value)
            if not math.isfinite(value) or not (f.lo <= value <= f.hi):
                raise ConfigError(f"{where} = {value:g} is out of range {f.describe_range()} {f.unit}")
        out[f.key] = value
    return out


def toml_literal(value: object) -> str:
    """A value as it is written in TOML (for generated references)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_literal(v) for v in value) + "]"
    return str(value)


def md_cell(text: str) -> str:
    """One markdown table cell: pipes escaped, no line breaks."""
    return text.replace("|", "\\|").replace("\n", " ")


def reference_table(fields: Sequence[Field]) -> list[str]:
    """Markdown table of config fields (key, unit, range, default, meaning): the one format of every
    generated config reference in docs/."""
    lines = ["| key | unit | range | default | meaning |", "|---|---|---|---|---|"]
    for f in fields:
        rng = "array of [start, end]" if f.kind is list else f.describe_range()
        default = "required" if f.default is None else f"`{toml_literal(f.default)}`"
        lines.append(f"| `{f.key}` | {md_cell(f.unit)} | {md_cell(rng)} | {default} | {md_cell(f.doc)} |")
    return lines
