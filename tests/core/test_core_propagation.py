"""The risk predictor's initial state and whole-plan evaluation: the initial velocity becomes the first
velocity error, propagate_maneuver's sample times in open water and the closed loop's pull back to the
trim, and evaluate_plan chaining the same propagation."""

from __future__ import annotations

import numpy as np
from _core_helpers import open_world

from planner.maneuvers import make_trim
from planner.trims import TrimLibrary
from planner.world import Pose

# ----------------------------------------------------------------------------------------------
# initial state and whole-plan evaluation
# ----------------------------------------------------------------------------------------------


def test_the_initial_velocity_becomes_the_first_velocity_error(lib: TrimLibrary) -> None:
    from planner.risk import evaluate_plan, initial_state, propagate_maneuver

    nu0 = np.array([0.1, 0.02, -0.01])
    s0 = initial_state(nu0, np.array([0.01, -0.02, 0.03]), np.eye(6) * 1e-4)
    assert s0.t_s == 0.0 and s0.surv == 1.0 and s0.p_hit == 0.0
    np.testing.assert_array_equal(s0.ebar, [0, 0, 0, 0.01, -0.02, 0.03])
    m = make_trim(lib["b"], Pose(0.0, 0.0, 0.0), 5.0)
    samples: list = []
    s1 = propagate_maneuver(lib, open_world(), s0, m, 1.0, samples=samples)
    np.testing.assert_allclose(samples[0].ebar[0:3], nu0 - lib["b"].nu_r, atol=1e-15)   # the jump of 2.7
    np.testing.assert_allclose(samples[0].ebar[3:6], [0.01, -0.02, 0.03], atol=0)
    # a sample at the start, then one at each interval's test (open water: every grid point ties, the first one
    # at least dt_obs / 2 after the previous test wins), the last one at the end
    assert [round(s.t_s, 9) for s in samples] == [0.0, 0.25, 1.25, 2.25, 3.25, 5.0]
    assert s1.t_s == 5.0 and np.array_equal(s1.nu_ref, lib["b"].nu_r) and s1.surv == 1.0
    # the closed loop pulls the velocity error back towards zero
    assert np.abs(s1.ebar[0:3]).max() < 0.3 * np.abs(nu0 - lib["b"].nu_r).max()
    # evaluate_plan chains the same propagation
    m2 = make_trim(lib["a"], m.end, 5.0)
    s2 = propagate_maneuver(lib, open_world(), s1, m2, 1.0)
    risk = evaluate_plan(lib, open_world(), [m, m2], 1.0, start=s0)
    np.testing.assert_allclose(risk.final.ebar, s2.ebar, atol=1e-15)
    np.testing.assert_allclose(risk.final.Sigma, s2.Sigma, atol=1e-15)
    assert risk.duration_s == 10.0 and risk.p_hit == 0.0 and risk.cost_s == 10.0
    assert len(risk.samples) == 12

