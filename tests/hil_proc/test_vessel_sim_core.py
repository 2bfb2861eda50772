"""VesselSim: bit-identical trajectories (hash), the same equations as hil_sim.plant, current, noise, grid, actuator."""

from __future__ import annotations

import hashlib
import math
import struct
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from _hil_helpers import REPO

from autopilot.config import load_vessel
from hil_sim.plant import AzimuthThruster, Plant
from hil_sim.sim_config import build_disturbance, parse_sim
from hil_sim.vessel_sim import VesselSim
from planner.errors import ConfigError

VESSEL = load_vessel(None)
H_NS = 5_000_000

SEA = {"seed": 7, "waves": {"kind": "jonswap", "hs_m": 0.02, "tp_s": 0.6, "n_components": 50,
                            "direction_from_deg": 240.0},
       "current": {"speed_mps": 0.03, "direction_to_deg": 30.0},
       "gnss": {"bias_walk_m_sqrt_s": 0.001, "dropout_prob": 0.1}, "dvl": {"enabled": True}}


def fly_hash(seed: int | None = None, seconds: float = 30.0) -> str:
    """sha256 of a 30 s lockstep run: the state at every 50 ms control cycle and every output's fields."""
    sim = VesselSim(VESSEL, parse_sim(SEA, "test"), seed)
    h = hashlib.sha256()
    for k in range(int(seconds * 20)):
        t = k * 50_000_000
        for item in sim.poll_outputs(t):
            h.update(repr(item).encode())
        h.update(struct.pack("<10d", *sim.state_vector()))
        thrust = 3.0 + 2.0 * math.sin(0.3 * k * 0.05)
        sim.command(thrust, 0.4 * math.sin(0.1 * k * 0.05), True, t)
        h.update(struct.pack("<5d", *(lambda s: (s.thrust_n, s.rpm, s.azimuth_rad, s.temperature_c,
                                                 float(s.fault)))(sim.thruster_status())))
    return h.hexdigest()


def test_same_seed_same_trajectory_bit_for_bit_and_another_seed_differs() -> None:
    a, b = fly_hash(), fly_hash()
    assert a == b
    assert fly_hash(8) != a
    assert fly_hash(7) == a  # the explicit seed equal to the config's is the same run


def test_same_hash_in_a_fresh_interpreter() -> None:
    here = str(Path(__file__).parent)
    code = f"import sys; sys.path.insert(0, {here!r}); from test_vessel_sim_core import fly_hash; print(fly_hash())"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, timeout=120,
                         env={"PYTHONHASHSEED": "123", "PATH": ""})
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == fly_hash()


def test_integrates_the_same_equations_as_plant_and_azimuth_thruster() -> None:
    """No current, no noise, paper waves: VesselSim (floats) == Plant.step + AzimuthThruster.step (numpy)."""
    sim_cfg = parse_sim({"waves": {"kind": "regular"}}, "test")
    sim = VesselSim(VESSEL, sim_cfg, process_noise=False, start=(0.3, -0.2, 0.5), nu0=(0.1, 0.0, 0.0))
    plant = Plant(VESSEL.model, VESSEL.noise.W(), 1, np.random.default_rng(0))
    plant.reset(np.array([0.1, 0.0, 0.0]), np.array([0.3, -0.2]), np.array(0.5))
    thr = AzimuthThruster(VESSEL.thruster, 1)
    dist = build_disturbance(sim_cfg, VESSEL)
    h = H_NS * 1e-9
    worst = 0.0
    for k in range(3000):   # 15 s with a changing command: lag, slew and the wrap of the azimuth
        cmd = (5.0 * math.sin(0.002 * k), 3.0 * math.sin(0.004 * k), True)
        sim.command(*cmd, k * H_NS)
        force = thr.step(np.array([cmd[0]]), np.array([cmd[1]]), h)
        st = plant.state
        extra = dist.extra_forces(k * H_NS, st.pos, st.psi)
        plant.step(force, h, extra=extra, noise=np.zeros((1, 3)))
        sim.advance_to((k + 1) * H_NS)
        ref = (*st.pos[0], st.psi[0], *st.nu[0], thr.thrust_n[0], thr.azimuth_rad[0])
        got = (sim.x, sim.y, sim.psi, sim.u, sim.v, sim.r, sim.thrust_n, sim.azimuth_rad)
        worst = max(worst, max(abs(a - b) for a, b in zip(ref, got)))
    assert worst < 1e-9, worst


def _steady(sim: VesselSim, thrust: float, seconds: float) -> None:
    sim.command(thrust, 0.0, thrust != 0.0, sim.t_ns)
    sim.advance_to(sim.t_ns + round(seconds * 1e9))


