"""Issue-3 figures of the risk-aware A* planner, printed as plain lines.

    python bench/bench_planner.py [--runs 2000] [--repeats 20] [--seed 1]

(1) two-islands: risk-aware vs shortest (--no-risk) plan, analytic P(hit), ratios, Monte Carlo with
    Wilson 95 % intervals; (2) optimality: A* vs exhaustive enumeration on small worlds;
(3) speed: cold / warm planning time (median, p90) for two-islands and harbour; (4) determinism.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests" / "planning"))

from _planning_helpers import exhaustive, plan_depth  # noqa: E402

from autopilot.config import load_vessel  # noqa: E402
from autopilot.scenario import Scenario, load_scenario  # noqa: E402
from hil_sim.montecarlo import fly_plan  # noqa: E402
from planner.risk import evaluate_plan, initial_state  # noqa: E402
from planner.search import Planner, PlanResult  # noqa: E402
from planner.trims import TrimLibrary  # noqa: E402
from planner.world import Goal, Pose, World  # noqa: E402


def verdict(ok: bool) -> str:
    return "PASS" if ok else "FAIL"


def pct(xs: list[float], q: float) -> float:
    s = sorted(xs)
    k = min(len(s) - 1, max(0, int(math.ceil(q * len(s))) - 1))
    return s[k]


def section_risk(runs: int, seed: int) -> None:
    print("== (1) two-islands: risk-aware vs shortest plan ==")
    sc = load_scenario("two-islands")
    trims = TrimLibrary(sc.vessel)
    st0 = initial_state(sc.start_nu)
    planner = Planner(trims)
    risk = planner.plan(sc.world, st0)
    short = planner.plan(sc.world, st0, no_risk=True)
    assert risk.plan is not None and short.plan is not None
    dt_obs = sc.vessel.planner.dt_obs_s
    # the shortest plan's P(hit) is not computed during a --no-risk search: evaluate it analytically
    p_short = evaluate_plan(trims, sc.world, list(short.plan.maneuvers), dt_obs, start=st0).p_hit
    p_risk = risk.p_hit
    print(f"risk-aware plan {risk.plan.paper_code()} (code {risk.plan.code()}): duration {risk.duration_s:.3f} s, "
          f"analytic P(hit) {p_risk:.4f}, cost {risk.cost_s:.3f} s")
    print(f"shortest plan   {short.plan.paper_code()} (code {short.plan.code()}): duration {short.duration_s:.3f} s, "
          f"analytic P(hit) {p_short:.4f}")
    d_ratio = risk.duration_s / short.duration_s
    p_ratio = p_risk / p_short if p_short > 0 else math.inf
    print(f"duration ratio {d_ratio:.4f} (target <= 1.10) {verdict(d_ratio <= 1.10)}")
    factor = 1 / p_ratio if p_ratio > 0 else math.inf
    print(f"P(hit) ratio   {p_ratio:.4f} (target <= 0.3333, i.e. {factor:.1f}x less likely) "
          f"{verdict(p_ratio <= 1 / 3)}")
    cis = []
    for label, res in (("risk-aware", risk), ("shortest", short)):
        assert res.plan is not None
        mc = fly_plan(trims, sc.world, list(res.plan.maneuvers), runs, seed, nu0=np.array(sc.start_nu))
        lo, hi = mc.ci95()
        cis.append((lo, hi))
        print(f"Monte Carlo {label:10s}: P(hit) {mc.p_hit:.4f}  Wilson 95% [{lo:.4f}, {hi:.4f}]  "
              f"({runs} runs, seed {seed}, {mc.elapsed_s:.1f} s)")
    (lo_r, hi_r), (lo_s, hi_s) = cis
    overlap = not (hi_r < lo_s or hi_s < lo_r)
    print(f"intervals overlap: {'yes' if overlap else 'no'} (target: no, risk-aware below) "
          f"{verdict(not overlap and hi_r < lo_s)}")


def _box(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])


SMALL_WORLDS = [
    World("gap", Pose(0, 0, 0), Goal(2.8, 0.0, 0.2), (_box(1.2, -0.45, 1.6, -0.2), _box(1.2, 0.2, 1.6, 0.45)),
          footprint_radius_m=0.15),
    World("wall-left", Pose(0, 0, 0), Goal(2.6, 0.3, 0.2), (_box(1.2, -0.6, 1.5, 0.05),), footprint_radius_m=0.15),
    World("two-boxes", Pose(0, 0, 0.3), Goal(2.7, 0.5, 0.2), (_box(1.0, 0.3, 1.6, 0.6), _box(1.7, -0.6, 2.1, -0.1)),
          footprint_radius_m=0.15),
]


def section_optimality() -> None:
    print("== (2) optimality: A* vs exhaustive enumeration (trims abc, turns ac, no merging, weight 1) ==")
    cfg = load_vessel(None).with_planner(trims="abc", turn_trims="ac", merge_heading_deg=0.0, heuristic_weight=1.0)
    trims = TrimLibrary(cfg)
    for w in SMALL_WORLDS:
        for no_risk in (False, True):
            p = Planner(trims)
            res = p.plan(w, no_risk=no_risk)
            if res.plan is None:
                print(f"{w.name:10s} {'no-risk' if no_risk else 'risk':7s}: A* {res.status.value}")
                continue
            d = plan_depth(res.plan.maneuvers)
            best = exhaustive(p, w, d, no_risk=no_risk)
            eq = math.isclose(res.cost_s, best.cost, rel_tol=1e-9)
            print(f"{w.name:10s} {'no-risk' if no_risk else 'risk':7s}: A* {res.plan.code():10s} cost {res.cost_s:.6f} s"
                  f" ({res.iterations} it) | exhaustive depth {d} cost {best.cost:.6f} s ({best.visited} sequences)"
                  f" | equal: {'yes' if eq else 'no'}")


def _fresh_world(w0: World) -> World:
    """The same map, start and goal as a new World: no clearance grid yet (a first plan on the map)."""
    return World(w0.name, w0.start, w0.goal, w0.obstacles, w0.bounds, w0.moving, w0.footprint_radius_m)


def _time_plans(name: str, repeats: int) -> None:
    """Three figures: cold (fresh scenario, TrimLibrary and Planner: the first plan after boot, every cache
    empty), first plan (a fresh Planner and World on a TrimLibrary that has planned before: a new map or goal
    for a running vessel) and replans (one Planner, a new World per request, as the loop's worker gets them,
    started from points along the first plan with a measured velocity off the reference)."""
    cold, res = _time_cold(name, repeats)
    sc = load_scenario(name)
    trims = TrimLibrary(sc.vessel)
    Planner(trims).plan(sc.world, initial_state(sc.start_nu))
    first = _time_first(sc, trims, repeats)
    planner = Planner(trims)
    base = planner.plan(sc.world, initial_state(sc.start_nu))
    assert base.plan is not None
    trims_b = TrimLibrary(sc.vessel)
    for _ in range(1 + repeats):   # the history of `trims` above: one plan, then the first-plan timings
        Planner(trims_b).plan(_fresh_world(sc.world), initial_state(sc.start_nu))
    warm, unwarmed, wres = _time_replans(sc, planner, trims_b, base, repeats)
    # the same request again on the warm Planner (e.g. replans while the vessel waits at the start): the
    # children of the poses it expands come with their maneuvers and collision verdicts built
    same = _time_first(sc, planner, repeats)
    _print_times(name, repeats, res, wres, cold=cold, first=first, warm=warm, unwarmed=unwarmed, same=same)


def _time_cold(name: str, repeats: int) -> tuple[list[float], PlanResult]:
    """Plans from nothing: fresh scenario, TrimLibrary and Planner each time; the times and the last result."""
    cold: list[float] = []
    res: PlanResult | None = None
    for _ in range(repeats):
        t0 = time.perf_counter()
        sc = load_scenario(name)
        trims = TrimLibrary(sc.vessel)          # fresh library and planner: builds every cache
        res = Planner(trims).plan(sc.world, initial_state(sc.start_nu))
        cold.append(time.perf_counter() - t0)
    assert res is not None and res.plan is not None
    return cold, res


def _time_first(sc: Scenario, with_: TrimLibrary | Planner, repeats: int) -> list[float]:
    """The scenario's own request on a fresh World each time: on a fresh Planner of the TrimLibrary
    `with_` (a first plan on the map), or on the Planner `with_` itself (the same request again)."""
    times: list[float] = []
    for _ in range(repeats):
        w = _fresh_world(sc.world)
        t0 = time.perf_counter()
        (Planner(with_) if isinstance(with_, TrimLibrary) else with_).plan(w, initial_state(sc.start_nu))
        times.append(time.perf_counter() - t0)
    return times


def _time_replans(sc: Scenario, planner: Planner, trims_b: TrimLibrary, base: PlanResult, repeats: int
                  ) -> tuple[list[float], list[float], PlanResult]:
    """Replans on `planner` from points along `base`'s plan with measured velocities, each also timed on a
    fresh Planner and World of `trims_b` (a TrimLibrary with the same history): both time lists, last result."""
    assert base.plan is not None
    ref = base.plan.reference(0.5)
    warm: list[float] = []
    unwarmed: list[float] = []
    wres: PlanResult | None = None
    rng = np.random.default_rng(7)
    for k in range(repeats):
        row = ref[min(1 + k, len(ref) // 3)]     # a point of the first third of the plan
        pose = Pose(float(row[1]), float(row[2]), float(row[3]))
        nu = np.array(sc.start_nu, dtype=float) + np.array([0.15, 0.0, 0.0]) * (k > 0) + rng.normal(0, [0.01, 0.005, 0.005])
        w = World(sc.world.name, pose, sc.world.goal, sc.world.obstacles, sc.world.bounds, sc.world.moving,
                  sc.world.footprint_radius_m)
        t0 = time.perf_counter()
        wres = planner.plan(w, initial_state(nu))
        warm.append(time.perf_counter() - t0)
        # the same request on a fresh Planner and World (nothing of this map cached): what the warm cache saves.
        # Its own TrimLibrary, with the same history, so that each side meets the new linearisation cells of
        # this request itself (a shared library would hand one side the other's)
        w_cold = _fresh_world(w)
        t0 = time.perf_counter()
        Planner(trims_b).plan(w_cold, initial_state(nu))
        unwarmed.append(time.perf_counter() - t0)
    assert wres is not None
    return warm, unwarmed, wres


def _print_times(name: str, repeats: int, res: PlanResult, wres: PlanResult, *, cold: list[float],
                 first: list[float], warm: list[float], unwarmed: list[float], same: list[float]) -> None:
    target = 0.010 if name == "two-islands" else 0.100
    mc, mf, mw = statistics.median(cold), statistics.median(first), statistics.median(warm)
    print(f"{name} cold: median {mc * 1e3:.1f} ms, p90 {pct(cold, 0.9) * 1e3:.1f} ms over {repeats} "
          f"(fresh scenario + TrimLibrary + Planner); {res.iterations} iterations, {res.evaluations} evaluations, "
          f"{res.generated} generated")
    print(f"{name} first plan: median {mf * 1e3:.1f} ms, p90 {pct(first, 0.9) * 1e3:.1f} ms "
          f"(fresh Planner and World, TrimLibrary used before); target <= {target * 1e3:.0f} ms {verdict(mf <= target)}")
    print(f"{name} replan: median {mw * 1e3:.1f} ms, p90 {pct(warm, 0.9) * 1e3:.1f} ms over {repeats} "
          f"(one Planner, new start pose along the plan and new velocity); last {wres.iterations} iterations, "
          f"{wres.evaluations} evaluations; target <= {target * 1e3:.0f} ms {verdict(mw <= target)}; "
          f"faster than the first plan {verdict(mw < mf)}")
    ratio = statistics.median([a / b for a, b in zip(warm, unwarmed, strict=True)])
    print(f"{name} replan vs the same requests on a fresh Planner and World: median {mw * 1e3:.1f} ms against "
          f"{statistics.median(unwarmed) * 1e3:.1f} ms, median ratio {ratio:.2f} (warm cache faster {verdict(ratio < 1.0)})")
    print(f"{name} replan from the start itself: median {statistics.median(same) * 1e3:.1f} ms, p90 "
          f"{pct(same, 0.9) * 1e3:.1f} ms over {repeats} (one Planner, the first plan's request again: every "
          f"cache warm, the risk propagated anew)")


def _where_the_time_goes(name: str, repeats: int) -> None:
    """The first plan's time split: risk propagation (planner.risk.propagate_maneuver, as the search calls
    it), the nominal-reference collision checks, the extensions (trim ends, waypoint fans, leg pre-checks),
    the heuristic and per-map tables, and the rest; medians over `repeats` plans."""
    import planner.search as search_mod

    sc = load_scenario(name)
    trims = TrimLibrary(sc.vessel)
    Planner(trims).plan(sc.world, initial_state(sc.start_nu))
    parts: dict[str, float] = {}

    def timed(label: str, fn):  # type: ignore[no-untyped-def]
        def wrapper(*a, **k):  # type: ignore[no-untyped-def]
            t0 = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                parts[label] = parts.get(label, 0.0) + time.perf_counter() - t0
        return wrapper

    saved = (search_mod.propagate_maneuver, search_mod.reference_clear, Planner._extensions, Planner._tables)
    search_mod.propagate_maneuver = timed("risk propagation", saved[0])
    search_mod.reference_clear = timed("reference collision checks", saved[1])
    Planner._extensions = timed("extensions (trim ends, waypoint fans, leg pre-checks)", saved[2])  # type: ignore[method-assign]
    Planner._tables = timed("per-map tables (visibility graph, waypoints, heuristic at waypoints)", saved[3])  # type: ignore[method-assign]
    rows: dict[str, list[float]] = {}
    try:
        for _ in range(repeats):
            w = _fresh_world(sc.world)
            parts.clear()
            t0 = time.perf_counter()
            res = Planner(trims).plan(w, initial_state(sc.start_nu))
            total = time.perf_counter() - t0
            for k, v in parts.items():
                rows.setdefault(k, []).append(v)
            rows.setdefault("total", []).append(total)
            rows.setdefault("rest (search, heuristic at nodes, final evaluation, clearance tiles)", []).append(
                total - sum(parts.values()))
    finally:
        (search_mod.propagate_maneuver, search_mod.reference_clear, Planner._extensions, Planner._tables) = saved
    med = {k: statistics.median(v) for k, v in rows.items()}
    print(f"{name} first plan, where the time goes (median of {repeats}, timers add a little): total "
          f"{med['total'] * 1e3:.1f} ms; {res.evaluations} risk evaluations")
    for k, v in med.items():
        if k != "total":
            per = f" ({v / max(res.evaluations, 1) * 1e6:.0f} us per evaluation)" if k == "risk propagation" else ""
            print(f"  {k}: {v * 1e3:.1f} ms{per}")


def section_speed(repeats: int) -> None:
    print("== (3) speed (paper: 28 iterations in 1.33 s on a Core 2 Duo) ==")
    for name in ("two-islands", "harbour"):
        _time_plans(name, repeats)
    for name in ("two-islands", "harbour"):
        _where_the_time_goes(name, repeats)


def _key(r: PlanResult) -> tuple[str | None, str, str]:
    return (r.plan.code() if r.plan else None, float(r.cost_s).hex(), float(r.p_hit).hex())


def section_determinism() -> None:
    print("== (4) determinism ==")
    for name in ("two-islands", "harbour"):
        sc = load_scenario(name)
        st0 = initial_state(sc.start_nu)
        a = Planner(TrimLibrary(sc.vessel)).plan(sc.world, st0)
        p = Planner(TrimLibrary(sc.vessel))
        b = p.plan(sc.world, st0)
        c = p.plan(sc.world, st0)
        same = _key(a) == _key(b) == _key(c)
        print(f"{name}: {a.plan.code() if a.plan else None} cost {a.cost_s!r} p_hit {a.p_hit!r}; "
              f"bit-identical over 2 fresh planners and a repeat on one: {'yes' if same else 'no'}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--runs", type=int, default=2000, help="Monte Carlo runs per plan (>= 2000 for the issue)")
    ap.add_argument("--repeats", type=int, default=20, help="planning repeats for the timing figures")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--only", choices=("risk", "optimality", "speed", "determinism"), default=None)
    args = ap.parse_args()
    from autopilot.blas_threads import limit_blas_threads

    limit_blas_threads(1)     # threaded BLAS on 6x6 matrices only adds contention (docs/results.md)
    if args.only in (None, "risk"):
        section_risk(args.runs, args.seed)
    if args.only in (None, "optimality"):
        section_optimality()
    if args.only in (None, "speed"):
        section_speed(args.repeats)
    if args.only in (None, "determinism"):
        section_determinism()
    return 0


if __name__ == "__main__":
    sys.exit(main())
