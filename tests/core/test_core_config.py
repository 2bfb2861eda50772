"""Vessel config: the schema documents every field, every kind of bad input is one ConfigError naming
the file and `section.key`, scenario planner overrides are partial, and the built-in vessel loads."""

from __future__ import annotations

import copy
import math
import subprocess
import sys
import tomllib
from pathlib import Path
from typing import Any

import pytest

from autopilot.config import SERVICE_SECTIONS, builtin_vessel_dict, load_vessel, read_toml
from planner.errors import ConfigError
from planner.schema import Field
from planner.vessel import SECTIONS, VesselConfig, planner_overrides, vessel_from_dict

ALL_FIELDS = [(section, f) for section, spec in SECTIONS.items() for f in spec]
FIELD_IDS = [f"{s}.{f.key}" for s, f in ALL_FIELDS]


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("inf" if v > 0 else ("-inf" if v < 0 else "nan"))
    return str(v)


def dump_toml(doc: dict[str, Any]) -> str:
    """Enough of a TOML writer for a vessel config (tables of scalars)."""
    lines = []
    for name, table in doc.items():
        if not isinstance(table, dict):
            lines.insert(0, f"{name} = {_toml_value(table)}")
            continue
        lines.append(f"[{name}]")
        lines += [f"{k} = {_toml_value(v)}" for k, v in table.items()]
        lines.append("")
    return "\n".join(lines) + "\n"


def write_vessel(tmp_path: Path, doc: dict[str, Any], name: str = "boat.toml") -> Path:
    p = tmp_path / name
    p.write_text(dump_toml(doc), encoding="utf-8")
    return p


def expect_error(path: Path, *fragments: str) -> str:
    with pytest.raises(ConfigError) as info:
        load_vessel(path)
    msg = str(info.value)
    assert str(path) in msg, msg
    for frag in fragments:
        assert frag in msg, f"{frag!r} not in {msg!r}"
    assert "\n" not in msg, msg
    return msg


def builtin() -> dict[str, Any]:
    return copy.deepcopy(builtin_vessel_dict())


# ----------------------------------------------------------------------------------------------
# schema completeness
# ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("section", "f"), ALL_FIELDS, ids=FIELD_IDS)
def test_every_field_has_a_unit_a_doc_and_a_range(section: str, f: Field) -> None:
    assert f.unit.strip(), f"{section}.{f.key} has no unit"
    assert len(f.doc.strip()) >= 8, f"{section}.{f.key} has no doc"
    if f.kind in (int, float):
        assert math.isfinite(f.lo) and math.isfinite(f.hi), f"{section}.{f.key}: open range {f.describe_range()}"
        assert f.lo < f.hi
        assert f.describe_range().startswith("[") and "inf" not in f.describe_range()
    elif f.kind is str:
        assert f.describe_range(), f"{section}.{f.key}"
    else:
        assert f.kind is bool and f.describe_range() == "true | false"


def test_the_schema_has_the_seven_sections_with_distinct_keys() -> None:
    assert list(SECTIONS) == ["hull", "model", "thruster", "noise", "trims", "lqr", "planner"]
    for section, spec in SECTIONS.items():
        keys = [f.key for f in spec]
        assert len(keys) == len(set(keys)), section


# ----------------------------------------------------------------------------------------------
# the built-in vessel
# ----------------------------------------------------------------------------------------------


def test_the_builtin_vessel_loads_with_the_papers_setpoints() -> None:
    cfg = load_vessel(None)
    assert isinstance(cfg, VesselConfig)
    assert cfg.trims.speed_mps == 0.15 and cfg.trims.yaw_rate_deg_s == 9.0      # paper eq 4
    assert cfg.planner.trim_duration_s == 5.0                                    # paper: 5 s trims
    assert cfg.hull.length_m == 1.25
    assert cfg.hull.footprint_radius_m == pytest.approx(0.5 * cfg.hull.beam_m)
    W = cfg.noise.W()
    assert W.shape == (3, 3) and W[0, 1] == 0.0 and W[2, 2] == cfg.noise.w_r


