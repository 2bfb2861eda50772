"""The search's fast paths against the straightforward computations they replace, bit for bit:
the leg pre-filter (Heuristic.segments_clear), the waypoint maneuvers of a node (waypoint_fan) and
the nominal-reference collision check's broad phases (Planner.reference_clear); and the planner's
per-map caches against a fresh planner."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from autopilot.scenario import Scenario
from planner import geometry, reference_check
from planner.heuristic import Heuristic
from planner.maneuvers import Maneuver, TurnCircle, align_duration, make_trim, make_waypoint_maneuver, waypoint_fan
from planner.reference_check import COLLISION_STEP_M, COLLISION_STEP_S, samples
from planner.risk import initial_state
from planner.search import Budget, Planner, PlanResult
from planner.trims import TrimDesign, TrimLibrary
from planner.world import MovingObstacle, Pose, World


def _segments_clear_reference(h: Heuristic, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Proper-crossing test of every segment against every inner C-space edge, written out."""
    d = (b - a)[:, None, :]
    A, B = a[:, None, :], b[:, None, :]
    ea, eb = h.ea[None], h.eb[None]
    c1 = d[..., 0] * (ea[..., 1] - A[..., 1]) - d[..., 1] * (ea[..., 0] - A[..., 0])
    c2 = d[..., 0] * (eb[..., 1] - A[..., 1]) - d[..., 1] * (eb[..., 0] - A[..., 0])
    e = eb - ea
    c3 = e[..., 0] * (A[..., 1] - ea[..., 1]) - e[..., 1] * (A[..., 0] - ea[..., 0])
    c4 = e[..., 0] * (B[..., 1] - ea[..., 1]) - e[..., 1] * (B[..., 0] - ea[..., 0])
    eps = 1e-12
    proper = (((c1 > eps) & (c2 < -eps)) | ((c1 < -eps) & (c2 > eps))) & \
             (((c3 > eps) & (c4 < -eps)) | ((c3 < -eps) & (c4 > eps)))
    return np.asarray(~proper.any(axis=1))


@pytest.mark.parametrize("which", ["two_islands", "harbour"])
def test_segments_clear_is_the_written_out_crossing_test(which: str, request: pytest.FixtureRequest) -> None:
    sc: Scenario = request.getfixturevalue(which)
    h, wps = Planner(TrimLibrary(sc.vessel)).map_tables(sc.world)
    rng = np.random.default_rng(3)
    lo, hi = h.nodes.min(axis=0) - 1.0, h.nodes.max(axis=0) + 1.0
    a = rng.uniform(lo, hi, (400, 2))
    b = np.vstack([rng.uniform(lo, hi, (200, 2)), wps[rng.integers(0, len(wps), 200)]])
    # segments between graph nodes (touching vertices and running along edges) and to waypoints
    i, j = rng.integers(0, len(h.nodes), (2, 300))
    a = np.vstack([a, h.nodes[i], h.nodes[i][:50]])
    b = np.vstack([b, h.nodes[j], wps[rng.integers(0, len(wps), 50)]])
    got = h.segments_clear(a, b)
    np.testing.assert_array_equal(got, _segments_clear_reference(h, a, b))
    assert 0 < int(got.sum()) < len(got)
    for k in range(0, len(a), 97):  # one segment at a time: the same answers
        assert h.segments_clear(a[k:k + 1], b[k:k + 1])[0] == got[k]


