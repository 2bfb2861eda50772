"""Maneuvers and plans: closed-form reference kinematics against integration, the aligning-turn
duration against dense sampling, plan codes round-tripping, and clear parse errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from autopilot.scenario import load_scenario
from planner.errors import PlanParseError
from planner.maneuvers import CROSSING, HEADING, TIME, advance, align_duration, make_trim, make_waypoint_maneuver
from planner.plan import Plan, parse_plan
from planner.trims import TrimDesign, TrimLibrary
from planner.waypoints import waypoint_library
from planner.world import Pose

TURNING = "acdfgi"


def integrate_pose(pose: Pose, nu: np.ndarray, tau: float) -> np.ndarray:
    def rhs(_t: float, y: np.ndarray) -> np.ndarray:
        c, s = math.cos(y[2]), math.sin(y[2])
        return np.array([c * nu[0] - s * nu[1], s * nu[0] + c * nu[1], nu[2]])

    sol = solve_ivp(rhs, (0.0, tau), [pose.x_m, pose.y_m, pose.psi_rad], method="DOP853", rtol=1e-12, atol=1e-13)
    return sol.y[:, -1]


@pytest.mark.parametrize("nu", [(0.15, 0.0, 0.0), (0.15, -0.045, 0.157), (0.0, 0.037, -0.157), (-0.15, 0.027, 0.157),
                                (0.3, 0.1, 1e-13), (0.2, 0.0, -2.0), (0.0, 0.0, 0.0)])
@pytest.mark.parametrize("tau", [0.0, 0.7, 5.0, 31.0])
def test_advance_is_the_integral_of_the_kinematics(nu: tuple[float, float, float], tau: float) -> None:
    start = Pose(1.5, -2.0, 2.4)
    p = advance(start, np.array(nu), tau)
    ref = integrate_pose(start, np.array(nu), tau) if tau > 0 else np.array([1.5, -2.0, 2.4])
    np.testing.assert_allclose([p.x_m, p.y_m, p.psi_rad], ref, rtol=0, atol=1e-9)


def test_maneuver_reference_and_end_agree_with_advance(lib: TrimLibrary) -> None:
    start = Pose(0.3, 0.2, -0.8)
    for letter in "abcdefghi":
        m = make_trim(lib[letter], start, 5.0)
        taus = np.linspace(0.0, 5.0, 11)
        ref = m.reference(taus)
        for k, t in enumerate(taus):
            p = advance(start, lib[letter].nu_r, float(t))
            np.testing.assert_allclose(ref[k], [p.x_m, p.y_m, p.psi_rad], atol=1e-14)
        np.testing.assert_allclose(ref[-1], [m.end.x_m, m.end.y_m, m.end.psi_rad], atol=1e-14)
        expected = HEADING if letter in "df" else TIME
        assert m.termination == expected, letter
        assert m.nu_r == tuple(lib[letter].nu_r)


def test_a_full_turn_in_place_returns_to_the_start(lib: TrimLibrary) -> None:
    d = lib["d"]
    period = 2 * math.pi / d.r_r
    p = advance(Pose(1.0, 2.0, 0.5), d.nu_r, period)
    assert (p.x_m, p.y_m) == pytest.approx((1.0, 2.0), abs=1e-12)
    assert p.psi_rad == pytest.approx(0.5 + 2 * math.pi, abs=1e-12)


# ----------------------------------------------------------------------------------------------
# align_duration
# ----------------------------------------------------------------------------------------------


def heading_error(trim: TrimDesign, start: Pose, target: np.ndarray, tau: np.ndarray) -> np.ndarray:
    m = make_trim(trim, start, 1.0)
    ref = m.reference(tau)
    bearing = np.arctan2(target[1] - ref[:, 1], target[0] - ref[:, 0])
    return (bearing - ref[:, 2] + np.pi) % (2 * np.pi) - np.pi


def first_alignment(trim: TrimDesign, start: Pose, target: np.ndarray, n: int = 40_000) -> float | None:
    """Smallest tau in [0, period) with zero heading-to-target error, by dense sampling + brentq."""
    period = 2 * math.pi / abs(trim.r_r)
    tau = np.linspace(0.0, period, n + 1)
    err = heading_error(trim, start, target, tau)
    if abs(err[0]) < 1e-12:
        return 0.0
    for k in range(n):
        a, b = err[k], err[k + 1]
        if a == 0.0:
            return float(tau[k])
        # a sign change through zero, not the +-pi wrap of pointing away
        if a * b < 0 and abs(a) < 1.0 and abs(b) < 1.0:
            return float(brentq(lambda t: float(heading_error(trim, start, target, np.array([t]))[0]),
                                tau[k], tau[k + 1], xtol=1e-13))
    return None


def _centre(trim: TrimDesign, start: Pose) -> np.ndarray:
    u, v, r = trim.nu_r
    c, s = math.cos(start.psi_rad), math.sin(start.psi_rad)
    return np.array([start.x_m + c * (-v / r) - s * (u / r), start.y_m + s * (-v / r) + c * (u / r)])


@pytest.mark.parametrize("letter", list(TURNING))
def test_align_duration_is_the_first_alignment_found_by_dense_sampling(lib: TrimLibrary, letter: str) -> None:
    trim = lib[letter]
    rng = np.random.default_rng(ord(letter))
    u, v, r = trim.nu_r
    no_go = abs(u / r)                                         # radius of the disc of unreachable targets
    checked = 0
    for _ in range(25):
        start = Pose(*rng.uniform(-2, 2, 2), rng.uniform(-math.pi, math.pi))
        c = _centre(trim, start)
        ang = rng.uniform(-math.pi, math.pi)
        target = c + rng.uniform(1.2 * no_go + 0.05, 6.0) * np.array([math.cos(ang), math.sin(ang)])
        tau = align_duration(trim, start, target)
        ref = first_alignment(trim, start, target)
        assert tau is not None and ref is not None, (letter, start, target)
        period = 2 * math.pi / abs(r)
        assert 0.0 <= tau < period
        assert tau == pytest.approx(ref, abs=1e-7), (letter, start, target)
        # at tau the bow points at the target (not the stern)
        assert abs(float(heading_error(trim, start, target, np.array([tau]))[0])) < 1e-9
        checked += 1
    assert checked == 25


def test_align_duration_is_zero_when_already_aligned(lib: TrimLibrary) -> None:
    trim = lib["a"]
    start = Pose(0.0, 0.0, 0.3)
    target = np.array([5 * math.cos(0.3), 5 * math.sin(0.3)])
    assert align_duration(trim, start, target) == pytest.approx(0.0, abs=1e-9)
    # just past alignment: nearly a full period
    behind = np.array([5 * math.cos(0.29), 5 * math.sin(0.29)])
    tau = align_duration(trim, start, behind)
    assert tau is not None and tau > 0.9 * 2 * math.pi / trim.r_r
    assert tau == pytest.approx(first_alignment(trim, start, behind), abs=1e-7)


@pytest.mark.parametrize("letter", ["a", "c", "g", "i"])
def test_a_target_inside_the_turning_circle_cannot_be_aligned(lib: TrimLibrary, letter: str) -> None:
    trim = lib[letter]
    start = Pose(0.5, -0.3, 1.1)
    c = _centre(trim, start)
    no_go = abs(trim.u_r / trim.r_r)
    rng = np.random.default_rng(1)
    for _ in range(10):
        ang = rng.uniform(-math.pi, math.pi)
        target = c + rng.uniform(0.0, 0.95 * no_go) * np.array([math.cos(ang), math.sin(ang)])
        assert align_duration(trim, start, target) is None
        assert first_alignment(trim, start, target, n=4000) is None   # dense sampling agrees
    assert align_duration(trim, start, c) is None
    assert align_duration(lib["b"], start, c + 3.0) is None            # a straight trim never aligns


def test_the_waypoint_maneuver_turns_then_runs_to_the_crossing_line(lib: TrimLibrary) -> None:
    start = Pose(0.0, 0.0, 0.0)
    target = np.array([3.0, 1.0])
    turn, leg = make_waypoint_maneuver(lib["a"], lib["b"], start, target, 7)
    assert turn.kind == "turn" and turn.termination == TIME and turn.letter == "a"
    assert turn.duration_s == pytest.approx(align_duration(lib["a"], start, target))
    assert leg.kind == "leg" and leg.termination == CROSSING and leg.waypoint == 7
    assert leg.start == turn.end and (leg.end.x_m, leg.end.y_m) == (3.0, 1.0)
    dist = math.hypot(3.0 - turn.end.x_m, 1.0 - turn.end.y_m)
    assert leg.duration_s == pytest.approx(dist / lib["b"].u_r, rel=1e-14)
    end = leg.reference(np.array([leg.duration_s]))[0]
    np.testing.assert_allclose(end[0:2], target, atol=1e-9)        # the leg heads straight at the waypoint
    assert make_waypoint_maneuver(lib["a"], lib["b"], start, _centre(lib["a"], start), 0) is None


# ----------------------------------------------------------------------------------------------
# plan codes
# ----------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def islands() -> tuple:
    sc = load_scenario("two-islands")
    lib = TrimLibrary(sc.vessel)
    wps = waypoint_library(sc.world, sc.vessel.planner.waypoint_buffer_m)
    return sc, lib, wps


def _same_plan(a: Plan, b: Plan) -> None:
    assert len(a.maneuvers) == len(b.maneuvers)
    for m, n in zip(a.maneuvers, b.maneuvers):
        assert (m.kind, m.letter, m.termination, m.waypoint, m.nu_r) == (n.kind, n.letter, n.termination, n.waypoint, n.nu_r)
        assert m.duration_s == pytest.approx(n.duration_s, abs=1e-12)
        assert (m.end.x_m, m.end.y_m, m.end.psi_rad) == pytest.approx((n.end.x_m, n.end.y_m, n.end.psi_rad), abs=1e-12)


tokens = st.lists(
    st.one_of(st.sampled_from(list("abcdefghi")),
              st.tuples(st.sampled_from(list(TURNING)), st.one_of(st.none(), st.integers(0, 4)))),
    min_size=1, max_size=6,
)


@settings(max_examples=60, deadline=None, database=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(toks=tokens)
def test_plan_codes_round_trip(islands: tuple, toks: list) -> None:
    sc, lib, wps = islands
    goal = len(wps) - 1
    text = "".join(t if isinstance(t, str) else f"({t[0]}w{'' if t[1] is None else t[1]})" for t in toks)
    try:
        plan = parse_plan(text, lib, sc.world.start, wps)
    except PlanParseError as exc:
        assert "cannot be reached" in str(exc)                  # the only legitimate failure here
        assume(False)
        return
    canonical = "".join(t if isinstance(t, str) else f"({t[0]}w{'' if t[1] in (None, goal) else t[1]})" for t in toks)
    assert plan.code() == canonical
    again = parse_plan(plan.code(), lib, sc.world.start, wps)
    assert again.code() == plan.code()
    _same_plan(plan, again)
    assert plan.paper_code() == "".join(t if isinstance(t, str) else f"({t[0]}w)" for t in toks)
    assert plan.duration_s == pytest.approx(sum(m.duration_s for m in plan.maneuvers))
    n_wp = sum(1 for t in toks if not isinstance(t, str))
    assert len(plan.maneuvers) == len(toks) + n_wp
    # the maneuvers chain: each starts where the previous one ends
    for a, b in zip(plan.maneuvers, plan.maneuvers[1:]):
        assert b.start == a.end


def test_the_papers_plan_parses_on_the_two_islands(islands: tuple) -> None:
    sc, lib, wps = islands
    plan = parse_plan("c(cw)c(aw)", lib, sc.world.start, wps)
    assert plan.code() == "c(cw)c(aw)" and plan.paper_code() == "c(cw)c(aw)"
    assert [m.kind for m in plan.maneuvers] == ["trim", "turn", "leg", "trim", "turn", "leg"]
    last = plan.maneuvers[-1]
    assert last.waypoint == len(wps) - 1 and (last.end.x_m, last.end.y_m) == (4.5, 0.0)
    rows = plan.reference(0.5)
    assert rows[0, 0] == 0.0 and rows[-1, 0] == pytest.approx(plan.duration_s)
    assert np.all(np.diff(rows[:, 0]) > 0)
    np.testing.assert_allclose(rows[-1, 1:3], [4.5, 0.0], atol=1e-9)
    # whitespace between tokens is allowed
    _same_plan(parse_plan(" c (cw) c(aw) ", lib, sc.world.start, wps), plan)


@pytest.mark.parametrize(("code", "fragments"), [
    ("", ["empty"]),
    ("   ", ["empty"]),
    ("abx", ["'x'", "position 2", "a trim letter"]),
    ("a(bw)", ["'b' does not turn"]),
    ("(ew)", ["'e' does not turn"]),
    ("(aw9)", ["waypoint 9 does not exist", "has 5"]),
    ("a(aw", ["cannot read", "'(aw'"]),
    ("(a)", ["cannot read"]),
    ("A", ["cannot read", "'A'"]),
    ("(aw-1)", ["cannot read"]),
])
def test_bad_codes_raise_plan_parse_error_with_a_clear_message(islands: tuple, code: str, fragments: list[str]) -> None:
    sc, lib, wps = islands
    with pytest.raises(PlanParseError) as info:
        parse_plan(code, lib, sc.world.start, wps)
    msg = str(info.value)
    assert "\n" not in msg
    for frag in fragments:
        assert frag in msg, (frag, msg)


def test_an_unreachable_waypoint_names_it(lib: TrimLibrary) -> None:
    start = Pose(0.0, 0.0, 0.0)
    wps = np.array([_centre(lib["a"], start), [5.0, 0.0]])
    with pytest.raises(PlanParseError, match=r"waypoint 0 at \(0\.29, 0\.95\) m cannot be reached by turning with 'a'"):
        parse_plan("(aw0)", lib, start, wps)
    with pytest.raises(PlanParseError, match="waypoint 1 does not exist"):
        parse_plan("(aw)", lib, start, wps[:1], goal_index=1)
