"""--start / --goal of plan, montecarlo and sim lockstep: the scenario's map from another pose or to another
goal, checked against the scenario loader's own field ranges; statuses without a plan say what they mean."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import pytest

from autopilot.scenario import load_scenario
from autopilot.scenario_args import with_start_goal
from planner.risk import evaluate_plan, initial_state
from planner.search import Status, plan_scenario
from planner.trims import TrimLibrary
from planner.world import Goal, Pose
from riskpilot.cli import main


def test_the_overrides_replace_start_velocity_and_goal_and_keep_the_rest() -> None:
    sc = load_scenario("two-islands")
    new = with_start_goal(sc, "-0.5,1,90,0.1,0,-5", ["2.5", "0"])
    assert new.world.start == Pose(-0.5, 1.0, math.radians(90.0))
    assert new.start_nu == (0.1, 0.0, math.radians(-5.0))
    assert new.world.goal == Goal(2.5, 0.0, sc.world.goal.radius_m)     # the radius stays the scenario's
    assert new.world.obstacles == sc.world.obstacles and new.vessel is sc.vessel and new.name == sc.name
    assert with_start_goal(sc, None, "1, -1, 0.4").world.goal == Goal(1.0, -1.0, 0.4)
    assert with_start_goal(sc, None, "1, -1, 0.4").world.start == sc.world.start
    assert with_start_goal(sc, None, None) is sc
    # a fourth number is the heading to arrive on (deg); without it any heading, the tolerance the scenario's
    headed = with_start_goal(sc, None, "1,-1,0.4,90").world.goal
    assert headed == Goal(1.0, -1.0, 0.4, math.radians(90.0), sc.world.goal.heading_tol_rad)
    tight = replace(sc, world=replace(sc.world, goal=replace(sc.world.goal, heading_rad=1.0, heading_tol_rad=0.1)))
    moved = with_start_goal(tight, None, "1,-1").world.goal
    assert math.isnan(moved.heading_rad) and moved.heading_tol_rad == 0.1 and moved.radius_m == sc.world.goal.radius_m
    # a new start without a velocity starts at rest
    assert with_start_goal(sc, "0 0 0", None).start_nu == (0.0, 0.0, 0.0)


def test_plan_from_another_start_to_another_goal_is_the_planners_plan_there(capsys) -> None:
    assert main(["plan", "two-islands", "--start=-0.5,1,0", "--goal", "1", "-1", "0.3", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    sc = load_scenario("two-islands")
    world = replace(sc.world, start=Pose(-0.5, 1.0, 0.0), goal=Goal(1.0, -1.0, 0.3))
    ref = plan_scenario(world, TrimLibrary(sc.vessel), nu0=(0.0, 0.0, 0.0))
    assert ref.plan is not None and out["plan"] == ref.plan.code() and out["duration_s"] == ref.duration_s
    assert out["maneuvers"][0]["start"] == [-0.5, 1.0, 0.0]
    x, y = out["maneuvers"][-1]["end"][:2]
    assert math.hypot(x - 1.0, y + 1.0) <= 0.3 + 1e-9


def test_montecarlo_flies_the_given_plan_from_the_given_start(capsys) -> None:
    assert main(["montecarlo", "two-islands", "--plan", "(aw)", "--start", "2.4", "0", "0", "--runs", "20",
                 "--seed", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    sc = with_start_goal(load_scenario("two-islands"), "2.4,0,0", None)
    from hil_sim.cli import plan_for

    trims = TrimLibrary(sc.vessel)
    plan, _ = plan_for(sc, trims, "(aw)", False)
    risk = evaluate_plan(trims, sc.world, list(plan.maneuvers), sc.vessel.planner.dt_obs_s, start=initial_state())
    assert out["p_hit_analytic"] == risk.p_hit and out["duration_s"] == round(plan.duration_s, 4)
    assert plan.maneuvers[0].start == Pose(2.4, 0.0, 0.0) and plan.duration_s < 15.0   # past the islands already


def test_a_start_inside_an_island_is_invalid_start_with_the_reason_and_a_plot(tmp_path: Path, capsys) -> None:
    png = tmp_path / "search.png"
    assert main(["plan", "two-islands", "--start", "1.9,0.29,0", "--plot", str(png)]) == 1
    out = capsys.readouterr().out
    assert "no plan: invalid_start" in out and Status.INVALID_START.reason in out
    assert "inside an obstacle" in Status.INVALID_START.reason
    assert png.stat().st_size > 10_000 and f"plot of the search written to {png}" in out
    assert main(["plan", "two-islands", "--goal", "1.9,0.29,0.01", "--json"]) == 1
    assert json.loads(capsys.readouterr().out)["status"] == "invalid_goal"


def test_montecarlo_without_a_plan_from_an_invalid_start_is_one_sentence(capsys) -> None:
    assert main(["montecarlo", "two-islands", "--start", "1.9,0.29,0", "--runs", "5", "--seed", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "invalid_start: the start is inside an obstacle" in err[0] and "--plan" not in err[0]


@pytest.mark.parametrize(("args", "fragment"), [
    (["--start", "1,2"], "--start '1,2': expected X_M,Y_M,HEADING_DEG[,U_MPS,V_MPS,R_DEG_S]"),
    (["--start", "1", "x", "3"], "--start '1 x 3': expected X_M,Y_M,HEADING_DEG"),
    (["--start", "1,,2"], "--start '1,,2': expected"),
    (["--start", "0,0,0,1"], "--start '0,0,0,1': expected"),
    (["--start", "1,nan,3"], "--start '1,nan,3': every number must be finite"),
    (["--start", "1e7,0,0"], "--start: 'start.x_m' = 1e+07 is out of range [-1e+06, 1e+06] m"),
    (["--start", "0,0,800"], "--start: 'start.heading_deg' = 800 is out of range [-720, 720] deg"),
    (["--goal", "1"], "--goal '1': expected X_M,Y_M[,RADIUS_M[,HEADING_DEG]]"),
    (["--goal", "1,1,0.2,90,5"], "--goal '1,1,0.2,90,5': expected X_M,Y_M[,RADIUS_M[,HEADING_DEG]]"),
    (["--goal", "1,1,0.2,800"], "--goal: 'goal.heading_deg' = 800 is out of range [-720, 720] deg"),
    (["--goal", "1,1,0.2,nan"], "--goal '1,1,0.2,nan': every number must be finite"),
    (["--goal", "1,1,0"], "--goal: 'goal.radius_m' = 0 is out of range [0.001, 1e+06] m"),
    (["--goal", "1,1,inf"], "--goal '1,1,inf': every number must be finite"),
])
@pytest.mark.parametrize("command", [["plan", "two-islands"], ["montecarlo", "two-islands", "--runs", "5",
                                                                "--seed", "1"], ["sim", "lockstep", "two-islands"]])
def test_a_start_or_goal_that_makes_no_sense_is_one_sentence(command: list[str], args: list[str], fragment: str,
                                                             capsys) -> None:
    assert main([*command, *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and fragment in err[0], err


def test_lockstep_flies_to_the_given_goal(capsys) -> None:
    assert main(["sim", "lockstep", "two-islands", "--goal", "1.2,-1.0", "--seed", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["reached_goal"] and not out["collided"] and out["time_s"] < 30.0


def test_number_lists_are_joined_so_a_leading_minus_is_not_an_option() -> None:
    from autopilot.scenario_args import number_lists_joined
    assert number_lists_joined(["plan", "x", "--start", "-1,2,90", "--json"]) == ["plan", "x", "--start=-1,2,90", "--json"]
    assert number_lists_joined(["--start", "-1,", "2,", "90", "--goal", "1", "-2"]) == ["--start=-1, 2, 90", "--goal=1 -2"]
    assert number_lists_joined(["--start", "1e-3,-2,90", "--json"]) == ["--start=1e-3,-2,90", "--json"]
    # as argparse's nargs="+" does, every word up to the next option (a wrong one is then named in one sentence)
    assert number_lists_joined(["--start", "-1", "x", "3", "-v"]) == ["--start=-1 x 3", "-v"]
    # the words at the end that are not numbers are the positionals (`plan --goal 3,0 two-islands`, options first);
    # one word stays with the option, to be named in its sentence
    assert number_lists_joined(["plan", "--goal", "3,0", "two-islands"]) == ["plan", "--goal=3,0", "two-islands"]
    assert number_lists_joined(["--start", "1", "2", "90", "a", "b"]) == ["--start=1 2 90", "a", "b"]
    assert number_lists_joined(["--start", "abc", "two-islands"]) == ["--start=abc", "two-islands"]
    # nothing numeric after the option: argparse says what is missing; after "--" nothing is touched
    assert number_lists_joined(["--start", "--json"]) == ["--start", "--json"]
    assert number_lists_joined(["--", "--start", "-1,2,3"]) == ["--", "--start", "-1,2,3"]


def test_options_before_the_scenario_plan_the_same(capsys) -> None:
    """`plan --goal 3,0 two-islands` (options first) said "the following arguments are required: scenario"."""
    assert main(["plan", "--goal", "3,0", "--start", "-0.5", "0", "0", "two-islands", "--json"]) == 0
    first = json.loads(capsys.readouterr().out)
    assert main(["plan", "two-islands", "--goal", "3,0", "--start", "-0.5", "0", "0", "--json"]) == 0
    last = json.loads(capsys.readouterr().out)
    assert first["plan"] == last["plan"] and first["maneuvers"][0]["start"] == [-0.5, 0.0, 0.0]
    assert first["goal_waypoint"] == [3.0, 0.0]
    assert main(["plan", "--start", "abc", "two-islands"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--start 'abc': expected X_M,Y_M,HEADING_DEG" in err[0], err


@pytest.mark.parametrize("spelling", [["--start", "-0.5,1,0"], ["--start", "-0.5,", "1,", "0"],
                                      ["--start", "-0.5", "1", "0"], ["--start=-0.5,1,0"], ["--start", "-0.5, 1, 0"]])
def test_every_spelling_of_a_start_with_a_leading_minus_plans_the_same(spelling: list[str], capsys) -> None:
    assert main(["plan", "two-islands", *spelling, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["maneuvers"][0]["start"] == [-0.5, 1.0, 0.0] and out["plan"] == "(cw2)(cw)"