def _align_reference(trim: TrimDesign, start: Pose, target: np.ndarray) -> float | None:
    """align_duration's closed form, written out in scalar math."""
    u, v, r = float(trim.nu_r[0]), float(trim.nu_r[1]), float(trim.nu_r[2])
    if r == 0.0:
        return None
    c0, s0 = math.cos(start.psi_rad), math.sin(start.psi_rad)
    bx, by = -v / r, u / r
    cx, cy = start.x_m + c0 * bx - s0 * by, start.y_m + s0 * bx + c0 * by
    rho = math.hypot(u, v) / abs(r)
    gamma = math.atan2(-u / r, v / r)
    dx, dy = float(target[0]) - cx, float(target[1]) - cy
    dist = math.hypot(dx, dy)
    if dist < 1e-12:
        return None
    ratio = rho * math.sin(gamma) / dist
    if abs(ratio) > 1.0:
        return None
    delta = math.atan2(dy, dx)
    a = math.asin(ratio)
    period = 2.0 * math.pi / abs(r)
    best: float | None = None
    for psi in (delta - a, delta - math.pi + a):
        if dist * math.cos(delta - psi) <= rho * math.cos(gamma) + 1e-9:
            continue
        tau = ((psi - start.psi_rad) / r) % period
        if tau > period - 1e-9:
            tau = 0.0
        if best is None or tau < best:
            best = tau
    return best


def _turn_end_reference(trim: TrimDesign, start: Pose, tau: float) -> tuple[float, float, float]:
    u, v, r = float(trim.nu_r[0]), float(trim.nu_r[1]), float(trim.nu_r[2])
    if abs(r) < 1e-12:
        bx, by = u * tau, v * tau
    else:
        th = r * tau
        s, c = math.sin(th), math.cos(th)
        bx = (s * u + (c - 1.0) * v) / r
        by = ((1.0 - c) * u + s * v) / r
    cp, sp = math.cos(start.psi_rad), math.sin(start.psi_rad)
    return start.x_m + cp * bx - sp * by, start.y_m + sp * bx + cp * by, start.psi_rad + r * tau


def test_waypoint_fan_is_the_scalar_waypoint_maneuver(harbour: Scenario, harbour_trims: TrimLibrary) -> None:
    lib = harbour_trims
    _, wps = Planner(lib).map_tables(harbour.world)
    rng = np.random.default_rng(5)
    letters = "acdfgi"
    circles = [TurnCircle.of(lib[ch]) for ch in letters]
    assert all(c is not None for c in circles) and TurnCircle.of(lib["b"]) is None
    n_pairs = 0
    for trial in range(30):
        x, y = rng.uniform(wps.min(axis=0), wps.max(axis=0))
        start = Pose(float(x), float(y), float(rng.uniform(-4.0, 4.0)))
        if trial == 0:
            start = Pose(float(wps[3, 0]), float(wps[3, 1]), 0.4)   # on a waypoint: that one is skipped
        fan = waypoint_fan([c for c in circles if c is not None], start, wps, skip_within_m=1e-6)
        expected = []
        for k, w in enumerate(wps):
            if math.hypot(float(w[0]) - start.x_m, float(w[1]) - start.y_m) < 1e-6:
                continue
            for j, ch in enumerate(letters):
                tau = _align_reference(lib[ch], start, w)
                assert align_duration(lib[ch], start, w) == tau
                if tau is None:
                    continue
                x1, y1, psi1 = _turn_end_reference(lib[ch], start, tau)
                leg = float(np.hypot(w[0] - x1, w[1] - y1))
                expected.append((k, j, tau, x1, y1, psi1, leg))
                pair = make_waypoint_maneuver(lib[ch], lib["b"], start, w, k)
                if leg < 1e-6:
                    assert pair is None
                    continue
                assert pair is not None
                turn, run = pair
                assert (turn.duration_s, turn.end) == (tau, Pose(x1, y1, psi1))
                assert run.duration_s == leg / lib["b"].u_r and run.end == Pose(float(w[0]), float(w[1]), psi1)
                n_pairs += 1
        got = list(zip(fan.target, fan.turn, fan.tau, fan.x1, fan.y1, fan.psi1, fan.leg_m, strict=True))
        assert got == expected  # exact float equality
        np.testing.assert_array_equal(fan.starts, np.array([[e[3], e[4]] for e in expected]).reshape(-1, 2))
        np.testing.assert_array_equal(fan.ends, wps[[e[0] for e in expected]].reshape(-1, 2))
    assert n_pairs > 1000


