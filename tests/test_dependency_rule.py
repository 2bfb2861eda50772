"""The dependency rule of ARCHITECTURE.md, checked on the source: each package imports only those above it."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
OURS = {"planner", "autopilot", "drivers", "hil_sim", "logs_tools", "riskpilot"}
ALLOWED = {
    "planner": set(),
    "autopilot": {"planner"},
    "drivers": {"planner", "autopilot"},
    "hil_sim": {"planner", "autopilot", "drivers"},
    "logs_tools": {"planner", "autopilot"},
    "riskpilot": OURS - {"riskpilot"},
}
PLANNER_THIRD_PARTY = {"numpy", "scipy"}


def imported_top_levels(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    # importlib.import_module("x.y") with a literal counts too
    for node in ast.walk(tree):
        if (isinstance(node, ast.Call) and getattr(node.func, "attr", "") == "import_module"
                and node.args and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str)):
            names.add(node.args[0].value.split(".")[0])
    return names


@pytest.mark.parametrize("package", sorted(ALLOWED))
def test_package_imports_only_packages_listed_above_it(package: str) -> None:
    bad = []
    for path in sorted((ROOT / package).rglob("*.py")):
        for name in imported_top_levels(path) & OURS:
            if name != package and name not in ALLOWED[package]:
                bad.append(f"{path.relative_to(ROOT)} imports {name}")
    assert not bad, "dependency rule broken:\n" + "\n".join(bad)


def test_planner_uses_only_numpy_scipy_and_stdlib_without_io() -> None:
    import sys

    stdlib = set(sys.stdlib_module_names)
    forbidden_stdlib = {"os", "io", "socket", "time", "subprocess", "threading", "multiprocessing", "pathlib",
                        "tomllib", "json", "logging", "datetime", "random", "shutil", "tempfile"}
    bad = []
    for path in sorted((ROOT / "planner").rglob("*.py")):
        for name in imported_top_levels(path):
            if name in OURS:
                continue
            if name in forbidden_stdlib or (name not in stdlib and name not in PLANNER_THIRD_PARTY):
                bad.append(f"{path.relative_to(ROOT)} imports {name}")
        text = path.read_text(encoding="utf-8")
        for call in ("print(", "open("):
            if call in text:
                bad.append(f"{path.relative_to(ROOT)} calls {call}")
    assert not bad, "planner must stay pure:\n" + "\n".join(bad)


def test_the_rule_checker_sees_a_violation(tmp_path: Path) -> None:
    f = tmp_path / "x.py"
    f.write_text("import drivers.mavlink\nfrom hil_sim import plant\n")
    assert imported_top_levels(f) == {"drivers", "hil_sim"}
