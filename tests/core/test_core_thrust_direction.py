"""A trim the thruster cannot push for is refused at load: one azimuthing thruster with a limited azimuth range
and no reverse thrust cannot hold the steady force of reversing or turning-in-place trims.  Before, the planner
used them anyway (a 30 deg, no-reverse vessel got plan 'h(aw)' at P(hit) 0.0000 and collided in the SIL at
38 s: the allocator saturated, and the risk was not the one planned)."""

from __future__ import annotations

import dataclasses
import math
import re
import tomllib

import pytest

from autopilot.config import builtin_text, load_vessel
from autopilot.scenario import load_scenario
from hil_sim.lockstep import run_mission, waves_config
from planner.errors import ModelError
from planner.schema import toml_literal
from planner.search import Planner
from planner.trims import TrimLibrary, force_reachable
from planner.vessel import vessel_from_dict
from riskpilot.cli import main


def _narrow(limit_deg: float, reverse: bool, **planner: str):
    v = load_vessel()
    v = dataclasses.replace(v, thruster=dataclasses.replace(v.thruster, azimuth_limit_deg=limit_deg,
                                                              reverse_thrust=reverse))
    return v.with_planner(**planner) if planner else v


@pytest.mark.parametrize("fx, fy, limit, reverse, ok", [
    (1.0, 0.0, 1.0, False, True),                   # straight ahead is always in range
    (0.0, 0.0, 1.0, False, True),                   # no force at all (trim e)
    (-1.0, 0.0, 179.0, False, False),               # straight astern: not without reverse or a full circle
    (-1.0, 0.0, 180.0, False, True),                # full circle: turn the pod round
    (-1.0, 0.0, 1.0, True, True),                   # reverse thrust at azimuth 0
    (1.0, 1.0, 45.0, False, True),                  # on the limit
    (1.0, 1.0, 44.9, False, False),
    (-1.0, 1.0, 45.0, True, True),                  # 135 deg = reverse at -45
    (-1.0, 1.0, 44.9, True, False),
    (0.0, -1.0, 89.9, True, False),                 # sideways: reverse does not help
])
def test_force_reachable(fx, fy, limit, reverse, ok) -> None:
    assert force_reachable(fx, fy, limit, reverse) is ok


def test_a_narrow_thruster_refuses_the_trims_it_cannot_push_for() -> None:
    """The built-in vessel's steady forces: a/c at -/+32 deg, d/f at -/+78 deg, g/i at -/+128 deg, h at 180 deg."""
    with pytest.raises(ModelError, match=r"trims 'a' at -32 deg, 'c' at 32 deg, 'd' at -78 deg, 'f' at 78 deg, "
                                         r"'g' at -128 deg, 'h' at 180 deg, 'i' at 128 deg .*azimuth_limit_deg 30, "
                                         r"reverse_thrust false\): remove them from planner.trims and "
                                         r"planner.turn_trims \(trims within reach: 'be'\)"):
        TrimLibrary(_narrow(30.0, False))
    with pytest.raises(ModelError, match=r"trims 'g' at -128 deg, 'h' at 180 deg, 'i' at 128 deg .*remove them "
                                         r"from planner.trims \(trims within reach: 'abcdef'\)"):
        TrimLibrary(_narrow(80.0, False))
    with pytest.raises(ModelError, match=r"trims 'd' at -78 deg, 'f' at 78 deg .*reverse_thrust true.*'abceghi'"):
        TrimLibrary(_narrow(60.0, True))
    for limit, reverse in ((180.0, False), (180.0, True), (130.0, True)):
        TrimLibrary(_narrow(limit, reverse))          # every trim within reach
    assert TrimLibrary(_narrow(80.0, False, trims="abcdef")).cfg.planner.trims == "abcdef"


def test_a_narrow_thruster_is_one_sentence_through_the_cli(tmp_path, capsys) -> None:
    data = tomllib.loads(builtin_text("vessel.toml"))
    data["thruster"]["azimuth_limit_deg"], data["thruster"]["reverse_thrust"] = 60.0, False
    text = "\n".join(f"[{sec}]\n" + "\n".join(f"{k} = {toml_literal(v)}" for k, v in tab.items())
                     for sec, tab in data.items())
    (tmp_path / "narrow.toml").write_text(text)
    vessel_from_dict(data, "narrow.toml")            # the file itself is valid: the trims are what is refused
    (tmp_path / "s.toml").write_text('name = "s"\nvessel = "narrow.toml"\n[start]\nx_m = 0.0\ny_m = 0.0\n'
                                     'heading_deg = 0.0\n[goal]\nx_m = 3.0\ny_m = 0.0\nradius_m = 0.3\n')
    assert main(["plan", str(tmp_path / "s.toml")]) != 0
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "'d' at -78 deg" in err and "(trims within reach: 'abce')" in err
    (tmp_path / "s.toml").write_text((tmp_path / "s.toml").read_text() + '[planner]\ntrims = "abce"\n')
    assert main(["plan", str(tmp_path / "s.toml")]) == 0
    capsys.readouterr()


def test_a_narrow_no_reverse_vessel_flies_two_islands_with_the_trims_it_can_push_for() -> None:
    """Two-islands started facing north, the goal to the east: the built-in vessel reverses and turns (plan
    'gghhhgh').  At 60 deg and no reverse, with planner.trims 'abce', the plan turns with the trims the thruster
    can push for ('(cw)'), and the lockstep SIL (whose plant clips the azimuth and refuses reverse thrust the same way)
    flies it to the goal in the paper's waves without collision."""
    sc = load_scenario("two-islands")
    sc = dataclasses.replace(sc, world=dataclasses.replace(sc.world, start=dataclasses.replace(
        sc.world.start, psi_rad=0.5 * math.pi)))
    full = Planner(TrimLibrary(sc.vessel)).plan(sc.world)
    assert full.plan is not None and full.plan.code() == "gghhhgh"
    sc = dataclasses.replace(sc, vessel=_narrow(60.0, False, trims="abce"))
    res = Planner(TrimLibrary(sc.vessel)).plan(sc.world)
    assert res.status.value == "exact" and res.plan is not None
    code = res.plan.code()
    assert set(re.sub(r"\d", "", code)) - set("()w") <= set("abce") and ("a" in code or "c" in code), code
    r = run_mission(sc, waves_config("paper", 1), 1)
    assert r.reached_goal and not r.collided, r.summary()
    assert r.min_clearance_m > 0.0