def _reference_clear_exact(world: World, m: Maneuver) -> bool:
    """Every collision-check sample of the maneuver's reference has positive exact clearance."""
    speed = math.hypot(m.nu_r[0], m.nu_r[1])
    n = max(1, int(math.ceil(max(m.duration_s * speed / COLLISION_STEP_M, m.duration_s / COLLISION_STEP_S))))
    taus = np.linspace(0.0, m.duration_s, n + 1)
    return bool(float(world.clearance(m.reference(taus)[:, 0:2]).min()) > 0.0)


@pytest.mark.parametrize("which", ["two_islands", "harbour"])
def test_reference_clear_broad_phases_give_the_exact_answer(which: str, request: pytest.FixtureRequest) -> None:
    sc: Scenario = request.getfixturevalue(which)
    lib = TrimLibrary(sc.vessel)
    planner = Planner(lib)
    world = sc.world
    _, wps = planner.map_tables(world)
    rng = np.random.default_rng(11)
    lo, hi = wps.min(axis=0) - 0.5, wps.max(axis=0) + 0.5
    outcomes = []
    for _ in range(40):
        x, y = rng.uniform(lo, hi)
        start = Pose(float(x), float(y), float(rng.uniform(-math.pi, math.pi)))
        ms: list[Maneuver] = [make_trim(lib[ch], start, float(rng.choice([0.0, 2.0, 5.0]))) for ch in "abcdefghi"]
        for k in rng.integers(0, len(wps), 6):
            pair = make_waypoint_maneuver(lib[str(rng.choice(list("acdfgi")))], lib["b"], start, wps[k], int(k))
            if pair is not None:
                ms.extend(pair)
        for m in ms:
            exact = _reference_clear_exact(world, m)
            assert planner.reference_clear(world, (m,), 0.0) == exact, m
            outcomes.append(exact)
    assert 0.1 * len(outcomes) < sum(outcomes) < 0.9 * len(outcomes)


@pytest.mark.parametrize("which", ["two_islands", "harbour"])
def test_far_from_everything_scalar_boxes_are_the_numpy_test(which: str, request: pytest.FixtureRequest,
                                                             monkeypatch: pytest.MonkeyPatch) -> None:
    """far_from_everything's box test (EdgeSet.candidate_list) in scalar code (few obstacles) answers as its
    numpy form (many)."""
    sc: Scenario = request.getfixturevalue(which)
    lib = TrimLibrary(sc.vessel)
    world = sc.world
    rng = np.random.default_rng(3)
    lo = np.min([o.min(axis=0) for o in world.obstacles], axis=0) - 3.0
    hi = np.max([o.max(axis=0) for o in world.obstacles], axis=0) + 3.0
    ms = [make_trim(lib[str(rng.choice(list("abcdefghi")))], Pose(*rng.uniform(lo, hi).tolist(), float(rng.uniform(-4, 4))),
                    float(rng.choice([0.0, 2.0, 5.0, 30.0]))) for _ in range(400)]
    monkeypatch.setattr(geometry, "SCALAR_BOXES", 10_000)
    scalar = [reference_check.far_from_everything(world, m) for m in ms]
    monkeypatch.setattr(geometry, "SCALAR_BOXES", -1)
    assert scalar == [reference_check.far_from_everything(world, m) for m in ms]
    assert 0 < sum(scalar) < len(scalar)


