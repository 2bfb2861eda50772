"""docs/vessel-config.md is generated from the schema (tools/gen_config_docs.py) and documents every key."""

from __future__ import annotations

import importlib.util
import re
import subprocess
import sys
from pathlib import Path
from types import ModuleType

from autopilot.config import builtin_vessel_dict
from planner.vessel import SECTIONS

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "vessel-config.md"
TOOL = ROOT / "tools" / "gen_config_docs.py"


def _tool() -> ModuleType:
    spec = importlib.util.spec_from_file_location("gen_config_docs", TOOL)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _tables(text: str) -> dict[str, dict[str, list[str]]]:
    """section -> key -> the cells of its row, parsed back from the markdown."""
    out: dict[str, dict[str, list[str]]] = {}
    section = None
    for line in text.splitlines():
        m = re.match(r"^## `\[(\w+)\]`$", line)
        if m:
            section = m.group(1)
            out[section] = {}
            continue
        m = re.match(r"^\| `(\w+)` \|", line)
        if m and section is not None:
            cells = [c.strip() for c in re.split(r"(?<!\\)\|", line)[1:-1]]
            out[section][m.group(1)] = cells
    return out


def test_the_committed_doc_equals_render() -> None:
    assert DOC.read_text(encoding="utf-8") == _tool().render(), "stale: run python tools/gen_config_docs.py"


def test_render_is_deterministic() -> None:
    tool = _tool()
    assert tool.render() == tool.render()


def test_every_schema_field_is_documented_with_unit_range_and_doc() -> None:
    tables = _tables(_tool().render())
    assert list(tables) == list(SECTIONS)
    for section, spec in SECTIONS.items():
        assert list(tables[section]) == [f.key for f in spec], section
        for f in spec:
            key, unit, rng, default, doc = tables[section][f.key]
            assert key == f"`{f.key}`"
            assert unit == f.unit and doc == f.doc.replace("|", "\\|")
            assert rng == f.describe_range().replace("|", "\\|")
            assert default == ("required" if f.default is None else default)


def test_every_key_of_the_builtin_vessel_is_documented() -> None:
    tables = _tables(DOC.read_text(encoding="utf-8"))
    for section, table in builtin_vessel_dict().items():
        if section not in SECTIONS:
            continue
        for key in table:
            assert key in tables.get(section, {}), f"{section}.{key} is not in {DOC.name}"


def test_the_intro_quotes_the_basis_of_the_builtin_numbers() -> None:
    text = DOC.read_text(encoding="utf-8")
    assert "Basis of the numbers" in text and "F_x = 1.050 N" in text and "v_ss = -0.0451 m/s" in text


def test_the_script_writes_and_checks_the_file() -> None:
    res = subprocess.run([sys.executable, str(TOOL), "--check"], capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert res.returncode == 0, res.stderr