def test_the_builtin_file_has_every_schema_key_and_no_other(cfg: VesselConfig) -> None:
    doc = builtin_vessel_dict()
    for section, spec in SECTIONS.items():
        assert set(doc[section]) == {f.key for f in spec}, section
    assert set(doc) - set(SECTIONS) <= set(SERVICE_SECTIONS)


def test_a_written_copy_of_the_builtin_loads_to_the_same_config(tmp_path: Path, cfg: VesselConfig) -> None:
    p = write_vessel(tmp_path, builtin())
    assert load_vessel(p) == cfg
    assert load_vessel(str(p)) == cfg


def test_integers_are_accepted_for_float_fields(tmp_path: Path) -> None:
    doc = builtin()
    doc["model"]["m_u_kg"] = 22
    cfg = load_vessel(write_vessel(tmp_path, doc))
    assert cfg.model.m_u_kg == 22.0 and isinstance(cfg.model.m_u_kg, float)


def test_service_sections_are_left_to_their_layers(tmp_path: Path) -> None:
    doc = builtin()
    doc["loop"] = {"anything": 1}
    assert load_vessel(write_vessel(tmp_path, doc)).hull.length_m == 1.25


# ----------------------------------------------------------------------------------------------
# bad input: one ConfigError naming the file and section.key
# ----------------------------------------------------------------------------------------------


REQUIRED = [(s, f) for s, f in ALL_FIELDS if f.default is None]
OPTIONAL = [(s, f) for s, f in ALL_FIELDS if f.default is not None]


@pytest.mark.parametrize(("section", "f"), REQUIRED, ids=[f"{s}.{f.key}" for s, f in REQUIRED])
def test_a_missing_key_names_file_and_key(tmp_path: Path, section: str, f: Field) -> None:
    doc = builtin()
    del doc[section][f.key]
    expect_error(write_vessel(tmp_path, doc), f"'{section}.{f.key}'", "missing")


@pytest.mark.parametrize(("section", "f"), OPTIONAL, ids=[f"{s}.{f.key}" for s, f in OPTIONAL])
def test_a_missing_key_with_a_default_takes_it(tmp_path: Path, section: str, f: Field) -> None:
    doc = builtin()
    del doc[section][f.key]
    assert getattr(getattr(load_vessel(write_vessel(tmp_path, doc)), section), f.key) == f.default


def test_only_the_estimation_error_fallback_and_position_feedback_keys_are_optional() -> None:
    """The [noise] est_* keys default to 0 (perfect state knowledge), the [planner] fallback_* keys to the
    fallback of docs/planner.md and [lqr] position_feedback to every moving trim, so configs written before
    them still load."""
    assert {f"{s}.{f.key}" for s, f in OPTIONAL} == {
        f"noise.est_{k}" for k in ("surge_sd_mps", "sway_sd_mps", "yaw_rate_sd_deg_s", "along_sd_m", "cross_sd_m",
                                   "heading_sd_deg", "surge_along_corr", "sway_cross_corr")} | \
        {"planner.fallback_weight", "planner.fallback_share", "lqr.position_feedback"}


@pytest.mark.parametrize("section", list(SECTIONS))
def test_an_unknown_key_names_file_and_key(tmp_path: Path, section: str) -> None:
    doc = builtin()
    doc[section]["no_such_key"] = 1.0
    msg = expect_error(write_vessel(tmp_path, doc), f"'{section}.no_such_key'", "unknown key")
    assert SECTIONS[section][0].key in msg  # the message lists the expected keys


def _wrong_type_value(f: Field) -> Any:
    if f.kind is str:
        return 3.0
    if f.kind is bool:
        return 1  # an integer is not a boolean
    return "12"  # a string is not a number


@pytest.mark.parametrize(("section", "f"), ALL_FIELDS, ids=FIELD_IDS)
def test_a_wrong_type_names_file_and_key(tmp_path: Path, section: str, f: Field) -> None:
    doc = builtin()
    doc[section][f.key] = _wrong_type_value(f)
    expect_error(write_vessel(tmp_path, doc), f"'{section}.{f.key}'", "must be")


