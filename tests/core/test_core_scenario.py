"""Scenario files: the built-in two-islands world, every malformed variant as one ConfigError naming
the file and the key, and the `riskpilot montecarlo` command failing cleanly on a bad file."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from autopilot.config import load_vessel
from autopilot.scenario import load_scenario
from planner.errors import ConfigError

GOOD = """
name = "test-basin"

[start]
x_m = 0.0
y_m = 0.5
heading_deg = 90.0

[goal]
x_m = 4.0
y_m = 0.0
radius_m = 0.25

[[obstacles]]
name = "rock"
vertices_m = [[1.0, -0.5], [2.0, -0.5], [2.0, 0.5], [1.0, 0.5]]

[[moving_obstacles]]
vertices_m = [[3.0, 2.0], [3.5, 2.0], [3.5, 2.5]]
velocity_mps = [0.0, -0.05]

[bounds]
vertices_m = [[-1, -2], [6, -2], [6, 2], [-1, 2]]

[planner]
dt_obs_s = 1.5
"""


def write(tmp_path: Path, text: str, name: str = "scen.toml") -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def expect(tmp_path: Path, text: str, *fragments: str) -> str:
    p = write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        load_scenario(p)
    msg = str(info.value)
    assert str(p) in msg, msg
    for frag in fragments:
        assert frag in msg, f"{frag!r} not in {msg!r}"
    assert "\n" not in msg
    return msg


def test_the_builtin_two_islands_scenario(cfg) -> None:  # noqa: ANN001
    sc = load_scenario("two-islands")
    assert sc.name == "two-islands" and sc.source == "builtin:two-islands"
    w = sc.world
    assert len(w.obstacles) == 2 and w.bounds is not None and w.moving == ()
    assert w.footprint_radius_m == cfg.hull.footprint_radius_m
    assert sc.vessel == cfg and sc.start_nu == (0.0, 0.0, 0.0)
    assert w.goal.radius_m > 0.0
    # start and goal are free, and the islands straddle the straight line between them (paper Fig. 6)
    start, goal = w.start.xy(), w.goal.xy()
    assert np.all(w.clearance(np.array([start, goal])) > 0.0)
    ys = [(float(v[:, 1].min()), float(v[:, 1].max())) for v in w.obstacles]
    assert any(hi < start[1] for _, hi in ys) and any(lo > start[1] for lo, _ in ys)
    # clearance in the gap = distance to the nearer island edge minus the footprint radius
    x_mid = float(np.mean([v[:, 0].mean() for v in w.obstacles]))
    gap_lo = max(hi for _, hi in ys if hi < 0.0)
    gap_hi = min(lo for lo, _ in ys if lo > 0.0)
    y_mid = 0.5 * (gap_lo + gap_hi)
    clear = w.clearance(np.array([[x_mid, y_mid]]))[0]
    assert clear == pytest.approx(0.5 * (gap_hi - gap_lo) - w.footprint_radius_m, abs=1e-12)
    # leaving the bounds is a collision
    assert w.clearance(np.array([[float(w.bounds[:, 0].max()) + 1.0, 0.0]]))[0] < 0.0
    assert load_scenario("builtin:two-islands").world.goal == w.goal


def test_a_complete_file_loads(tmp_path: Path, cfg) -> None:  # noqa: ANN001
    sc = load_scenario(write(tmp_path, GOOD))
    assert sc.name == "test-basin" and sc.source == str(tmp_path / "scen.toml")
    assert sc.world.start.psi_rad == pytest.approx(math.pi / 2)
    assert sc.vessel.planner.dt_obs_s == 1.5 and sc.vessel.model == cfg.model
    assert sc.world.moving[0].velocity_mps == (0.0, -0.05)
    # the name defaults to the file stem
    assert load_scenario(write(tmp_path, GOOD.replace('name = "test-basin"', ""), "stem.toml")).name == "stem"


def test_a_relative_vessel_path_is_resolved_next_to_the_scenario(tmp_path: Path) -> None:
    from importlib import resources

    (tmp_path / "boats").mkdir()
    body = resources.files("autopilot").joinpath("data", "vessel.toml").read_text(encoding="utf-8")
    (tmp_path / "boats" / "heavy.toml").write_text(body.replace("m_u_kg = 22.0", "m_u_kg = 30.0"), encoding="utf-8")
    sc = load_scenario(write(tmp_path, 'vessel = "boats/heavy.toml"\n' + GOOD))
    assert sc.vessel.model.m_u_kg == 30.0
    assert load_vessel(tmp_path / "boats" / "heavy.toml") == sc.vessel.with_planner(dt_obs_s=2.0)


@pytest.mark.parametrize(("old", "new", "fragments"), [
    # missing sections / keys
    ("[goal]\nx_m = 4.0\ny_m = 0.0\nradius_m = 0.25\n", "", ["'[goal]'", "missing"]),
    ("[start]\nx_m = 0.0\ny_m = 0.5\nheading_deg = 90.0\n", "", ["'[start]'", "missing"]),
    ("radius_m = 0.25", "", ["'goal.radius_m'", "missing"]),
    # unknown keys
    ('name = "test-basin"', 'name = "test-basin"\nwind = 3', ["unknown key 'wind'"]),
    ("radius_m = 0.25", "radius_m = 0.25\nz_m = 1.0", ["'goal.z_m'", "unknown key"]),
    ('name = "rock"', 'name = "rock"\nheight_m = 2', ["'obstacles[0]'", "vertices_m"]),
    ("dt_obs_s = 1.5", "dt_obs = 1.5", ["'planner.dt_obs'", "unknown key"]),
    ("[bounds]\n", "[bounds]\nmargin = 1\n", ["'[bounds]'", "vertices_m"]),
    # wrong types / ranges
    ("heading_deg = 90.0", 'heading_deg = "north"', ["'start.heading_deg'", "number"]),
    ("heading_deg = 90.0", "heading_deg = 900.0", ["'start.heading_deg'", "out of range"]),
    ("radius_m = 0.25", "radius_m = 0.0", ["'goal.radius_m'", "out of range"]),
    ("radius_m = 0.25", "radius_m = 0.25\nheading_deg = 800.0", ["'goal.heading_deg'", "out of range [-720, 720]"]),
    ("radius_m = 0.25", 'radius_m = 0.25\nheading_deg = "east"', ["'goal.heading_deg'", "number"]),
    ("radius_m = 0.25", "radius_m = 0.25\nheading_deg = nan", ["'goal.heading_deg'", "out of range"]),
    ("radius_m = 0.25", "radius_m = 0.25\nheading_tol_deg = 0.0", ["'goal.heading_tol_deg'", "above 0"]),
    ("radius_m = 0.25", "radius_m = 0.25\nheading_tol_deg = 190.0", ["'goal.heading_tol_deg'", "out of range"]),
    ("dt_obs_s = 1.5", "dt_obs_s = 0.0", ["'planner.dt_obs_s'", "out of range"]),
    ('name = "test-basin"', "name = 5", ["'name'", "string"]),
    # bad vertices
    ("[2.0, -0.5], [2.0, 0.5]", '[2.0, "x"], [2.0, 0.5]', ["'obstacles[0].vertices_m[1]'", "pair of numbers"]),
    ("[2.0, -0.5], [2.0, 0.5]", "[2.0], [2.0, 0.5]", ["'obstacles[0].vertices_m[1]'"]),
    ("[2.0, -0.5], [2.0, 0.5]", "[2.0, -0.5, 1.0], [2.0, 0.5]", ["'obstacles[0].vertices_m[1]'"]),
    ("[2.0, -0.5], [2.0, 0.5]", "[2.0, true], [2.0, 0.5]", ["'obstacles[0].vertices_m[1]'"]),
    ("[2.0, -0.5], [2.0, 0.5]", "[inf, -0.5], [2.0, 0.5]", ["'obstacles[0].vertices_m[1]'", "finite"]),
    ("[[1.0, -0.5], [2.0, -0.5], [2.0, 0.5], [1.0, 0.5]]", "[[1.0, -0.5], [2.0, -0.5]]",
     ["'obstacles[0].vertices_m'", "at least 3"]),
    ("[[1.0, -0.5], [2.0, -0.5], [2.0, 0.5], [1.0, 0.5]]", '"square"', ["'obstacles[0].vertices_m'", "list"]),
    # zero-area polygons
    ("[[1.0, -0.5], [2.0, -0.5], [2.0, 0.5], [1.0, 0.5]]", "[[1.0, 0.0], [2.0, 0.0], [3.0, 0.0]]",
     ["'obstacles[0].vertices_m'", "zero area"]),
    ("[[1.0, -0.5], [2.0, -0.5], [2.0, 0.5], [1.0, 0.5]]", "[[1.0, 1.0], [1.0, 1.0], [1.0, 1.0], [1.0, 1.0]]",
     ["'obstacles[0].vertices_m'", "zero area"]),
    ("[[-1, -2], [6, -2], [6, 2], [-1, 2]]", "[[-1, -2], [6, -2], [13, -2]]", ["'bounds.vertices_m'", "zero area"]),
    ("[[3.0, 2.0], [3.5, 2.0], [3.5, 2.5]]", "[[3.0, 2.0], [3.5, 2.0], [4.0, 2.0]]",
     ["'moving_obstacles[0].vertices_m'", "zero area"]),
    # repeated vertices (a zero-length edge: NaN half-planes of the bounds and numpy warnings before)
    ("[[1.0, -0.5], [2.0, -0.5], [2.0, 0.5], [1.0, 0.5]]", "[[1.0, -0.5], [2.0, -0.5], [2.0, -0.5], [2.0, 0.5]]",
     ["'obstacles[0].vertices_m[2]'", "repeats the vertex before it"]),
    ("[[-1, -2], [6, -2], [6, 2], [-1, 2]]", "[[-1, -2], [6, -2], [6, 2], [-1, 2], [-1, -2]]",
     ["'bounds.vertices_m[4]'", "repeats the first vertex"]),
    # self-crossing outlines (accepted before)
    ("[[1.0, -0.5], [2.0, -0.5], [2.0, 0.5], [1.0, 0.5]]", "[[1.0, -0.5], [2.0, 0.5], [2.0, -0.5], [1.0, 0.7]]",
     ["'obstacles[0].vertices_m'", "crosses itself", "vertex 0 to 1", "vertex 2 to 3"]),
    ("[[-1, -2], [6, -2], [6, 2], [-1, 2]]", "[[-1, -2], [6, -2], [-1, 2], [6, 3]]",
     ["'bounds.vertices_m'", "crosses itself"]),
    ("[[3.0, 2.0], [3.5, 2.0], [3.5, 2.5]]", "[[3.0, 2.0], [3.5, 2.0], [3.5, 2.5], [3.5, 1.5]]",
     ["'moving_obstacles[0].vertices_m'", "crosses itself"]),        # folds back along x = 3.5
    ("[[1.0, -0.5], [2.0, -0.5], [2.0, 0.5], [1.0, 0.5]]",             # two squares touching at a corner
     "[[1.0, -0.5], [1.5, 0.0], [2.0, -0.5], [2.0, 0.5], [1.5, 0.0], [1.0, 0.5]]",
     ["'obstacles[0].vertices_m'", "crosses itself"]),
    # moving obstacles
    ("velocity_mps = [0.0, -0.05]", "velocity_mps = [0.0]", ["'moving_obstacles[0].velocity_mps'"]),
    ("velocity_mps = [0.0, -0.05]", 'velocity_mps = ["0", 1]', ["'moving_obstacles[0].velocity_mps'"]),
    ("velocity_mps = [0.0, -0.05]", "velocity_mps = 0.5", ["'moving_obstacles[0].velocity_mps'"]),
    ("velocity_mps = [0.0, -0.05]", "velocity_mps = [true, 0.0]", ["'moving_obstacles[0].velocity_mps'"]),
    ("velocity_mps = [0.0, -0.05]\n", "", ["'moving_obstacles[0].velocity_mps'"]),
    ("velocity_mps = [0.0, -0.05]", "velocity_mps = [1e200, 0.0]",
     ["'moving_obstacles[0].velocity_mps'", "faster than 100"]),
    ("velocity_mps = [0.0, -0.05]", "velocity_mps = [80.0, 80.0]",
     ["'moving_obstacles[0].velocity_mps'", "faster than 100"]),
    ("[2.0, -0.5], [2.0, 0.5]", "[1e300, -0.5], [2.0, 0.5]", ["'obstacles[0].vertices_m[1]'", "out of range"]),
    ("[[-1, -2], [6, -2], [6, 2], [-1, 2]]", "[[-1, -2], [6, -2], [6, 2e6], [-1, 2]]",
     ["'bounds.vertices_m[2]'", "out of range"]),
    # vessel reference
    ('name = "test-basin"', 'name = "test-basin"\nvessel = 3', ["'vessel'", "path"]),
])
def test_a_malformed_scenario_names_file_and_key(tmp_path: Path, old: str, new: str, fragments: list[str]) -> None:
    assert old in GOOD, old
    expect(tmp_path, GOOD.replace(old, new, 1), *fragments)


def test_obstacles_must_be_an_array_of_tables(tmp_path: Path) -> None:
    block = '[[obstacles]]\nname = "rock"\nvertices_m = [[1.0, -0.5], [2.0, -0.5], [2.0, 0.5], [1.0, 0.5]]\n'
    assert block in GOOD
    text = GOOD.replace(block, "")
    expect(tmp_path, 'obstacles = 3\n' + text, "'obstacles'", "array of tables")


def test_a_vessel_with_a_bad_key_names_the_vessel_file(tmp_path: Path) -> None:
    from importlib import resources

    body = resources.files("autopilot").joinpath("data", "vessel.toml").read_text(encoding="utf-8")
    vp = tmp_path / "bad-boat.toml"
    vp.write_text(body.replace("w_u = 4e-4", "w_u = -4e-4"), encoding="utf-8")
    p = write(tmp_path, f'vessel = "{vp.name}"\n' + GOOD)
    with pytest.raises(ConfigError) as info:
        load_scenario(p)
    assert str(vp) in str(info.value) and "'noise.w_u'" in str(info.value)


def test_a_nonexistent_vessel_file_is_a_config_error_naming_it(tmp_path: Path) -> None:
    p = write(tmp_path, 'vessel = "boats/none.toml"\n' + GOOD)
    with pytest.raises(ConfigError) as info:
        load_scenario(p)
    msg = str(info.value)
    assert str(tmp_path / "boats" / "none.toml") in msg and "no such file" in msg and "\n" not in msg


def test_a_nonexistent_vessel_file_names_the_scenario_and_the_key(tmp_path: Path) -> None:
    expect(tmp_path, 'vessel = "boats/none.toml"\n' + GOOD, "'vessel'")


@pytest.mark.parametrize("value", ["[nan, 0.0]", "[0.0, inf]"])
def test_a_non_finite_velocity_is_rejected(tmp_path: Path, value: str) -> None:
    expect(tmp_path, GOOD.replace("velocity_mps = [0.0, -0.05]", f"velocity_mps = {value}"),
           "'moving_obstacles[0].velocity_mps'")


@pytest.mark.parametrize("ref", ["harbor", "builtin:nowhere"])
def test_an_unknown_builtin_or_missing_file(ref: str) -> None:
    with pytest.raises(ConfigError) as info:
        load_scenario(ref)
    assert "\n" not in str(info.value) and ("no such file" in str(info.value) or "no built-in" in str(info.value))


def test_a_malformed_toml_scenario_is_one_line(tmp_path: Path) -> None:
    expect(tmp_path, GOOD.replace("[goal]", "[goal"), "not valid TOML")


# ----------------------------------------------------------------------------------------------
# the command line
# ----------------------------------------------------------------------------------------------


def _riskpilot() -> list[str]:
    exe = Path(sys.executable).parent / "riskpilot"
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "riskpilot"]


BAD_CLI = {
    "zero-area": GOOD.replace("[[1.0, -0.5], [2.0, -0.5], [2.0, 0.5], [1.0, 0.5]]", "[[0, 0], [1, 1], [2, 2]]"),
    "self-crossing": GOOD.replace("[[1.0, -0.5], [2.0, -0.5], [2.0, 0.5], [1.0, 0.5]]",
                                  "[[1.0, -0.5], [2.0, 0.5], [2.0, -0.5], [1.0, 0.7]]"),
    "closed-ring": GOOD.replace("[[-1, -2], [6, -2], [6, 2], [-1, 2]]", "[[-1, -2], [6, -2], [6, 2], [-1, 2], [-1, -2]]"),
    "missing-goal": GOOD.replace("[goal]\nx_m = 4.0\ny_m = 0.0\nradius_m = 0.25\n", ""),
    "bad-toml": GOOD.replace("x_m = 4.0", "x_m = "),
    "bad-vessel": 'vessel = "none.toml"\n' + GOOD,
    "no-such-file": None,
}


def _scenario_file(tmp_path: Path, variant: str) -> Path:
    text = BAD_CLI[variant]
    return tmp_path / "scen.toml" if text is None else write(tmp_path, text)


@pytest.mark.parametrize("variant", ["zero-area", "no-such-file"])
def test_montecarlo_with_a_bad_scenario_exits_2_with_one_line(tmp_path: Path, variant: str) -> None:
    """A real process (about 2 s of imports each, so only two of them in the fast tier)."""
    p = _scenario_file(tmp_path, variant)
    res = subprocess.run([*_riskpilot(), "montecarlo", str(p), "--plan", "b", "--runs", "5", "--seed", "1"],
                         capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert res.returncode == 2, (res.stdout, res.stderr)
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("riskpilot: error: ") and str(p) in lines[0] and "Traceback" not in res.stderr
    assert res.stdout == ""


@pytest.mark.parametrize("variant", list(BAD_CLI))
def test_the_cli_entry_point_turns_every_bad_scenario_into_exit_2(tmp_path: Path, variant: str,
                                                                   capsys: pytest.CaptureFixture[str]) -> None:
    from riskpilot.cli import main

    p = _scenario_file(tmp_path, variant)
    rc = main(["montecarlo", str(p), "--plan", "b", "--runs", "5", "--seed", "1"])
    out, err = capsys.readouterr()
    assert rc == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("riskpilot: error: ") and str(tmp_path) in lines[0], err


@pytest.mark.parametrize(("variant", "fragment"), [
    ("self-crossing", "'obstacles[0].vertices_m' crosses itself (the edge from vertex 0 to 1 meets the edge from vertex 2"),
    ("closed-ring", "'bounds.vertices_m[4]' = [-1, -2] repeats the first vertex"),
])
def test_plan_names_a_crossed_or_closed_outline(tmp_path: Path, variant: str, fragment: str,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    """Both were accepted: the crossed outline planned around whatever its edges enclose, and the closed bounds
    ring gave NaN half-planes (two lines of numpy RuntimeWarning, then a plan)."""
    from riskpilot.cli import main

    p = _scenario_file(tmp_path, variant)
    assert main(["plan", str(p)]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1 and f"riskpilot: error: {p}: {fragment}" in err, err


@pytest.mark.parametrize("args", [["plan", ""], ["sim", "lockstep", " "], ["log", "summary", "x.mcap", "--scenario", ""]])
def test_an_empty_scenario_name_says_so(args: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """An empty name was the path '.': '.: is a directory, expected a TOML file'."""
    from riskpilot.cli import main

    if args[0] == "log":    # a real log, so that the scenario is what is refused
        assert main(["sim", "lockstep", "two-islands", "--max-time", "1", "--log", str(tmp_path / "x.mcap")]) == 1
        capsys.readouterr()
        args = [str(tmp_path / a) if a == "x.mcap" else a for a in args]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err == "riskpilot: error: the scenario name is empty; give a scenario TOML file or a built-in name " \
                  "(two-islands, harbour)\n", err


def test_a_file_with_a_byte_order_mark_says_so(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A BOM (Windows editors' 'UTF-8') was 'not valid TOML (Invalid statement (at line 1, column 1))'."""
    from riskpilot.cli import main

    p = tmp_path / "scen.toml"
    p.write_bytes(b"\xef\xbb\xbf" + GOOD.encode())
    assert main(["plan", str(p)]) == 2
    err = capsys.readouterr().err
    assert err == f"riskpilot: error: {p}: starts with a byte-order mark (BOM); save it as UTF-8 without one\n", err


