"""Schema generation from message dataclasses: golden file, units, type mapping, encoder output."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import pytest
from hypothesis import given
from hypothesis import strategies as st
from recorder_samples import GOLDEN, SampleCycle, SampleMode, WideCycle, sample_cycle, wide_cycle

from autopilot.schemas import Encoder, SchemaError, encode_data, json_schema, schema_bytes, unit_of


def test_sample_schema_matches_pinned_golden_file():
    golden = (GOLDEN / "SampleCycle.schema.json").read_bytes()
    assert schema_bytes(SampleCycle) == golden, (
        "generated schema differs from tests/recorder/golden/SampleCycle.schema.json; if the change "
        "is intended, regenerate with `python tests/recorder/recorder_samples.py` and review the diff"
    )


def test_every_numeric_property_carries_its_unit_in_description_and_x_unit():
    s = json_schema(SampleCycle)
    p = s["properties"]
    assert p["t_ns"]["x-unit"] == "ns" and p["t_ns"]["description"].startswith("[ns]")
    assert p["speed_mps"]["x-unit"] == "m/s"
    assert p["thrust_n"]["x-unit"] == "N"
    assert p["azimuth_rad"]["x-unit"] == "rad"
    assert p["cycle"]["x-unit"] == "1"
    assert p["covariance_m2"]["x-unit"] == "m^2"
    assert p["pose"]["properties"]["heading_rad"]["description"] == "[rad] clockwise from north"
    assert "x-unit" not in p["maneuver"] and "x-unit" not in p["armed"]


def test_type_mapping_covers_nested_optional_tuple_enum_bool():
    p = json_schema(SampleCycle)["properties"]
    assert p["t_ns"]["type"] == "integer"
    assert p["armed"]["type"] == "boolean"
    assert p["maneuver"]["type"] == "string"
    assert p["mode"] == {"type": "string", "enum": ["hold", "track"]}
    assert p["pose"]["type"] == "object" and p["pose"]["required"] == ["x_m", "y_m", "heading_rad"]
    assert p["covariance_m2"]["type"] == "array" and p["covariance_m2"]["items"]["type"] == ["number", "null"]
    assert p["sigma_m"]["anyOf"][1] == {"type": "null"}
    s = json_schema(SampleCycle)
    assert s["title"] == "riskpilot.SampleCycle" and s["additionalProperties"] is False
    assert s["required"][0] == "t_ns"


def test_unit_from_suffix_longest_match_and_metadata_override():
    @dataclass(frozen=True)
    class U:
        accel_mps2: float
        rate_radps: float
        dt_s: float
        width_m: float = field(metadata={"unit": "cm"})

    units = {f.name: unit_of(f) for f in U.__dataclass_fields__.values()}
    assert units == {"accel_mps2": "m/s^2", "rate_radps": "rad/s", "dt_s": "s", "width_m": "cm"}


def test_numeric_field_without_unit_is_rejected():
    @dataclass(frozen=True)
    class NoUnit:
        t_ns: int
        gain: float

    with pytest.raises(SchemaError, match="gain"):
        json_schema(NoUnit)


def test_mutable_dataclass_and_unsupported_types_are_rejected():
    @dataclass
    class Mutable:
        t_ns: int

    @dataclass(frozen=True)
    class Listy:
        values_m: list[float]

    with pytest.raises(SchemaError, match="frozen"):
        json_schema(Mutable)
    with pytest.raises(SchemaError, match="unsupported"):
        json_schema(Listy)


def test_encoder_writes_compact_json_that_round_trips():
    msg = sample_cycle(3, 60_000_000)
    data = Encoder(SampleCycle)(msg)
    assert b" " not in data.replace(b"c(cw)", b"")
    obj = json.loads(data)
    assert list(obj) == list(SampleCycle.__dataclass_fields__)
    assert obj["mode"] == "track" and obj["pose"] == {"x_m": 0.03, "y_m": -0.06, "heading_rad": 0.003}
    assert obj["covariance_m2"] == [0.01, 0.0, 0.0, 0.02]
    assert obj["sigma_m"] == 0.05 and obj["armed"] is True
    assert json.loads(Encoder(SampleCycle)(sample_cycle(0, 0)))["sigma_m"] is None


def test_non_finite_floats_become_null_so_the_output_stays_valid_json():
    msg = SampleCycle(
        t_ns=1,
        cycle=1,
        mode=SampleMode.HOLD,
        pose=sample_cycle(1, 1).pose,
        speed_mps=math.nan,
        thrust_n=math.inf,
        azimuth_rad=0.0,
        covariance_m2=(math.nan, 1.0),
        sigma_m=-math.inf,
        maneuver="",
        armed=False,
    )
    data = Encoder(SampleCycle)(msg)
    assert b"NaN" not in data and b"Infinity" not in data
    obj = json.loads(data)
    assert obj["speed_mps"] is None and obj["thrust_n"] is None and obj["sigma_m"] is None
    assert obj["covariance_m2"] == [None, 1.0]


def test_numpy_values_are_encoded_via_tolist():
    np = pytest.importorskip("numpy")
    data = encode_data({"a_m": np.arange(3.0), "b": np.float64(2.5)})
    assert json.loads(data) == {"a_m": [0, 1, 2], "b": 2.5}


def test_wide_bench_record_has_forty_fields_and_encodes():
    obj = json.loads(Encoder(WideCycle)(wide_cycle(2, 5)))
    assert len(obj) == 40 and obj["f36_m"] == pytest.approx(36.002)


def test_mappings_are_objects_and_conventional_names_have_units():
    @dataclass(frozen=True)
    class Stats:
        t_ns: int
        rejected: Mapping[str, int] = field(metadata={"unit": "1"})
        seq: int = 0
        p_hit: float = 0.0
        temperature_c: float = 0.0
        rpm: float = 0.0
        bus_errors: int = 0

    p = json_schema(Stats)["properties"]
    assert p["rejected"]["type"] == "object" and p["rejected"]["additionalProperties"] == {"type": "integer"}
    assert [p[k]["x-unit"] for k in ("seq", "p_hit", "temperature_c", "rpm", "bus_errors")] == [
        "1",
        "1",
        "degC",
        "rev/min",
        "1",
    ]
    from types import MappingProxyType

    obj = json.loads(Encoder(Stats)(Stats(1, MappingProxyType({"sig": 2}))))
    assert obj["rejected"] == {"sig": 2}


def test_non_strict_mode_marks_missing_units_visibly_instead_of_failing():
    @dataclass(frozen=True)
    class Legacy:
        t_ns: int
        gain: float

    p = json_schema(Legacy, strict=False)["properties"]
    assert p["gain"]["x-unit"] == "unspecified" and p["gain"]["description"] == "[unspecified]"


def test_every_autopilot_message_type_builds_a_schema():
    import dataclasses
    import inspect

    import autopilot.messages as messages

    types = [
        c
        for _, c in inspect.getmembers(messages, inspect.isclass)
        if dataclasses.is_dataclass(c) and c.__module__ == messages.__name__
    ]
    assert types
    for cls in types:
        s = json_schema(cls, strict=False)
        assert s["title"] == f"riskpilot.{cls.__name__}" and s["properties"]
        Encoder(cls, strict=False)


@given(
    x=st.floats(allow_nan=True, allow_infinity=True),
    cov=st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=6),
    name=st.text(max_size=20),
    sigma=st.one_of(st.none(), st.floats()),
)
def test_encoding_is_always_valid_json_and_round_trips(x, cov, name, sigma):
    msg = SampleCycle(
        t_ns=1,
        cycle=2,
        mode=SampleMode.TRACK,
        pose=sample_cycle(1, 1).pose,
        speed_mps=x,
        thrust_n=0.0,
        azimuth_rad=0.0,
        covariance_m2=tuple(cov),
        sigma_m=sigma,
        maneuver=name,
        armed=True,
    )

    def reject(token):
        raise AssertionError(f"non-standard JSON constant {token} in the output")

    obj = json.loads(Encoder(SampleCycle)(msg), parse_constant=reject)  # strict JSON, as JS parses it

    def fin(v):
        return v if v is None or math.isfinite(v) else None

    assert obj["speed_mps"] == fin(x) and obj["maneuver"] == name
    assert obj["covariance_m2"] == [fin(v) for v in cov]
    assert obj["sigma_m"] == fin(sigma)
