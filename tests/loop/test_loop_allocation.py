"""Allocation: never beyond the thrust limit, the azimuth range or the slew limit; reverse thrust instead of
180 deg slews; the force reported is the force the command produces."""

from __future__ import annotations

import dataclasses
import math

from hypothesis import given, settings
from hypothesis import strategies as st

from autopilot.allocation import DEADBAND_N, Allocator, produced_force
from autopilot.config import load_vessel
from planner.geometry import wrap_pi

BASE = load_vessel(None).thruster
forces = st.floats(-50.0, 50.0, allow_nan=False)
params = st.builds(
    lambda lim, rate, rev, tmax: dataclasses.replace(BASE, azimuth_limit_deg=lim, azimuth_rate_deg_s=rate,
                                                     reverse_thrust=rev, max_thrust_n=tmax),
    st.sampled_from([180.0, 90.0, 45.0]), st.floats(10.0, 720.0), st.booleans(), st.floats(0.5, 20.0))


@settings(max_examples=150, deadline=None)
@given(p=params, seq=st.lists(st.tuples(forces, forces), min_size=1, max_size=30), dt=st.floats(0.005, 0.2))
def test_allocation_never_exceeds_thrust_azimuth_or_slew(p, seq, dt):
    al = Allocator(p)
    lim = math.radians(p.azimuth_limit_deg)
    for fx, fy in seq:
        a0 = al.azimuth_rad
        out = al.allocate(fx, fy, dt)
        assert abs(out.thrust_n) <= p.max_thrust_n + 1e-12
        if not p.reverse_thrust:
            assert out.thrust_n >= 0.0
        if p.azimuth_limit_deg < 180.0:
            assert abs(out.azimuth_rad) <= lim + 1e-12
            step = out.azimuth_rad - a0
        else:
            step = wrap_pi(out.azimuth_rad - a0)
        assert abs(step) <= math.radians(p.azimuth_rate_deg_s) * dt + 1e-9
        fxp, fyp = produced_force(out.thrust_n, out.azimuth_rad)
        assert math.isclose(fxp, out.force_x_n, abs_tol=1e-12) and math.isclose(fyp, out.force_y_n, abs_tol=1e-12)


@settings(max_examples=200, deadline=None)
@given(fx=forces, fy=forces)
def test_reachable_request_is_met_exactly(fx, fy):
    p = dataclasses.replace(BASE, azimuth_rate_deg_s=1e6, max_thrust_n=100.0)
    out = Allocator(p).allocate(fx, fy, 0.05)
    tol = 1e-9 if math.hypot(fx, fy) >= DEADBAND_N else DEADBAND_N   # tiny requests do not slew
    assert math.isclose(out.force_x_n, fx, abs_tol=tol) and math.isclose(out.force_y_n, fy, abs_tol=tol)


def test_force_reversal_uses_reverse_thrust_not_a_half_turn():
    al = Allocator(dataclasses.replace(BASE, reverse_thrust=True))
    al.allocate(3.0, 0.0, 0.05)
    out = al.allocate(-3.0, 0.0, 0.05)
    assert out.azimuth_rad == 0.0 and out.thrust_n == -3.0 and not out.limited


def test_without_reverse_a_reversal_slews_and_gives_no_wrong_way_thrust():
    al = Allocator(dataclasses.replace(BASE, reverse_thrust=False, azimuth_rate_deg_s=180.0))
    al.allocate(3.0, 0.0, 0.05)
    out = al.allocate(-3.0, 0.0, 0.05)
    assert abs(out.azimuth_rad) == math.radians(9.0)
    assert out.thrust_n == 0.0 and out.limited


def test_zero_request_keeps_the_azimuth_and_nan_is_zero_thrust():
    al = Allocator(BASE, azimuth_rad=0.4)
    assert math.isclose(al.allocate(0.0, 0.0, 0.05).azimuth_rad, 0.4, abs_tol=1e-12)
    out = al.allocate(math.nan, 1.0, 0.05)
    assert out.thrust_n == 0.0 and out.limited


def test_saturation_keeps_the_direction():
    al = Allocator(dataclasses.replace(BASE, azimuth_rate_deg_s=1e6))
    out = al.allocate(30.0, 40.0, 0.05)
    assert math.isclose(abs(out.thrust_n), BASE.max_thrust_n)
    assert math.isclose(math.atan2(out.force_y_n, out.force_x_n), math.atan2(40.0, 30.0), abs_tol=1e-12)