def test_montecarlo_runs_a_plan_on_a_good_scenario(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import json

    from riskpilot.cli import main

    p = write(tmp_path, GOOD)
    assert main(["montecarlo", str(p), "--plan", "bb", "--runs", "20", "--seed", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["plan"] == "bb" and out["runs"] == 20 and out["dt_obs_s"] == 1.5
    assert out["duration_s"] == 10.0 and 0.0 <= out["p_hit_mc"] <= 1.0
    assert out["ci95"][0] <= out["p_hit_mc"] <= out["ci95"][1]


@pytest.mark.parametrize("args", [["--runs", "0", "--seed", "1"], ["--runs", "5", "--seed", "-3"],
                                  ["--runs", "x", "--seed", "1"]])
def test_bad_numbers_on_the_command_line_are_usage_errors(args: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    from riskpilot.cli import main

    with pytest.raises(SystemExit) as info:
        main(["montecarlo", "two-islands", "--plan", "b", *args])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and "riskpilot montecarlo: error:" in err


def test_the_goal_heading_is_optional(tmp_path: Path) -> None:
    """[goal] heading_deg (clockwise from north; absent: any heading) and heading_tol_deg (default 10)."""
    g = load_scenario(write(tmp_path, GOOD)).world.goal
    assert math.isnan(g.heading_rad) and not g.has_heading and g.heading_tol_rad == math.radians(10.0)
    g = load_scenario(write(tmp_path, GOOD.replace("radius_m = 0.25", "radius_m = 0.25\nheading_deg = -90"))).world.goal
    assert g.heading_rad == math.radians(-90.0) and g.has_heading and g.heading_tol_rad == math.radians(10.0)
    text = GOOD.replace("radius_m = 0.25", "radius_m = 0.25\nheading_deg = 45\nheading_tol_deg = 180")
    g = load_scenario(write(tmp_path, text)).world.goal
    assert g.heading_rad == math.radians(45.0) and g.heading_tol_rad == math.pi
