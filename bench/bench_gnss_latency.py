"""GNSS latency compensation in the lockstep SIL: the simulator's fixes arrive 0.1 s after they were measured;
the onboard EKF fuses them as current ([estimator] gnss_latency_s = 0, the default) or at their measurement
time (0.1 s).  Prints, for both, over the same two-islands missions in the paper's waves: missions at the goal
without contact, the estimation error (truth - estimate: along-track mean, along / cross sd, surge sd), and the
true along-track error against the planner's predicted band (z mean and sd, share within 2 sd).

    python bench/bench_gnss_latency.py [--missions 40]      (~70 s per 40 missions and setting)
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from autopilot.estimator import EstimatorConfig  # noqa: E402
from autopilot.scenario import load_scenario  # noqa: E402
from hil_sim.lockstep import estimation_error_stats, run_mission, sil_vessel, waves_config  # noqa: E402
from planner.search import Planner  # noqa: E402
from planner.trims import TrimLibrary  # noqa: E402


def measure(latency_s: float, missions: int) -> dict[str, float]:
    sc = load_scenario("two-islands")
    trims = TrimLibrary(sil_vessel(sc.vessel))
    planner = Planner(trims)
    est, z, ok = [], [], 0
    for seed in range(1, missions + 1):
        r = run_mission(sc, waves_config("paper", seed), seed, trims=trims, planner=planner,
                        estimator=EstimatorConfig(gnss_latency_s=latency_s))
        ok += r.reached_goal and not r.collided
        est.append(r.est_err)
        m = r.sd_along_m > 1e-9
        z.append((r.err_along_m[m] - r.mean_along_m[m]) / r.sd_along_m[m])
    st = estimation_error_stats(np.concatenate(est))
    zz = np.concatenate(z)
    return {"ok": ok, "along_mean_cm": 100 * st["along_mean_m"], "along_sd_cm": 100 * st["est_along_sd_m"],
            "cross_sd_cm": 100 * st["est_cross_sd_m"], "surge_sd_cms": 100 * st["est_surge_sd_mps"],
            "z_mean": float(zz.mean()), "z_sd": float(zz.std()), "within2": float(np.mean(np.abs(zz) <= 2.0))}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--missions", type=int, default=40, help="missions per setting (seeds 1..N)")
    args = ap.parse_args()
    if args.missions < 1:
        print("bench_gnss_latency: --missions must be at least 1", file=sys.stderr)
        return 2
    print(f"== GNSS latency compensation, two-islands, paper waves, {args.missions} missions per setting ==")
    rows = {}
    for latency in (0.0, 0.1):
        t0 = time.perf_counter()
        rows[latency] = r = measure(latency, args.missions)
        print(f"gnss_latency_s {latency:.1f}: {r['ok']}/{args.missions} at the goal without contact; estimate "
              f"along-track mean {r['along_mean_cm']:+.2f} cm, sd along {r['along_sd_cm']:.2f} cm, cross "
              f"{r['cross_sd_cm']:.2f} cm, surge {r['surge_sd_cms']:.2f} cm/s; true along-track error against "
              f"the predicted band: z mean {r['z_mean']:+.2f} sd {r['z_sd']:.2f}, within 2 sd "
              f"{r['within2']:.1%} ({time.perf_counter() - t0:.0f} s)")
    lag_gone = abs(rows[0.1]["along_mean_cm"]) < 0.3 < rows[0.0]["along_mean_cm"]
    print(f"the along-track lag of u * 0.1 s is removed by the compensation: {'PASS' if lag_gone else 'FAIL'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
