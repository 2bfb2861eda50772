"""Lockstep plant speed: simulated seconds per wall-clock second of one VesselSim.

Run: python bench/bench_sim.py [--sim-s 3600] [--sea paper|jonswap|replay|calm] [--all]

The default case is the issue's figure: a 1-hour (3600 s) run at the 200 Hz internal step with the
paper's regular waves (2.4 Hz, 2 cm, 0.27 m, beam sea), the default sensors (GNSS 5 Hz, compass
10 Hz, gyro 50 Hz), 50 Hz odometry and the vessel's process noise, driven the way a lockstep
loop drives it: every 50 ms (20 Hz) it polls the outputs and sends a thruster command from a
simple speed/heading hold.  Prints the factor (target >= 300x real time) and the cost per step;
also the factor on this process's CPU time, which is the honest figure on a shared, loaded machine
(the wall figure is what an unloaded core gives only when the two agree).
The full autopilot-in-the-loop factor is measured by the lockstep bench, not here.
Also prints the cost of one wave-force evaluation of a 200-component irregular sea (target < 30 us: at
200 Hz that is 0.6 % of a core per vessel).
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path
from typing import Any

from autopilot.clock import MonotonicClock
from autopilot.config import load_vessel
from hil_sim.sea import irregular_sea
from hil_sim.sim_config import parse_sim
from hil_sim.vessel_sim import VesselSim
from hil_sim.waves import BoxHull, WaveDisturbance

REPO = Path(__file__).resolve().parent.parent
SEAS: dict[str, dict[str, Any]] = {
    "paper": {"waves": {"kind": "regular", "freq_hz": 2.4, "height_m": 0.02, "wavelength_m": 0.27,
                        "direction_from_deg": 270.0}},
    "jonswap": {"waves": {"kind": "jonswap", "hs_m": 0.02, "tp_s": 0.6, "n_components": 200}},
    "replay": {"waves": {"kind": "replay", "file": str(REPO / "hil_sim" / "data" / "waves_paper_60s.npz"),
                         "replay_end": "repeat"}},
    "calm": {"gnss": {"enabled": False}, "heading": {"enabled": False}, "gyro": {"enabled": False}},
}
CYCLE_NS = 50_000_000


def run(sea: str, sim_s: float) -> dict[str, float]:
    vessel = load_vessel(None)
    sim = VesselSim(vessel, parse_sim({"seed": 1, **SEAS[sea]}, "bench"), None)
    clock = MonotonicClock()
    n_cycles = int(sim_s * 1e9 / CYCLE_NS)
    outputs = 0
    t0, c0 = clock.now_ns(), time.process_time_ns()
    for k in range(n_cycles + 1):
        t = k * CYCLE_NS
        outputs += len(sim.poll_outputs(t))
        # speed / heading hold: 0.15 m/s on a slowly turning heading (keeps the hull in the waves)
        psi_ref = 0.05 * k * CYCLE_NS * 1e-9
        e_psi = (psi_ref - sim.psi + math.pi) % (2 * math.pi) - math.pi
        thrust = 1.0 + 10.0 * (0.15 - sim.u)
        sim.command(thrust, -1.5 * e_psi, True, t)
    wall = (clock.now_ns() - t0) * 1e-9
    cpu = (time.process_time_ns() - c0) * 1e-9
    return {"sim_s": sim.t_ns * 1e-9, "wall_s": wall, "factor": sim.t_ns * 1e-9 / wall,
            "cpu_s": cpu, "cpu_factor": sim.t_ns * 1e-9 / cpu,
            "us_per_step": wall / sim.steps * 1e6, "steps": sim.steps, "outputs": outputs}


def wave_force_cost_s(repeats: int = 5, steps: int = 2000) -> float:
    """Best-of-`repeats` cost of one WaveDisturbance.forces call, 200-component JONSWAP sea (s)."""
    dist = WaveDisturbance(irregular_sea(0.03, 0.6, seed=1), BoxHull.from_vessel(load_vessel(None), 0.05))
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        for k in range(steps):
            dist.forces(k * 10_000_000, 0.1, 0.2, 0.3)
        best = min(best, (time.perf_counter() - t0) / steps)
    return best


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sim-s", type=float, default=3600.0, help="simulated seconds per case")
    ap.add_argument("--sea", choices=sorted(SEAS), default="paper")
    ap.add_argument("--all", action="store_true", help="every sea state (paper first)")
    args = ap.parse_args()
    cases = ["paper", "jonswap", "replay", "calm"] if args.all else [args.sea]
    for sea in cases:
        r = run(sea, args.sim_s)
        print(f"VesselSim lockstep, {sea:8s}: {r['sim_s']:.0f} s simulated in {r['wall_s']:.2f} s wall = "
              f"{r['factor']:.0f}x real time (target >= 300x) [CPU time {r['cpu_s']:.2f} s: {r['cpu_factor']:.0f}x]; "
              f"{r['steps']:.0f} steps at 200 Hz, "
              f"{r['us_per_step']:.2f} us/step, {r['outputs']:.0f} outputs", flush=True)
    w = wave_force_cost_s()
    print(f"wave forces, 200-component irregular sea: {w * 1e6:.1f} us per evaluation (best of 5 x 2000; "
          f"target < 30 us) {'PASS' if w < 30e-6 else 'FAIL'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
