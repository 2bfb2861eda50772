"""Self-describing MCAP JSON schemas (with units) generated from frozen message dataclasses; encoders.

A message type is a frozen dataclass whose fields are typed ``int``, ``float``, ``str``, ``bool``,
an ``Enum``, a nested message dataclass, ``tuple[X, ...]`` / ``tuple[X, X]`` of those, or
``X | None``.  Every numeric field carries a unit, taken from the field's metadata
(``field(metadata={"unit": "m", "doc": "..."})``) or from its name suffix (``x_m``,
``heading_rad``, ``t_ns``, ``thrust_n``, ``speed_mps`` ...); a numeric field with neither is a
``SchemaError`` when the schema is built, so no unitless number reaches a log.  Use
``unit="1"`` for a dimensionless quantity or a count.

The unit appears twice in each property: in ``description`` (``"[m] north position"``), which
every JSON-schema viewer shows, and as ``x-unit``, which tools can read.  Non-finite floats
(NaN, ±inf) are not valid JSON, so the encoder writes them as ``null`` and float properties
admit ``null``.

Pure: no I/O.
"""

from __future__ import annotations

import dataclasses
import enum
import json
import math
import operator
import types
import typing
from collections.abc import Callable, Mapping
from typing import Any

SCHEMA_PREFIX = "riskpilot."

# Name suffix -> unit.  Longest suffix wins (``_mps2`` before ``_mps`` before ``_s``).
SUFFIX_UNITS: dict[str, str] = {
    "_m": "m",
    "_m2": "m^2",
    "_km": "km",
    "_rad": "rad",
    "_rad2": "rad^2",
    "_deg": "deg",
    "_radps": "rad/s",
    "_rps": "rad/s",
    "_degps": "deg/s",
    "_mps": "m/s",
    "_mps2": "m/s^2",
    "_ns": "ns",
    "_us": "us",
    "_ms": "ms",
    "_s": "s",
    "_hz": "Hz",
    "_n": "N",
    "_nm": "N*m",
    "_kg": "kg",
    "_w": "W",
    "_v": "V",
    "_a": "A",
    "_pct": "%",
    "_count": "1",
    "_bytes": "B",
    "_c": "degC",
    "_rpm": "rev/min",
    "_seq": "1",
    "_counter": "1",
    "_errors": "1",
    "_index": "1",
}

# Whole names and prefixes with a conventional unit (counters, probabilities).
NAME_UNITS: dict[str, str] = {"seq": "1", "cycle": "1", "count": "1", "rpm": "rev/min"}
PREFIX_UNITS: dict[str, str] = {"p_": "1", "n_": "1"}

UNSPECIFIED = "unspecified"


class SchemaError(TypeError):
    """A message dataclass cannot be turned into a schema (unsupported type, missing unit): a bug."""


def unit_of(f: dataclasses.Field[Any]) -> str | None:
    """The unit of a field: metadata ``unit``, else its name (NAME_UNITS, longest SUFFIX_UNITS, PREFIX_UNITS)."""
    if "unit" in f.metadata:
        return str(f.metadata["unit"])
    if f.name in NAME_UNITS:
        return NAME_UNITS[f.name]
    best = ""
    for suffix in SUFFIX_UNITS:
        if f.name.endswith(suffix) and len(suffix) > len(best):
            best = suffix
    if best:
        return SUFFIX_UNITS[best]
    for prefix, unit in PREFIX_UNITS.items():
        if f.name.startswith(prefix):
            return unit
    return None


def schema_name(cls: type) -> str:
    """The MCAP schema name of a message type: ``riskpilot.<ClassName>`` unless it sets ``SCHEMA_NAME``."""
    return str(getattr(cls, "SCHEMA_NAME", SCHEMA_PREFIX + cls.__name__))


def _doc_line(cls: type) -> str:
    doc = (cls.__doc__ or "").strip()
    # dataclasses synthesise "Name(field: type, ...)" when there is no docstring: not a description.
    if not doc or doc.startswith(cls.__name__ + "("):
        return cls.__name__
    return doc.splitlines()[0].strip()


def _split_optional(tp: Any) -> tuple[Any, bool]:
    origin = typing.get_origin(tp)
    if origin is typing.Union or origin is types.UnionType:
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(args) == 1 and len(typing.get_args(tp)) == 2:
            return args[0], True
        raise SchemaError(f"unions other than X | None are not supported: {tp!r}")
    return tp, False


