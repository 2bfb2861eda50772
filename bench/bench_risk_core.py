"""Benchmark of the analytic risk core against Monte Carlo (issue 2): prints its figures.

    python bench/bench_risk_core.py [--runs 4000] [--seed 1] [--quick]

1. prediction vs MC on a suite of plans: worst |mean error| in MC sigmas and worst relative sd error
   over every 0.5-s sample and every error component (criteria: 0.3 sigma, 10 %);
2. P(hit) analytic vs MC on plan/obstacle cases (criterion: within max(30 % relative, 1 point));
3. speed: whole-plan analytic evaluation vs the Monte Carlo, and one 5-s trim extension against
   10 obstacles (criterion: >= 1000x, <= 0.2 ms median).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from autopilot.config import load_vessel  # noqa: E402
from hil_sim.calibrate import canonical_cases, case_error, run_case  # noqa: E402
from hil_sim.montecarlo import fly_plan  # noqa: E402
from hil_sim.validation import validate  # noqa: E402
from planner.maneuvers import make_trim  # noqa: E402
from planner.plan import parse_plan  # noqa: E402
from planner.risk import evaluate_plan, initial_state, propagate_maneuver  # noqa: E402
from planner.trims import TrimLibrary  # noqa: E402
from planner.world import Goal, Pose, World  # noqa: E402

SUITE = ("bbb", "aaa", "ccc", "acb", "babcb", "dbb", "fbf", "bdbfb", "hhh", "gih", "ebd", "b(aw0)b")


def open_world() -> World:
    return World("open", Pose(0.0, 0.0, 0.0), Goal(30.0, 0.0, 0.2), (), None, (), 0.15)


def section_prediction(trims: TrimLibrary, runs: int, seed: int) -> bool:
    print(f"\n1. prediction vs Monte Carlo ({runs} runs, samples every 0.5 s, all six error components)")
    print(f"   {'plan':<10} {'worst |mean| / sd_MC':>22} {'at':>14} {'worst sd rel. err':>19} {'at':>14}  verdict")
    ok_all = True
    world = open_world()
    wps = np.array([[2.0, 1.2], [30.0, 0.0]])
    for code in SUITE:
        plan = parse_plan(code, trims, world.start, wps)
        v = validate(trims, world, list(plan.maneuvers), runs, seed, sample_dt=0.5)
        ok = v.worst_mean_z <= 0.3 and v.worst_sd_rel <= 0.10
        ok_all &= ok
        at_m = f"{v.worst_mean_at[1]}@{v.worst_mean_at[0]:.1f}s"
        at_s = f"{v.worst_sd_at[1]}@{v.worst_sd_at[0]:.1f}s"
        print(f"   {code:<10} {v.worst_mean_z:>22.3f} {at_m:>14} {v.worst_sd_rel:>18.1%} {at_s:>14}  "
              f"{'PASS' if ok else 'FAIL'}", flush=True)
    return ok_all


def section_phit(trims: TrimLibrary, runs: int, seed: int) -> bool:
    dt = trims.cfg.planner.dt_obs_s
    print(f"\n2. P(hit): analytic (dt_obs = {dt:g} s) vs Monte Carlo ({runs} runs, collisions checked every 10 ms)")
    print(f"   {'case':<20} {'plan':<7} {'P_MC':>7} {'95% CI':>17} {'P_analytic':>11} {'error/band':>11}  verdict")
    ok_all = True
    for case in canonical_cases(trims):
        r = run_case(trims, case, runs, seed, dt_grid=(dt,))
        err = case_error(r.p_analytic[dt], r.p_mc)
        ok = err <= 1.0
        ok_all &= ok
        print(f"   {case.name:<20} {case.code:<7} {r.p_mc:>7.4f} [{r.ci95[0]:.4f}, {r.ci95[1]:.4f}] "
              f"{r.p_analytic[dt]:>11.4f} {err:>11.2f}  {'PASS' if ok else 'FAIL'}", flush=True)
    print("   (error/band = |P_analytic - P_MC| / max(0.3 P_MC, 0.01); <= 1 passes)")
    return ok_all


def section_speed(trims: TrimLibrary, runs: int, seed: int) -> bool:
    print("\n3. speed")
    from autopilot.scenario import load_scenario

    sc = load_scenario("two-islands")
    ms = list(parse_plan("bbbbbb", trims, sc.world.start).maneuvers)
    cold_trims = TrimLibrary(trims.cfg)
    t0 = time.perf_counter()
    r_cold = evaluate_plan(cold_trims, sc.world, ms, trims.cfg.planner.dt_obs_s, with_samples=False)
    cold = time.perf_counter() - t0
    warm_times = []
    for _ in range(50):
        t0 = time.perf_counter()
        evaluate_plan(cold_trims, sc.world, ms, trims.cfg.planner.dt_obs_s, with_samples=False)
        warm_times.append(time.perf_counter() - t0)
    warm = statistics.median(warm_times)
    mc = fly_plan(trims, sc.world, ms, runs, seed)
    lo, hi = mc.ci95()
    print(f"   two-island straight plan 'bbbbbb': analytic P = {r_cold.p_hit:.4f}, MC P = {mc.p_hit:.4f} "
          f"[{lo:.4f}, {hi:.4f}] ({runs} runs)")
    print(f"   analytic evaluation: {cold * 1e3:.2f} ms cold (empty linearisation cache), {warm * 1e3:.3f} ms warm "
          f"(median of 50); Monte Carlo {mc.elapsed_s:.2f} s")
    ratio_cold, ratio_warm = mc.elapsed_s / cold, mc.elapsed_s / warm
    print(f"   speed-up: {ratio_cold:.0f}x cold, {ratio_warm:.0f}x warm")
    # one 5-s trim extension against 10 obstacles
    rng = np.random.default_rng(0)
    obs = []
    for _ in range(10):
        cx, cy = rng.uniform(0.5, 3.0), rng.choice([-1.0, 1.0]) * rng.uniform(0.45, 1.5)
        h = 0.15
        obs.append(np.array([[cx - h, cy - h], [cx + h, cy - h], [cx + h, cy + h], [cx - h, cy + h]]))
    w10 = World("ten", Pose(0.0, 0.0, 0.0), Goal(30.0, 0.0, 0.2), tuple(obs), None, (), 0.15)
    m0 = make_trim(trims["b"], Pose(0.0, 0.0, 0.0), 5.0)
    s1 = propagate_maneuver(trims, w10, initial_state(), m0, trims.cfg.planner.dt_obs_s)
    exts = [make_trim(trims[ch], m0.end, 5.0) for ch in "abcdefghi"]
    for m in exts:
        propagate_maneuver(trims, w10, s1, m, trims.cfg.planner.dt_obs_s)
    times = []
    for _ in range(200):
        for m in exts:
            t0 = time.perf_counter()
            propagate_maneuver(trims, w10, s1, m, trims.cfg.planner.dt_obs_s)
            times.append(time.perf_counter() - t0)
    med = statistics.median(times) * 1e3
    p90 = float(np.percentile(times, 90)) * 1e3
    print(f"   one 5-s trim extension (each of a-i after a 5-s b) against 10 obstacles: "
          f"median {med:.3f} ms, p90 {p90:.3f} ms")
    ok = ratio_warm >= 1000 and med <= 0.2
    print(f"   verdict: {'PASS' if ok else 'FAIL'} (targets: >= 1000x, <= 0.2 ms)")
    return ok


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=4000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--only", choices=("prediction", "phit", "speed"), default=None)
    args = ap.parse_args()
    from autopilot.blas_threads import limit_blas_threads

    limit_blas_threads(1)
    trims = TrimLibrary(load_vessel())
    print(f"riskpilot risk-core benchmark: vessel {trims.cfg.hull.name}, linearization {trims.cfg.planner.linearization}")
    results = {}
    if args.only in (None, "prediction"):
        results["prediction"] = section_prediction(trims, args.runs, args.seed)
    if args.only in (None, "phit"):
        results["phit"] = section_phit(trims, args.runs, args.seed)
    if args.only in (None, "speed"):
        results["speed"] = section_speed(trims, args.runs, args.seed)
    print("\nsummary: " + ", ".join(f"{k} {'PASS' if v else 'FAIL'}" for k, v in results.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