def test_reference_check_samples_are_linspace_and_reference_bit_for_bit(two_islands_trims: TrimLibrary) -> None:
    """samples(): the local times of np.linspace(0, T, n + 1) and the positions of Maneuver.reference there."""
    rng = np.random.default_rng(5)
    for k in range(300):
        start = Pose(float(rng.uniform(-5, 5)), float(rng.uniform(-5, 5)), float(rng.uniform(-4, 4)))
        T = [0.0, 1e-300, 5e-324][k] if k < 3 else float(rng.choice([rng.uniform(0.0, 40.0), rng.uniform(0.0, 1e-3)]))
        m = make_trim(two_islands_trims[str(rng.choice(list("abcdefghi")))], start, T)
        taus, pts = samples(m)
        speed = math.hypot(m.nu_r[0], m.nu_r[1])
        n = max(1, int(math.ceil(max(T * speed / COLLISION_STEP_M, T / COLLISION_STEP_S))))
        want = np.linspace(0.0, T, n + 1)
        assert taus.tobytes() == want.tobytes()
        assert pts.tobytes() == np.ascontiguousarray(m.reference(want)[:, 0:2]).tobytes()


@pytest.mark.parametrize("which", ["two_islands", "harbour"])
def test_clearance_of_a_point_does_not_depend_on_its_batch(which: str, request: pytest.FixtureRequest) -> None:
    """reference_clear computes the exact clearance of only the samples the grid cannot decide."""
    world = request.getfixturevalue(which).world
    rng = np.random.default_rng(2)
    lo, hi = world.edges.lo.min(axis=0) - 1.0, world.edges.hi.max(axis=0) + 1.0
    for n in (1, 7, 64, 333):
        pts = np.concatenate([rng.uniform(lo, hi, (n, 2)), np.zeros((n, 1))], axis=1)[:, 0:2]  # a strided view
        full = world.clearance(pts)
        sub = rng.random(n) < 0.3
        sub[0] = True
        np.testing.assert_array_equal(world.clearance(pts[sub]), full[sub])
        np.testing.assert_array_equal(world.clearance(pts[-1:]), full[-1:])


def _result_key(r: PlanResult) -> tuple[object, ...]:
    tree = tuple(tuple((m.letter, m.duration_s.hex(), m.end) for m in ms) for ms in r.tree)
    return (r.status, r.plan.code() if r.plan else None, r.cost_s.hex(), r.p_hit.hex(), r.iterations,
            r.evaluations, r.generated, tree)


def test_a_planners_caches_do_not_change_its_answers(two_islands: Scenario, two_islands_trims: TrimLibrary) -> None:
    """Children, their maneuvers and static collision outcomes, heuristic values and goal checks are
    kept per map across replans: a reused planner answers as a fresh one, from the same pose, from a
    new one, and on the same map with a moving obstacle added (whose collision checks are not kept)."""
    base = two_islands.world
    moving = World(base.name, base.start, base.goal, base.obstacles, base.bounds,
                   (MovingObstacle(np.array([[1.6, -0.9], [1.9, -0.9], [1.9, -0.6], [1.6, -0.6]]), (0.0, 0.04)),),
                   base.footprint_radius_m)
    moved = base.with_start(Pose(base.start.x_m + 0.05, base.start.y_m - 0.03, base.start.psi_rad + 0.2))
    reused = Planner(two_islands_trims)
    for world, no_risk in [(base, False), (base, False), (moving, False), (base, True), (moved, False), (moving, True),
                           (base, False)]:
        st0 = initial_state(np.asarray(two_islands.start_nu, dtype=float))
        got = reused.plan(world, st0, no_risk=no_risk, record_tree=True, budget=Budget(300))
        fresh = Planner(two_islands_trims).plan(world, st0, no_risk=no_risk, record_tree=True, budget=Budget(300))
        assert _result_key(got) == _result_key(fresh)


def test_heuristic_one_shot_visibility_is_the_batched_search(two_islands: Scenario, two_islands_trims: TrimLibrary) -> None:
    """On a small graph Heuristic.distance tests every node at once; the batched search in order of
    C(n) + |x - n| (used on large graphs) gives the same value."""
    h, _ = Planner(two_islands_trims).map_tables(two_islands.world)
    assert h._node_sides is not None
    batched = copy.copy(h)
    batched._node_sides = None
    rng = np.random.default_rng(4)
    lo, hi = h.nodes.min(axis=0) - 1.0, h.nodes.max(axis=0) + 1.0
    pts = np.vstack([rng.uniform(lo, hi, (300, 2)), h.nodes + rng.normal(0.0, 1e-3, h.nodes.shape)])
    values = [h.distance(p) for p in pts]
    assert values == [batched.distance(p) for p in pts]
    assert len(set(values)) > 100