def _is_numeric(tp: Any) -> bool:
    tp, _ = _split_optional(tp)
    if tp in (int, float):
        return True
    if typing.get_origin(tp) is tuple:
        return any(_is_numeric(a) for a in typing.get_args(tp) if a is not Ellipsis)
    if _is_mapping(tp):
        return _is_numeric(typing.get_args(tp)[1])
    return False


def _is_mapping(tp: Any) -> bool:
    origin = typing.get_origin(tp)
    return origin is not None and isinstance(origin, type) and issubclass(origin, Mapping)


def _type_schema(tp: Any, where: str, strict: bool) -> dict[str, Any]:
    """JSON schema of one type (without description)."""
    inner, optional = _split_optional(tp)
    if inner is bool:
        out: dict[str, Any] = {"type": "boolean"}
    elif inner is int:
        out = {"type": "integer"}
    elif inner is float:
        out = {"type": ["number", "null"]}  # null encodes NaN / inf
    elif inner is str:
        out = {"type": "string"}
    elif isinstance(inner, type) and issubclass(inner, enum.Enum):
        values = [m.value for m in inner]
        kind = "string" if all(isinstance(v, str) for v in values) else "integer"
        out = {"type": kind, "enum": values}
    elif isinstance(inner, type) and dataclasses.is_dataclass(inner):
        out = json_schema(inner, strict=strict, _top=False)
    elif typing.get_origin(inner) is tuple:
        args = typing.get_args(inner)
        if len(args) == 2 and args[1] is Ellipsis:
            out = {"type": "array", "items": _type_schema(args[0], where, strict)}
        elif args and Ellipsis not in args and len(set(args)) == 1:
            n = len(args)
            out = {"type": "array", "items": _type_schema(args[0], where, strict), "minItems": n, "maxItems": n}
        else:
            raise SchemaError(f"{where}: tuples must be tuple[X, ...] or tuple[X, X, ...], got {inner!r}")
    elif _is_mapping(inner):
        key, value = typing.get_args(inner)
        if key is not str:
            raise SchemaError(f"{where}: mappings must have str keys, got {inner!r}")
        out = {"type": "object", "additionalProperties": _type_schema(value, where, strict)}
    else:
        raise SchemaError(f"{where}: unsupported field type {inner!r}")
    if optional:
        out = {"anyOf": [out, {"type": "null"}]}
    return out