@pytest.mark.parametrize(("section", "f"), [(s, f) for s, f in ALL_FIELDS if f.kind in (int, float)],
                         ids=[f"{s}.{f.key}" for s, f in ALL_FIELDS if f.kind in (int, float)])
def test_a_boolean_is_not_a_number(tmp_path: Path, section: str, f: Field) -> None:
    doc = builtin()
    doc[section][f.key] = True
    expect_error(write_vessel(tmp_path, doc), f"'{section}.{f.key}'", "must be")


NUMERIC = [(s, f) for s, f in ALL_FIELDS if f.kind in (int, float)]


@pytest.mark.parametrize(("section", "f"), NUMERIC, ids=[f"{s}.{f.key}" for s, f in NUMERIC])
@pytest.mark.parametrize("side", ["below", "above"])
def test_out_of_range_names_file_key_and_range(tmp_path: Path, section: str, f: Field, side: str) -> None:
    doc = builtin()
    bound = f.lo if side == "below" else f.hi
    step = max(1.0, abs(bound)) * 0.5
    value = bound - step if side == "below" else bound + step
    doc[section][f.key] = int(math.floor(value)) if f.kind is int else float(value)
    expect_error(write_vessel(tmp_path, doc), f"'{section}.{f.key}'", "out of range", f.describe_range())


@pytest.mark.parametrize(("section", "f"), NUMERIC, ids=[f"{s}.{f.key}" for s, f in NUMERIC])
def test_the_range_bounds_themselves_are_accepted(section: str, f: Field) -> None:
    from planner.schema import parse_table

    for bound in (f.lo, f.hi):
        value = int(bound) if f.kind is int else bound
        assert parse_table({f.key: value}, (f,), "x.toml", section)[f.key] == value


@pytest.mark.parametrize("value", ["nan", "inf", "-inf"])
def test_non_finite_numbers_are_out_of_range(tmp_path: Path, value: str) -> None:
    p = tmp_path / "boat.toml"
    text = dump_toml(builtin()).replace("x_u = 4.0", f"x_u = {value}")
    assert f"x_u = {value}" in text
    p.write_text(text, encoding="utf-8")
    expect_error(p, "'model.x_u'", "out of range")


def test_a_bad_choice_names_the_choices(tmp_path: Path) -> None:
    doc = builtin()
    doc["trims"]["reference_sway"] = "sideways"
    expect_error(write_vessel(tmp_path, doc), "'trims.reference_sway'", "'steady'", "'zero'", "'sideways'")


def test_an_unknown_section_is_named(tmp_path: Path) -> None:
    doc = builtin()
    doc["hul"] = {"name": "typo"}
    expect_error(write_vessel(tmp_path, doc), "unknown section '[hul]'", "hull")


@pytest.mark.parametrize("section", list(SECTIONS))
def test_a_missing_section_is_named(tmp_path: Path, section: str) -> None:
    doc = builtin()
    del doc[section]
    expect_error(write_vessel(tmp_path, doc), f"'[{section}]'", "missing")


def test_a_section_that_is_not_a_table_is_named(tmp_path: Path) -> None:
    p = tmp_path / "boat.toml"
    p.write_text("noise = 3\n" + dump_toml({k: v for k, v in builtin().items() if k != "noise"}), encoding="utf-8")
    expect_error(p, "[noise]", "table")


@pytest.mark.parametrize(("key", "value", "fragment"), [
    ("trims", "abz", "planner.trims"),
    ("trims", "aab", "planner.trims"),
    ("trims", "", "planner.trims"),
    ("turn_trims", "ab", "planner.turn_trims"),
    ("turn_trims", "q", "planner.turn_trims"),
])
def test_trim_letters_are_checked(tmp_path: Path, key: str, value: str, fragment: str) -> None:
    doc = builtin()
    doc["planner"][key] = value
    expect_error(write_vessel(tmp_path, doc), fragment)


def test_a_footprint_larger_than_half_the_length_is_rejected(tmp_path: Path) -> None:
    doc = builtin()
    doc["hull"]["footprint_radius_m"] = 0.7
    expect_error(write_vessel(tmp_path, doc), "hull.footprint_radius_m", "hull.length_m")


