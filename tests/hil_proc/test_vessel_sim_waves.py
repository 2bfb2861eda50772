"""Regular waves: the RMS motion of the idle hull in VesselSim against the linear (RAO) prediction.

Prediction: the model linearised at rest, M nu_dot = A nu + F(t) with A = planner's jac_nu(0) M
(at nu = 0 the Coriolis and quadratic-drag slopes vanish, leaving -D_l), and the wave force of
the single component F(t) = [X sin th, Y sin th, N cos th], |X|, |Y|, |N| from
`WaveDisturbance.force_amplitudes(psi)` (signs from `force_coefficients`, for the phase of N
against Y).  As phasors at omega: F = [-j X, -j Y, N], nu = (j omega I - A)^-1 M^-1 F, and the RMS
of a sinusoid is |.| / sqrt(2); the heading's is |r| / (omega sqrt 2).

Tolerance 2 %, from the error budget of what the linear prediction leaves out (all with the
drift off, no process noise, thruster idle):
  * quadratic drag: y_vv |v| / (m_v omega) = 150 * 0.005 / (36 * 15.1) = 0.14 % (beam sea, the largest v);
  * the heading table (0.25 deg grid; the yaw oscillation is < 0.02 deg): < 0.5 % (docs/simulator.md);
  * the hull's own motion in the phase (k x_amp = 23 * 3e-4 = 0.7 % of a radian, second order in RMS);
  * RK2 at 200 Hz with the force held over each step: omega h = 0.075, amplitude error about
    (omega h)^2 / 24 = 0.02 %;
  * the start-up transient: the slowest pole (m_v / y_v = 1.2 s) has decayed by e^-8 after the 10 s
    discarded; the 30 s window holds exactly 72 wave periods, so the RMS has no leakage.
The prediction is for the motion at the wave frequency, so that is what is measured (the Fourier
coefficient at omega over the window); the idle hull also creeps in heading and position by
second-order mean effects (the Munk moment of the oscillating u v, the wave phase at the moving
hull) that a linear transfer function does not contain.  The whole RMS of the dominant velocity
axes equals the wave-frequency part within the same tolerance.  Measured errors: below 0.3 %, and 1.0 %
(the beam-sea heading, the smallest motion, where the slow creep leaks into the window most)
(printed with -s).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.config import load_vessel
from hil_sim.sim_config import parse_sim
from hil_sim.vessel_sim import VesselSim
from hil_sim.waves import WaveDisturbance, force_coefficients
from planner.model import VesselModel

VESSEL = load_vessel(None)
PAPER_WAVE = {"kind": "regular", "freq_hz": 2.4, "height_m": 0.02, "wavelength_m": 0.27,
              "direction_from_deg": 270.0}
TOL = 0.02


def linear_rms(dist: WaveDisturbance, psi: float) -> tuple[np.ndarray, float]:
    """Predicted RMS of (u, v, r) and of the heading, for the idle hull at heading psi."""
    amp = dist.force_amplitudes(psi)[:, 0]
    SX, SY, CN, _ = force_coefficients(dist.comp, dist.hull, dist.params, [psi])
    sign = np.sign([SX[0, 0], SY[0, 0], CN[0, 0]])
    np.testing.assert_allclose(amp, np.abs([SX[0, 0], SY[0, 0], CN[0, 0]]))
    F = np.array([-1j * sign[0] * amp[0], -1j * sign[1] * amp[1], sign[2] * amp[2]])
    model = VesselModel(VESSEL.model)
    A = model.jac_nu(np.zeros(3))
    w = float(dist.comp.omega_rad_s[0])
    nu = np.linalg.solve(1j * w * np.eye(3) - A, F / model.m)
    rms = np.abs(nu) / math.sqrt(2.0)
    return rms, float(rms[2] / w)


def first_harmonic_rms(t_s: np.ndarray, x: np.ndarray, omega: float) -> np.ndarray:
    """RMS of the part of each column of x at frequency omega: |2 mean(x e^{-j omega t})| / sqrt(2)
    (exact for a window of whole periods)."""
    c = 2.0 * np.mean(x * np.exp(-1j * omega * t_s)[:, None], axis=0)
    return np.abs(c) / math.sqrt(2.0)


@pytest.mark.parametrize("heading_deg", [0.0, 30.0, 45.0, 60.0, 90.0])
def test_regular_wave_rms_motion_matches_the_linear_prediction(heading_deg: float) -> None:
    cfg = parse_sim({"waves": PAPER_WAVE, "wave_forces": {"drift_coeff": 0.0}}, "test")
    psi0 = math.radians(heading_deg)
    sim = VesselSim(VESSEL, cfg, process_noise=False, start=(0.0, 0.0, psi0))
    assert isinstance(sim.disturbance, WaveDisturbance)
    sim.command(0.0, 0.0, False, 0)
    sim.advance_to(10_000_000_000)           # transient
    rec, ts = [], []
    for k in range(1, 6001):                 # 30 s = 72 periods at 2.4 Hz, every plant step
        sim.advance_to(10_000_000_000 + k * sim.h_ns)
        rec.append((sim.u, sim.v, sim.r, sim.psi))
        ts.append(sim.t_ns * 1e-9)
    a, t = np.array(rec), np.array(ts)
    omega = float(sim.disturbance.comp.omega_rad_s[0])
    got = first_harmonic_rms(t, a, omega)
    # linearise at the heading the idle hull actually holds: the start-up transient leaves it a
    # fraction of a degree off psi0, and near the beam N is steep in psi (8 N m/rad)
    psi_op = float(a[:, 3].mean())
    nu_rms, psi_rms = linear_rms(sim.disturbance, psi_op)
    pred = np.array([*nu_rms, psi_rms])
    print(f"\nheading {heading_deg:4.0f} deg: RMS at the wave frequency (linear prediction) "
          + "  ".join(f"{n} {g:.3e} ({p:.3e})" for n, g, p in zip(("u", "v", "r", "psi"), got, pred)))
    for name, g, p in zip(("u", "v", "r", "psi"), got, pred):
        assert g == pytest.approx(p, rel=TOL, abs=1e-9), name
    # the whole velocity RMS is that of the wave-frequency motion for the dominant axes
    total = a[:, :3].std(axis=0)
    big = nu_rms > 0.1 * nu_rms.max()
    np.testing.assert_allclose(total[big], nu_rms[big], rtol=TOL)
    if heading_deg == 0.0:   # beam sea: sway dominates (X = N = 0 for the symmetric box exactly abeam)
        assert nu_rms[1] > 10.0 * max(nu_rms[0], nu_rms[2])
    if heading_deg == 90.0:  # following sea: surge only
        assert nu_rms[1] < 1e-12 and nu_rms[2] < 1e-12