def json_schema(cls: type, strict: bool = True, _top: bool = True) -> dict[str, Any]:
    """The JSON schema (draft 2020-12) of a frozen message dataclass, with units and docs per property.

    strict (the default): a numeric field without a unit raises SchemaError.  strict=False marks
    it ``"x-unit": "unspecified"`` instead, visibly, for message types not yet annotated.
    """
    if not (isinstance(cls, type) and dataclasses.is_dataclass(cls)):
        raise SchemaError(f"{cls!r} is not a dataclass")
    params = getattr(cls, "__dataclass_params__", None)
    if params is None or not params.frozen:
        raise SchemaError(f"{cls.__name__} must be a frozen dataclass to be a message")
    hints = typing.get_type_hints(cls)
    props: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        where = f"{cls.__name__}.{f.name}"
        tp = hints[f.name]
        prop = _type_schema(tp, where, strict)
        unit = unit_of(f)
        if unit is None and _is_numeric(tp) and not strict:
            unit = UNSPECIFIED
        elif unit is None and _is_numeric(tp):
            raise SchemaError(
                f"{where} is numeric but has no unit: name it with a unit suffix "
                f"(e.g. {f.name}_m) or give field(metadata={{'unit': ...}}); use '1' for dimensionless"
            )
        doc = str(f.metadata.get("doc", "")).strip()
        parts = ([f"[{unit}]"] if unit is not None else []) + ([doc] if doc else [])
        described: dict[str, Any] = {}
        if parts:
            described["description"] = " ".join(parts)
        if unit is not None:
            described["x-unit"] = unit
        for k, v in prop.items():
            described.setdefault(k, v)  # the field's own description wins over a nested type's
        props[f.name] = described
    out: dict[str, Any] = {}
    if _top:
        out["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    out["title"] = schema_name(cls)
    out["description"] = _doc_line(cls)
    out["type"] = "object"
    out["properties"] = props
    out["required"] = [f.name for f in dataclasses.fields(cls)]
    out["additionalProperties"] = False
    return out


def schema_bytes(cls: type, strict: bool = True) -> bytes:
    """The schema as the bytes registered in MCAP: indented JSON in field order, stable across runs."""
    return json.dumps(json_schema(cls, strict=strict), indent=2, ensure_ascii=False).encode("utf-8") + b"\n"


# --- encoding --------------------------------------------------------------------------------------


def _field_converter(tp: Any) -> Callable[[Any], Any] | None:
    """A function turning a field value into JSON-ready data, or None when json handles it as is."""
    inner, optional = _split_optional(tp)
    conv: Callable[[Any], Any] | None
    if isinstance(inner, type) and issubclass(inner, enum.Enum):
        conv = operator.attrgetter("value")
    elif isinstance(inner, type) and dataclasses.is_dataclass(inner):
        conv = _to_data_fn(inner)
    elif _is_mapping(inner):
        sub_value = _field_converter(typing.get_args(inner)[1])
        if sub_value is None:
            conv = dict
        else:
            value_fn = sub_value

            def conv(v: Any, _f: Callable[[Any], Any] = value_fn) -> Any:
                return {k: _f(x) for k, x in v.items()}

    elif typing.get_origin(inner) is tuple:
        args = typing.get_args(inner)
        sub = _field_converter(args[0]) if args else None
        if sub is None:
            conv = None
        else:
            sub_fn = sub

            def conv(v: Any, _f: Callable[[Any], Any] = sub_fn) -> Any:
                return [_f(x) for x in v]

    else:
        conv = None
    if conv is not None and optional:
        inner_conv = conv

        def conv(v: Any, _f: Callable[[Any], Any] = inner_conv) -> Any:
            return None if v is None else _f(v)

    return conv


def _to_data_fn(cls: type) -> Callable[[Any], dict[str, Any]]:
    """Build obj -> dict with precomputed field names; nested/enums converted, plain fields copied."""
    hints = typing.get_type_hints(cls)
    names = tuple(f.name for f in dataclasses.fields(cls))
    convs = tuple((i, c) for i, n in enumerate(names) if (c := _field_converter(hints[n])) is not None)
    if len(names) == 1:
        one = operator.attrgetter(names[0])

        def get_all(obj: Any) -> tuple[Any, ...]:
            return (one(obj),)

    else:
        get_all = operator.attrgetter(*names)  # type: ignore[assignment]

    if not convs:

        def to_data(obj: Any) -> dict[str, Any]:
            return dict(zip(names, get_all(obj)))

    else:

        def to_data(obj: Any) -> dict[str, Any]:
            values = list(get_all(obj))
            for i, c in convs:
                values[i] = c(values[i])
            return dict(zip(names, values))

    return to_data


def json_safe(v: Any) -> Any:
    """Replace non-finite floats by None, recursively (JSON has no NaN or infinity; the encoder's slow path, taken
    only when one is present; also the command lines' --json output)."""
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, dict):
        return {k: json_safe(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [json_safe(x) for x in v]
    return v


def _default(o: Any) -> Any:
    """json fallback for numpy scalars/arrays and other sequence-likes."""
    tolist = getattr(o, "tolist", None)
    if tolist is not None:
        return tolist()
    raise TypeError(f"cannot encode {type(o).__name__} as JSON")


_STRICT = json.JSONEncoder(separators=(",", ":"), allow_nan=False, check_circular=False, default=_default)


def encode_data(data: Any) -> bytes:
    """Compact JSON bytes of JSON-ready data (dicts, lists, numbers); non-finite floats become null."""
    try:
        return _STRICT.encode(data).encode("utf-8")
    except ValueError:
        return _STRICT.encode(json_safe(_default_deep(data))).encode("utf-8")


def _default_deep(v: Any) -> Any:
    if isinstance(v, dict):
        return {k: _default_deep(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_default_deep(x) for x in v]
    if hasattr(v, "tolist"):
        return _default_deep(v.tolist())
    return v


class Encoder:
    """message dataclass -> compact JSON bytes, with field lists precomputed once per type."""

    def __init__(self, cls: type, strict: bool = True) -> None:
        json_schema(cls, strict=strict)  # validates the type (units, supported fields) up front
        self.cls = cls
        self._to_data = _to_data_fn(cls)

    def to_data(self, msg: Any) -> dict[str, Any]:
        return self._to_data(msg)

    def __call__(self, msg: Any) -> bytes:
        return encode_data(self._to_data(msg))


def encode(msg: Any) -> bytes:
    """Convenience one-shot encoding (builds the Encoder each call; hot paths keep an Encoder)."""
    return Encoder(type(msg))(msg)