def test_current_is_a_relative_velocity_in_the_damping() -> None:
    """Idle in a current: the hull drifts with it.  Under thrust: the speed through the water is the same
    with and without a following current, so the speed over ground differs by the current."""
    cur = {"current": {"speed_mps": 0.1, "direction_to_deg": 90.0}}
    sim = VesselSim(VESSEL, parse_sim(cur, "t"), process_noise=False)
    _steady(sim, 0.0, 60.0)
    c, s = math.cos(sim.psi), math.sin(sim.psi)   # (the sway transient turns the hull a little: n_v v_r)
    assert c * sim.u - s * sim.v == pytest.approx(0.0, abs=1e-4)
    assert s * sim.u + c * sim.v == pytest.approx(0.1, abs=1e-4)
    x0, y0 = sim.x, sim.y
    _steady(sim, 0.0, 10.0)
    assert (sim.y - y0) / 10.0 == pytest.approx(0.1, abs=1e-4) and abs(sim.x - x0) < 1e-3
    calm = VesselSim(VESSEL, parse_sim({}, "t"), process_noise=False)
    follow = VesselSim(VESSEL, parse_sim({"current": {"speed_mps": 0.1, "direction_to_deg": 0.0}}, "t"),
                       process_noise=False)
    _steady(calm, 3.0, 60.0)
    _steady(follow, 3.0, 60.0)
    assert follow.u - calm.u == pytest.approx(0.1, abs=1e-4)
    assert calm.u == pytest.approx(0.3, abs=1e-6)   # 4 u + 20 u^2 = 3


def test_process_noise_has_the_spectral_density_of_the_vessel_config() -> None:
    sim = VesselSim(VESSEL, parse_sim({}, "t"), seed=3)
    prev = (sim.u, sim.v, sim.r)
    inc = []
    for k in range(1, 40001):
        sim.advance_to(k * H_NS)
        inc.append((sim.u - prev[0], sim.v - prev[1], sim.r - prev[2]))
        prev = (sim.u, sim.v, sim.r)
    var = np.var(np.array(inc), axis=0)
    W = np.array([VESSEL.noise.w_u, VESSEL.noise.w_v, VESSEL.noise.w_r])
    # 40 000 samples: the sample variance has a relative sd of sqrt(2/40000) = 0.7 %; 4 % covers the damping
    np.testing.assert_allclose(var / (W * 0.005), 1.0, atol=0.04)


def test_fixed_grid_and_time_rules() -> None:
    sim = VesselSim(VESSEL, parse_sim({}, "t"))
    assert sim.h_ns == H_NS
    sim.advance_to(1_234_567_891)
    assert sim.t_ns == 1_230_000_000 and sim.steps == 246
    with pytest.raises(ValueError, match="backwards"):
        sim.advance_to(1_000_000_000)
    assert VesselSim(VESSEL, parse_sim({}, "t"), step_hz=1000).h_ns == 1_000_000
    for bad in (50.0, 20_000.0, 300.0 + 1e-7, 333.0):
        with pytest.raises(ConfigError):
            VesselSim(VESSEL, parse_sim({}, "t"), step_hz=bad)


def test_thruster_lag_slew_and_range_and_status() -> None:
    sim = VesselSim(VESSEL, parse_sim({}, "t"), process_noise=False)
    sim.command(8.0, math.pi / 2, True, 0)
    sim.advance_to(100_000_000)   # one time constant (0.1 s)
    st = sim.thruster_status()
    assert st.thrust_n == pytest.approx(8.0 * (1 - math.exp(-1.0)), rel=1e-6)
    assert st.azimuth_rad == pytest.approx(math.radians(18.0), abs=1e-9)   # 180 deg/s for 0.1 s
    assert st.rpm == pytest.approx(600.0 * math.sqrt(st.thrust_n)) and st.enabled
    sim.advance_to(600_000_000)
    assert sim.azimuth_rad == pytest.approx(math.pi / 2, abs=1e-12)
    sim.command(8.0, 0.0, False, sim.t_ns)   # disabled: thrust decays to zero
    sim.advance_to(2_000_000_000)
    assert abs(sim.thrust_n) < 1e-5 and not sim.thruster_status().enabled
    narrow = replace(VESSEL, thruster=replace(VESSEL.thruster, azimuth_limit_deg=60.0, reverse_thrust=False))
    sim = VesselSim(VESSEL, parse_sim({}, "t"), plant_vessel_cfg=narrow, process_noise=False)
    sim.command(-5.0, 2.0, True, 0)
    sim.advance_to(2_000_000_000)
    assert sim.azimuth_rad == pytest.approx(math.radians(60.0)) and sim.thrust_n == 0.0


def test_model_mismatch_uses_the_plant_vessel() -> None:
    heavy = replace(VESSEL, model=replace(VESSEL.model, m_u_kg=2 * VESSEL.model.m_u_kg, x_uu=40.0))
    same = VesselSim(VESSEL, parse_sim({}, "t"), process_noise=False)
    other = VesselSim(VESSEL, parse_sim({}, "t"), plant_vessel_cfg=heavy, process_noise=False)
    for s in (same, other):
        _steady(s, 3.0, 60.0)
    assert other.vessel_cfg is VESSEL and other.plant_cfg is heavy
    assert same.u == pytest.approx(0.3, abs=1e-6)
    assert other.u == pytest.approx((-4 + math.sqrt(16 + 480)) / 80, abs=1e-3)   # 4 u + 40 u^2 = 3


def test_replayed_disturbance_gives_bit_identical_runs() -> None:
    cfg = {"waves": {"kind": "replay", "file": str(REPO / "hil_sim" / "data" / "waves_paper_60s.npz")}}
    runs = []
    for _ in range(2):
        sim = VesselSim(VESSEL, parse_sim(cfg, "t"), process_noise=False)
        sim.command(2.0, 0.2, True, 0)
        traj = []
        for k in range(1, 201):
            sim.advance_to(k * 50_000_000)
            traj.append(sim.state_vector())
        runs.append(np.array(traj))
    assert runs[0].tobytes() == runs[1].tobytes()
    assert np.ptp(runs[0][:, 5]) > 1e-4  # the recorded forces move the hull