def test_a_document_that_is_not_a_table_is_rejected() -> None:
    with pytest.raises(ConfigError, match="x.toml"):
        vessel_from_dict([1, 2], "x.toml")


# ----------------------------------------------------------------------------------------------
# unreadable files: one line, no traceback
# ----------------------------------------------------------------------------------------------


def _files(tmp_path: Path) -> dict[str, Path]:
    bad = tmp_path / "bad.toml"
    bad.write_text("[hull\nname = 'x'\n", encoding="utf-8")
    binary = tmp_path / "binary.toml"
    binary.write_bytes(b"\xff\xfe\x00[hull]\n")
    return {"missing": tmp_path / "nope.toml", "malformed": bad, "directory": tmp_path, "binary": binary}


@pytest.mark.parametrize(("kind", "fragment"), [
    ("missing", "no such file"), ("malformed", "not valid TOML"), ("directory", "is a directory"),
    ("binary", "TOML"),
])
def test_unreadable_files_are_one_line_config_errors(tmp_path: Path, kind: str, fragment: str) -> None:
    path = _files(tmp_path)[kind]
    for call in (read_toml, load_vessel):
        with pytest.raises(ConfigError) as info:
            call(path)
        msg = str(info.value)
        assert msg.startswith(str(path)), msg
        assert fragment in msg and "\n" not in msg, msg
        assert info.value.__suppress_context__ and info.value.__cause__ is None  # raised 'from None'


def test_a_malformed_file_reports_the_toml_position(tmp_path: Path) -> None:
    p = tmp_path / "bad.toml"
    p.write_text("[hull]\nname = \n", encoding="utf-8")
    with pytest.raises(ConfigError, match=r"line 2"):
        read_toml(p)


def test_read_toml_returns_the_document(tmp_path: Path) -> None:
    p = tmp_path / "ok.toml"
    p.write_text("[a]\nb = 1.5\n", encoding="utf-8")
    assert read_toml(p) == {"a": {"b": 1.5}} == tomllib.loads(p.read_text())


def test_a_subprocess_loading_a_bad_vessel_prints_no_traceback(tmp_path: Path) -> None:
    """ConfigError is the user's error: the message is one sentence, whatever prints it."""
    doc = builtin()
    doc["noise"]["w_u"] = -1.0
    p = write_vessel(tmp_path, doc)
    code = ("import sys\nfrom autopilot.config import load_vessel\nfrom planner.errors import ConfigError\n"
            f"try:\n    load_vessel({str(p)!r})\nexcept ConfigError as e:\n    print(e, file=sys.stderr); sys.exit(2)\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "'noise.w_u'" in lines[0] and "Traceback" not in res.stderr


# ----------------------------------------------------------------------------------------------
# scenario [planner] overrides
# ----------------------------------------------------------------------------------------------


def test_planner_overrides_are_partial_and_validated(cfg: VesselConfig) -> None:
    assert planner_overrides({}, "s.toml") == {}
    out = planner_overrides({"dt_obs_s": 1.5, "max_expansions": 10}, "s.toml")
    assert out == {"dt_obs_s": 1.5, "max_expansions": 10}
    new = cfg.with_planner(**out)
    assert new.planner.dt_obs_s == 1.5 and new.planner.max_expansions == 10
    assert new.planner.trim_duration_s == cfg.planner.trim_duration_s
    assert new.model == cfg.model and new.lqr == cfg.lqr
    assert cfg.planner.dt_obs_s == 2.0  # the original is unchanged (frozen)


@pytest.mark.parametrize(("table", "fragment"), [
    ({"dt_obs_s": 0.0}, "'planner.dt_obs_s'"),
    ({"speed_mps": 1.0}, "'planner.speed_mps'"),
    ({"max_expansions": 1.5}, "'planner.max_expansions'"),
    ({"trims": "xyz"}, "planner.trims"),
    ({"linearization": "exact"}, "'planner.linearization'"),
])
def test_bad_planner_overrides_name_file_and_key(table: dict[str, Any], fragment: str) -> None:
    with pytest.raises(ConfigError) as info:
        planner_overrides(table, "scen.toml")
    assert "scen.toml" in str(info.value) and fragment in str(info.value)