@pytest.mark.parametrize("which", ["two_islands", "harbour"])
def test_risk_memo_gives_the_unmemoised_evaluation_bit_for_bit(which: str, request: pytest.FixtureRequest) -> None:
    """RiskMemo (one request's propagation steps and obstacle tests): the plan found evaluated through the memo
    that has seen the whole search (the result's risk), and through a fresh one, equals a memo-free evaluation in
    every sample's bits, a second pass is all hits, and the arrays it shares are read-only (a caller writing into one
    would corrupt the others)."""
    from planner.risk import RiskMemo, evaluate_plan

    sc: Scenario = request.getfixturevalue(which)
    trims = TrimLibrary(sc.vessel)
    res = Planner(trims).plan(sc.world, initial_state(sc.start_nu))
    assert res.plan is not None
    ms, dt = list(res.plan.maneuvers), trims.cfg.planner.dt_obs_s
    st0 = initial_state(sc.start_nu)
    plain = evaluate_plan(trims, sc.world, ms, dt, start=st0)
    memo = RiskMemo()
    first = evaluate_plan(trims, sc.world, ms, dt, start=st0, memo=memo)
    sizes = (len(memo._advance), len(memo._condition))
    again = evaluate_plan(trims, sc.world, ms, dt, start=st0, memo=memo)
    assert sizes[0] > 0 and sizes == (len(memo._advance), len(memo._condition))   # nothing new on the second pass
    assert res.risk is not None
    for r in (res.risk, first, again):
        assert (r.cost_s, r.p_hit) == (plain.cost_s, plain.p_hit)
        assert len(r.samples) == len(plain.samples)
        for a, b in zip(r.samples, plain.samples):
            assert a.t_s == b.t_s and a.ebar.tobytes() == b.ebar.tobytes() and a.Sigma.tobytes() == b.Sigma.tobytes()
    assert plain.cost_s == res.cost_s
    e, S, _ = next(iter(memo._advance.values()))
    with pytest.raises(ValueError):
        e[0] = 1.0
    with pytest.raises(ValueError):
        S[0, 0] = 1.0


def test_a_full_risk_memo_starts_over_and_still_gives_the_unmemoised_evaluation(two_islands: Scenario) -> None:
    """RiskMemo's bound (MAX_ENTRIES, one rule for both tables): never more entries than it, and a memo that started
    over many times still evaluates the plan bit for bit as without one, its kept arrays read-only."""
    from planner.risk import RiskMemo, evaluate_plan

    trims = TrimLibrary(two_islands.vessel)
    res = Planner(trims).plan(two_islands.world, initial_state(two_islands.start_nu))
    assert res.plan is not None
    ms, dt, st0 = list(res.plan.maneuvers), trims.cfg.planner.dt_obs_s, initial_state(two_islands.start_nu)
    plain = evaluate_plan(trims, two_islands.world, ms, dt, start=st0)
    memo = RiskMemo()
    memo.MAX_ENTRIES = 3
    for _ in range(2):
        r = evaluate_plan(trims, two_islands.world, ms, dt, start=st0, memo=memo)
        assert 0 < len(memo._advance) <= 3 and 0 < len(memo._condition) <= 3
        assert (r.cost_s, r.p_hit) == (plain.cost_s, plain.p_hit)
        assert [(s.ebar.tobytes(), s.Sigma.tobytes()) for s in r.samples] == \
            [(s.ebar.tobytes(), s.Sigma.tobytes()) for s in plain.samples]
    for table in (memo._advance, memo._condition):
        assert all(not e.flags.writeable and not S.flags.writeable for e, S, _ in table.values())
