"""`riskpilot plan` and `riskpilot montecarlo` (no --plan) as a user runs them: subprocesses."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from autopilot.scenario import Scenario
from planner.search import plan_scenario
from planner.trims import TrimLibrary

EXE = shutil.which("riskpilot", path=str(Path(sys.executable).parent)) or "riskpilot"


def run(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([EXE, *args], capture_output=True, text=True, timeout=240, cwd=cwd)


@pytest.fixture(scope="module")
def plan_json() -> dict[str, object]:
    p = run("plan", "two-islands", "--json")
    assert p.returncode == 0, p.stderr
    assert p.stderr == ""
    out = json.loads(p.stdout)
    assert isinstance(out, dict)
    return out


def test_plan_json_has_the_architecture_fields(plan_json: dict[str, object], two_islands: Scenario,
                                               two_islands_trims: TrimLibrary) -> None:
    out = plan_json
    for key in ("status", "plan", "duration_s", "p_hit", "cost_s", "iterations", "planning_time_s", "maneuvers",
                "reference"):
        assert key in out, key
    assert out["status"] == "exact"
    assert isinstance(out["plan"], str) and out["plan"]
    for key in ("duration_s", "p_hit", "cost_s", "planning_time_s"):
        assert isinstance(out[key], float) and math.isfinite(out[key]), key  # type: ignore[arg-type]
    assert 0.0 <= out["p_hit"] < 1.0  # type: ignore[operator]
    assert out["cost_s"] >= out["duration_s"] > 0  # type: ignore[operator]
    assert isinstance(out["iterations"], int) and out["iterations"] > 0
    assert 0.0 < out["planning_time_s"] < 60.0  # type: ignore[operator]
    ms = out["maneuvers"]
    assert isinstance(ms, list) and ms
    for m in ms:
        assert {"kind", "letter", "duration_s", "start", "end"} <= set(m)
        assert m["kind"] in ("trim", "turn", "leg") and len(m["start"]) == 3 and len(m["end"]) == 3
    assert math.isclose(sum(m["duration_s"] for m in ms), out["duration_s"], rel_tol=1e-12)  # type: ignore[arg-type]
    ref = out["reference"]
    assert isinstance(ref, list) and all(isinstance(r, list) and len(r) == 4 for r in ref)
    assert ref[0][0] == 0.0 and math.isclose(ref[-1][0], out["duration_s"], rel_tol=1e-12)  # type: ignore[arg-type]
    # the same plan as the library gives in-process
    res = plan_scenario(two_islands.world, two_islands_trims, nu0=two_islands.start_nu)
    assert res.plan is not None and res.plan.code() == out["plan"]
    assert res.cost_s == out["cost_s"] and res.p_hit == out["p_hit"]


def test_plot_writes_a_png(tmp_path: Path) -> None:
    png = tmp_path / "out.png"
    p = run("plan", "two-islands", "--plot", str(png))
    assert p.returncode == 0, p.stderr
    data = png.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(data) > 10_000
    assert "plot written to" in p.stdout


@pytest.mark.parametrize("args", [("plan", "no/such/scenario.toml"),
                                  ("plan", "not-a-builtin"),
                                  ("plan", "two-islands", "--plot", "out.jpg"),
                                  ("plan", "two-islands", "--plot", "out"),
                                  ("plan", "two-islands", "--plot", "no/such/dir/out.png"),
                                  ("plan", "two-islands", "--plot", "/proc/out.png"),    # a directory no file goes in
                                  ("montecarlo", "two-islands", "--runs", "10", "--seed", "1", "--dt-obs", "-1"),
                                  ("montecarlo", "two-islands", "--runs", "10", "--seed", "1", "--dt-obs", "nan")])
def test_user_errors_exit_2_with_one_line(args: tuple[str, ...], tmp_path: Path) -> None:
    p = run(*args, cwd=tmp_path)
    assert p.returncode == 2, (p.returncode, p.stderr)
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1, p.stderr
    assert "Traceback" not in p.stderr
    assert p.stdout == ""
    assert not list(tmp_path.iterdir())  # nothing written


def test_bad_scenario_file_content_exits_2(tmp_path: Path) -> None:
    f = tmp_path / "bad.toml"
    f.write_text("name = 'x'\n[start]\nx_m = 0.0\n", encoding="utf-8")
    p = run("plan", str(f))
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1 and "Traceback" not in p.stderr
    assert str(f) in p.stderr


@pytest.mark.parametrize("no_risk", [False, True])
def test_montecarlo_without_plan_flies_the_planners_plan(no_risk: bool, two_islands: Scenario,
                                                        two_islands_trims: TrimLibrary) -> None:
    args = ["montecarlo", "two-islands", "--runs", "50", "--seed", "1", "--json"] + (["--no-risk"] if no_risk else [])
    p = run(*args)
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    res = plan_scenario(two_islands.world, two_islands_trims, no_risk=no_risk, nu0=two_islands.start_nu)
    assert res.plan is not None
    assert out["plan"] == res.plan.code()
    assert out["status"] == "exact" and out["iterations"] == res.iterations
    assert out["runs"] == 50 and out["seed"] == 1
    assert math.isclose(out["p_hit_analytic"], res.p_hit, rel_tol=1e-12)
    lo, hi = out["ci95"]
    assert 0.0 <= lo <= out["p_hit_mc"] <= hi <= 1.0
    if no_risk:
        assert out["plan"] == "(aw)"  # the shortest plan threads the gap (paper V-B)
    else:
        assert out["plan"] != "(aw)"


def test_deadline_gives_a_typed_timeout_not_an_error() -> None:
    p = run("plan", "two-islands", "--deadline", "0.001", "--json")
    assert p.returncode == 1, p.stderr       # no plan: non-zero, but no error message
    assert "Traceback" not in p.stderr
    out = json.loads(p.stdout)
    assert out["status"] == "timeout" and out["plan"] is None and out["maneuvers"] == [] and out["reference"] == []


def test_montecarlo_flies_a_given_plan_with_waypoint_maneuvers(plan_json: dict[str, object]) -> None:
    code = str(plan_json["plan"])
    assert "(" in code  # the risk-aware plan uses waypoint maneuvers
    p = run("montecarlo", "two-islands", "--plan", code, "--runs", "20", "--seed", "3", "--json")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert out["plan"] == code and "status" not in out  # flown as given, no planning
    assert math.isclose(out["duration_s"], round(float(plan_json["duration_s"]), 4), abs_tol=1e-9)  # type: ignore[arg-type]
    bad = run("montecarlo", "two-islands", "--plan", "a(bw)", "--runs", "5", "--seed", "1")
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1 and "Traceback" not in bad.stderr


@pytest.mark.parametrize("module", ["riskpilot", "riskpilot.cli"])
def test_python_dash_m_runs_the_command_line(module: str) -> None:
    p = subprocess.run([sys.executable, "-m", module, "--version"], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0 and p.stdout.startswith("riskpilot "), (p.stdout, p.stderr)


def _doc_fields(table_after: str) -> set[str]:
    """The field names of the first markdown table after `table_after` in docs/planner.md."""
    text = (Path(__file__).resolve().parents[2] / "docs" / "planner.md").read_text()
    rows = text.split(table_after, 1)[1].split("\n\n|", 1)[1].split("\n\n", 1)[0].splitlines()
    names: set[str] = set()
    for row in rows[2:]:
        cell = row.split("|")[1]
        names |= {part.strip().strip("`") for part in cell.split(",")}
    return names


def test_the_json_fields_are_the_documented_ones(plan_json: dict[str, object]) -> None:
    """docs/planner.md '--json output' lists exactly the fields `plan --json` and `montecarlo --json` print."""
    assert _doc_fields("`riskpilot plan SCENARIO --json` prints") == set(plan_json)
    maneuver_keys = {"kind", "letter", "duration_s", "termination", "start", "end", "waypoint"}
    assert all(set(m) == maneuver_keys for m in plan_json["maneuvers"])  # type: ignore[attr-defined]
    p = run("montecarlo", "two-islands", "--runs", "5", "--seed", "1", "--json")
    assert p.returncode == 0, p.stderr
    assert _doc_fields("`riskpilot montecarlo SCENARIO --json` prints") == set(json.loads(p.stdout))
