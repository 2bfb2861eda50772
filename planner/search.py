"""Risk-aware A* over partial plans (paper Algorithm 1), with lazy evaluation and typed results. Pure.

Children are queued first, unbuilt, with a cheap admissible bound (duration so far over the
parent's survival, plus the heuristic at a waypoint or the straight-line time to the goal, at U_max
and by the progress bound of planner.progress); only
when a child reaches the front of the queue are its maneuvers made, its nominal reference checked
against the obstacles (with the footprint), its error statistics and P(hit) propagated
(planner.risk), and its visibility-graph heuristic computed; it is then queued again with its true
f = g + h.  Since every bound is below the true f, the first
evaluated plan popped that ends in the goal region is optimal within the maneuver framework, as
in the paper.  Ties in f break towards more plan duration (deeper, more progress), then on the
insertion counter, so the search is deterministic.

A goal with a heading (Goal.heading_rad) is reached on that heading within its tolerance: a node
that ends in the goal circle off heading is expanded as any other and also gets the arrival
alignments, turns in place with 'd' and 'f' onto the heading (planner.maneuvers.make_alignment)
whose reference stays in the goal circle, queued with the bound h = 0 and evaluated like every
child; an alignment ends its plan.  The heuristic ignores the heading, so
it stays admissible and the first plan popped in the goal is still the optimum of the framework.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from planner.frontier import MAX_CACHED_CHILDREN, Child, FrameworkBound, Node, Tables
from planner.heuristic import Heuristic
from planner.maneuvers import (
    ALIGN_TRIMS,
    MIN_ALIGN_S,
    Maneuver,
    TurnCircle,
    advance,
    alignment_duration,
    displacement,
    waypoint_fan,
)
from planner.plan import Plan
from planner.progress import progress_bound
from planner.reference_check import reference_clear
from planner.result import Budget, PlanResult, Status
from planner.risk import RiskMemo, StatState, evaluate_plan, initial_state, propagate_maneuver
from planner.trims import TrimLibrary
from planner.waypoints import goal_waypoint, waypoint_library
from planner.world import ClearanceField, Pose, World

FloatArray = NDArray[np.float64]

# (the first three from planner.result)
__all__ = ["Budget", "PlanResult", "Status", "Planner", "plan_scenario", "refusal", "start_free", "goal_free"]


class Planner:
    """A* planner holding caches across replans: trim library (per vessel); per (map, goal) waypoints,
    visibility-graph heuristic, goal checks and the children of expanded poses (Tables)."""

    def __init__(self, trims: TrimLibrary) -> None:
        self.trims = trims
        self.cfg = trims.cfg
        self._maps: dict[tuple[object, ...], Tables] = {}
        self._maps_fw: dict[tuple[object, ...], Tables] = {}   # the same with the framework's bound (searches at w = 1)
        self._goals: dict[tuple[object, ...], tuple[bool, FloatArray]] = {}
        self._fields: dict[tuple[object, ...], ClearanceField] = {}
        self.u_max = max(float(np.hypot(t.nu_r[0], t.nu_r[1])) for t in trims.trims.values())
        # no plan closes on the goal faster than this for long (planner.progress): h's straight-line part
        self.progress = progress_bound((t.u_r, t.v_r, t.r_r) for t in trims.trims.values())
        cfg = self.cfg.planner
        # the fixed trims' motion over trim_duration_s in the start body frame (make_trim's end pose)
        fixed = [displacement(trims[ch].nu_r, cfg.trim_duration_s) for ch in cfg.trims]
        self._fixed_bx = [d[0] for d in fixed]
        self._fixed_by = [d[1] for d in fixed]
        circles = [(trims[ch], TurnCircle.of(trims[ch])) for ch in cfg.turn_trims]
        self._turns = [t for t, c in circles if c is not None]
        self._circles = [c for _, c in circles if c is not None]

    def map_tables(self, world: World) -> tuple[Heuristic, FloatArray]:
        t = self._tables(world, self._map_key(world))
        return t.heur, t.wps

    def start_bound(self, world: World) -> float:
        """The admissible lower bound the search starts from (s): the heuristic at world.start with the
        framework's bound (planner.frontier.FrameworkBound); no plan to world.goal takes less."""
        return self._tables(world, self._map_key(world), framework=True).h(world.start)

    def _map_key(self, world: World) -> tuple[object, ...]:
        return (tuple(o.tobytes() for o in world.obstacles), None if world.bounds is None else world.bounds.tobytes(),
                world.goal, world.footprint_radius_m, self.cfg.planner.waypoint_buffer_m,
                tuple(np.asarray(m.vertices_m, dtype=float).tobytes() for m in world.parked()))   # the goal point's

    def _goal_point(self, world: World, key: tuple[object, ...]) -> tuple[bool, FloatArray]:
        """goal_point(world), kept per map: the validity test and the waypoint library share its search."""
        hit = self._goals.get(key)
        if hit is None:
            hit = goal_point(world)
            if len(self._goals) > 16:
                self._goals.clear()
            self._goals[key] = hit
        return hit

    def _tables(self, world: World, key: tuple[object, ...], framework: bool = False) -> Tables:
        """The per-map tables: the geometric heuristic's, or (framework) the same heuristic, waypoints and
        visibility graph with h raised by the framework's bound (FrameworkBound), for searches at weight 1.

        Weighted searches (heuristic_weight > 1, the fallback) keep the geometric h: their key weights h, and
        with the framework's rounding the harbour's w = 1.5 search chose, for a goal on the breakwater,
        (aw23)bbb(aw) at P(hit) 4.6 % (a lower cost than (aw1)(aw) at 1.1 %), which grazed the breakwater in
        3 of 18 lockstep SIL missions where (aw1)(aw) touched it in none (bench/bench_quay_goal_sil.py)."""
        hit = self._maps.get(key)
        if hit is None:
            wps = waypoint_library(world, self.cfg.planner.waypoint_buffer_m, self._goal_point(world, key)[1])
            heur = Heuristic(world, self.u_max, self.progress, goal_node=wps[-1])   # the goal's waypoint, last row
            hit = Tables(heur, wps, wps[:, 0].tolist(), wps[:, 1].tolist(), [heur(w) for w in wps])
            if len(self._maps) > 16:
                self._maps.clear()
                self._maps_fw.clear()
            self._maps[key] = hit
        if not framework:
            return hit
        fw_hit = self._maps_fw.get(key)
        if fw_hit is None:
            fw = FrameworkBound(self.cfg.planner.trim_duration_s, self.progress.speed_mps, self.progress.slack_m)
            fw_hit = Tables(hit.heur, hit.wps, hit.wx, hit.wy, list(hit.h_wp), framework=fw)
            self._maps_fw[key] = fw_hit
        return fw_hit

    def reference_clear(self, world: World, ms: tuple[Maneuver, ...], t0: float) -> bool:
        """Nominal reference of the maneuvers (footprint included) clear of obstacles and inside bounds
        (planner.reference_check.reference_clear)."""
        return reference_clear(world, ms, t0)

    def plan(self, world: World, start: StatState | None = None, t0_abs: float = 0.0, no_risk: bool = False,
             budget: Budget | None = None, record_tree: bool = False) -> PlanResult:
        """Plan from world.start to the goal region.  `start` carries the measured velocity, mean pose
        error and covariance at the start (default: at rest, perfect knowledge).

        The static clearance grid (World.clearance_field) is kept per static map across plans: a replan
        arrives with a new World (new start) of the same map, which then does not rebuild it."""
        key = self._map_key(world)
        fkey = (key[0], key[1], key[3])     # the static map: obstacles, bounds, footprint radius (not the goal)
        known = self._fields.get(fkey)
        if known is not None:
            world.use_clearance_field(known)
        try:
            return self._plan(world, key, start, t0_abs, no_risk, budget, record_tree)
        finally:
            built = world.built_clearance_field()
            if known is None and built is not None:
                if len(self._fields) > 8:
                    self._fields.clear()
                self._fields[fkey] = built

    def _plan(self, world: World, key: tuple[object, ...], start: StatState | None, t0_abs: float, no_risk: bool,
              budget: Budget | None, record_tree: bool) -> PlanResult:
        cfg = self.cfg.planner
        weight = 0.0 if no_risk else cfg.risk_weight
        budget = budget or Budget(cfg.max_expansions)
        st0 = start if start is not None else initial_state()
        if not start_free(world, t0_abs):
            return PlanResult(Status.INVALID_START, None, 0.0, 1.0, math.inf, 0, 0, 0)
        if not self._goal_point(world, key)[0]:
            return PlanResult(Status.INVALID_GOAL, None, 0.0, 1.0, math.inf, 0, 0, 0)
        plain = self._tables(world, key)
        # the search at weight 1 with the framework's bound, a weighted one (and the fallback) without (_tables)
        tables = self._tables(world, key, framework=True) if cfg.heuristic_weight == 1.0 else plain
        h_start = tables.h(world.start)
        if math.isinf(h_start) and tables.heur.goal_free:
            # no path at all around the (inner) C-space obstacles joins the start to the goal: no plan can
            # exist, whatever the dynamics; say so now instead of exhausting the budget
            return PlanResult(Status.INFEASIBLE, None, 0.0, 1.0, math.inf, 0, 0, 0)
        eps_h, fb = cfg.heuristic_weight, cfg.fallback_weight
        memo = RiskMemo()       # this request's propagation steps and obstacle tests, shared by its searches
        if fb <= eps_h or cfg.fallback_share >= 1.0:
            return _Search(self, world, tables, st0, t0_abs, weight, eps_h, record_tree, memo).run(h_start, budget)
        # the search at heuristic_weight with its share of the budget; when that runs out, a weighted A* at
        # fallback_weight with the rest (a start hemmed in by obstacles, facing away: the geometric heuristic
        # is far below the framework's cost there, and the search at a low weight fills the pocket)
        first = _Search(self, world, tables, st0, t0_abs, weight, eps_h, record_tree, memo).run(
            h_start, budget.share(cfg.fallback_share))
        if first.status is not Status.TIMEOUT:
            return first
        second = _Search(self, world, plain, st0, t0_abs, weight, fb, record_tree, memo).run(
            plain.h(world.start), budget.rest(first.iterations))
        return replace(second, iterations=first.iterations + second.iterations,
                       evaluations=first.evaluations + second.evaluations,
                       generated=first.generated + second.generated, tree=first.tree + second.tree)

    def _extensions(self, pose: Pose, tables: Tables, T_trim: float, world: World) -> list[tuple[float, float, Child]]:
        """Every fixed trim of the library and every waypoint maneuver (each allowed aligning turn)
        whose straight leg does not certainly cross an obstacle (Heuristic.segments_clear), unbuilt:
        (duration, heuristic lower bound at the end, child).  The bound is the exact heuristic at a
        waypoint, and the straight-line time to the goal region after a fixed trim.  Kept per pose."""
        key = (pose.x_m, pose.y_m, pose.psi_rad)
        out = tables.children.get(key)
        if out is not None:
            return out
        x, y, psi = key
        c, s = math.cos(psi), math.sin(psi)
        # the fixed trims' end points, as make_trim (advance) computes them, and their straight-line bounds
        # (scalar arithmetic, np.hypot on the lot)
        gx, gy, gr, u_max = world.goal.x_m, world.goal.y_m, world.goal.radius_m, self.u_max
        progress = self.progress.time_s
        bx, by = self._fixed_bx, self._fixed_by
        ex = [x + c * p - s * q for p, q in zip(bx, by, strict=True)]
        ey = [y + s * p + c * q for p, q in zip(bx, by, strict=True)]
        dist = np.hypot([e - gx for e in ex], [e - gy for e in ey]).tolist()
        # the straight-line parts of the heuristic (Heuristic.__call__): over U_max, and the progress bound,
        # raised by the framework's bound at the trim's end (Tables.h, FrameworkBound)
        h_line = [max(max(d - gr, 0.0) / u_max, progress(d - gr)) for d in dist]
        if tables.framework is not None:
            h_line = tables.framework.raise_many(ex, ey, h_line, tables.wps, tables.h_wp_arr)
        out = [(T_trim, h, Child(ch)) for h, ch in zip(h_line, self.cfg.planner.trims, strict=True)]
        fan = waypoint_fan(self._circles, pose, tables.wps, skip_within_m=1e-6)
        if fan.target:
            ok = tables.heur.segments_clear(fan.starts, fan.ends).tolist()
            u_leg = self.trims["b"].u_r
            h_wp, turns, wx, wy = tables.h_wp, self._turns, tables.wx, tables.wy
            for i, leg_m in enumerate(fan.leg_m):
                # a turn ending on its waypoint leaves no leg
                if ok[i] and leg_m >= 1e-6:
                    k = fan.target[i]
                    child = Child(None, fan, i, k, wx[k], wy[k], turns[fan.turn[i]])
                    out.append((fan.tau[i] + leg_m / u_leg, h_wp[k], child))
        goal = world.goal
        if goal.has_heading and goal.encloses(pose) and not goal.on_heading(psi):
            # in the goal circle but off its heading: the arrival alignments too.  A turn in place still
            # moves the reference (its sway: a small circle), so one that would leave the goal circle is
            # not made; the others end in the goal (h = 0) and so end the plan
            for ch in ALIGN_TRIMS:
                trim = self.trims[ch]
                tau = alignment_duration(trim, psi, goal.heading_rad)
                if tau >= MIN_ALIGN_S and goal.encloses(advance(pose, trim.nu_r, tau)):
                    out.append((tau, 0.0, Child(ch, align_s=tau)))
        if tables.n_children > MAX_CACHED_CHILDREN:
            tables.children.clear()
            tables.n_children = 0
        tables.children[key] = out
        tables.n_children += len(out)
        return out


class _Search:
    """One A* run (Planner.plan): the queue, the counters and the dominance table of one request."""

    def __init__(self, planner: Planner, world: World, tables: Tables, st0: StatState, t0_abs: float,
                 weight: float, eps_h: float, record_tree: bool, memo: RiskMemo) -> None:
        cfg = planner.cfg.planner
        self.planner, self.world, self.tables, self.st0, self.t0_abs = planner, world, tables, st0, t0_abs
        self.memo = memo
        self.weight = weight
        self.eps_h = eps_h  # 1: admissible A* (optimal); > 1: weighted A*, cost within that factor
        self.max_sd = cfg.max_heading_sd_rad
        self.dt_obs = cfg.dt_obs_s
        self.T_trim = cfg.trim_duration_s
        self.static = not world.moving_edges.n_poly
        self.merge = None if cfg.merge_heading_deg <= 0.0 else (cfg.merge_position_m, math.radians(cfg.merge_heading_deg))
        self.closed: dict[tuple[int, ...], list[tuple[float, float]]] = {}
        self.tree: list[tuple[Maneuver, ...]] | None = [] if record_tree else None
        # (key, -T, counter, node, None, f) for an evaluated node; (key, -T, counter, parent, child, bound) for a
        # child: f / bound is the admissible lower bound (T + h) / surv^w, pathmaxed along the plan; the key the
        # queue is ordered by is that, plus (eps_h - 1) h / surv^w in a weighted search (_key)
        self.queue: list[tuple[float, float, int, Node, Child | None, float]] = []
        self.counter = self.expansions = self.evaluations = self.generated = 0

    def result(self, status: Status) -> PlanResult:
        return PlanResult(status, None, 0.0, 1.0, math.inf, self.expansions, self.evaluations, self.generated,
                          tuple(self.tree or ()), heuristic_weight=self.eps_h)

    def run(self, h_start: float, budget: Budget) -> PlanResult:
        world, queue = self.world, self.queue
        root = Node(None, (), world.start, 0.0, stats=self.st0, g=0.0)
        heapq.heappush(queue, (self._key(h_start, h_start, 1.0), 0.0, 0, root, None, h_start))
        while queue:
            if budget.expired(self.expansions):
                return self.result(Status.TIMEOUT)
            _, neg_T, _, node, child, f = heapq.heappop(queue)
            if child is not None:
                self._evaluate(node, child, f, neg_T)
                continue
            if node.parent is not None and world.goal.reached_by(node.end):
                return self._done(node)
            if self.merge is not None and node.parent is not None and self._dominated(node):
                continue
            self._expand(node, f)
        return self.result(Status.INFEASIBLE)

    def _key(self, f: float, h: float, surv_w: float) -> float:
        """The queue key of a plan with the admissible bound f (pathmaxed) and heuristic h: f itself in A*
        (eps_h = 1), and f + (eps_h - 1) h / surv_w in weighted A*.

        The weighted key is not pathmaxed as a whole: T + eps_h h falls along a plan that closes on the goal
        at about U (h falls as fast as T grows), so max(T + eps_h h, the parent's key) would give every plan
        the start's eps_h h(start) and order the whole queue by the tie-break, the longest plan first (full
        circles: (cw0)(cw1)(cw), 218 s, where (cw0)(aw1)(aw) is 138 s).  The bound on the cost holds as
        before: on the optimal plan f <= C* and h / surv_w <= C*, so every key there is <= eps_h C*."""
        if self.eps_h == 1.0:
            return f
        return f + (self.eps_h - 1.0) * h / surv_w if h < math.inf else math.inf

    def _evaluate(self, parent: Node, child: Child, f: float, neg_T: float) -> None:
        """Lazy evaluation of a child: its maneuvers, collision check, risk propagation and true heuristic;
        queued again with f = (T + h) / surv^w (pathmaxed with its bound f) if it survives them."""
        planner, world, weight = self.planner, self.world, self.weight
        trims = planner.trims
        ms = child.maneuvers(trims, parent.end, self.T_trim)
        t_start = self.t0_abs + parent.T
        if self.static:  # the outcome depends on the maneuvers and the static map only: kept
            if child.clear is None:
                child.clear = planner.reference_clear(world, ms, t_start)
            if not child.clear:
                return
        elif not planner.reference_clear(world, ms, t_start):
            return
        state = parent.stats
        if weight > 0.0:
            for m in ms:
                state = propagate_maneuver(trims, world, state, m, self.dt_obs, self.t0_abs, memo=self.memo)
            self.evaluations += 1
            if math.sqrt(max(float(state.Sigma[5, 5]), 0.0)) > self.max_sd:
                return  # heading spread beyond the linearisation's reach (analytic-risk.md 6.18)
            if state.surv <= 0.0:
                return
        # duration only (--no-risk): no statistics are needed during the search
        T = -neg_T
        node = Node(parent, ms, ms[-1].end, T, state, T / (state.surv ** weight) if weight > 0.0 else T,
                    parent.depth + 1)
        if self.tree is not None:
            self.tree.append(ms)
        self.counter += 1
        # a leg ends on its waypoint, where the heuristic is known
        # (an arrival alignment ends in the goal: h = 0)
        h = self.tables.h_wp[child.wp] if child.letter is None else 0.0 if child.align_s is not None \
            else self.tables.h(node.end)
        # f = (T + h) / surv^w: the final cost is T_final / surv_final^w with T_final >= T + h and
        # surv_final <= surv, so this bound is admissible and tighter than g + h
        surv_w = state.surv ** weight if weight > 0.0 else 1.0
        f_true = max((T + h) / surv_w if weight > 0.0 else T + h, f)
        heapq.heappush(self.queue, (self._key(f_true, h, surv_w), neg_T, self.counter, node, None, f_true))

    def _done(self, node: Node) -> PlanResult:
        """The first evaluated plan popped in the goal region: the optimum (within the framework)."""
        plan_ms = node.plan_maneuvers()
        plan = Plan(tuple(plan_ms), len(self.tables.wps) - 1)
        risk = evaluate_plan(self.planner.trims, self.world, plan_ms, self.dt_obs, start=self.st0, memo=self.memo)
        return PlanResult(Status.EXACT, plan, node.T, risk.p_hit, node.g if self.weight > 0 else node.T,
                          self.expansions, self.evaluations, self.generated, tuple(self.tree or ()), risk, self.eps_h)

    def _dominated(self, node: Node) -> bool:
        """An expanded plan reached the same end cell (waypoint, or position cell, heading cell and last
        reference velocity) sooner and safer; else the node is recorded in that cell."""
        assert self.merge is not None
        step, dpsi = self.merge
        last = node.maneuvers[-1]
        psi = round(node.end.psi_rad / dpsi) % round(2 * math.pi / dpsi)
        if last.kind == "leg":
            key: tuple[int, ...] = (-1, int(last.waypoint or 0), 0, psi)
        else:
            key = (ord(last.letter), round(node.end.x_m / step), round(node.end.y_m / step), psi)
        best = self.closed.get(key)
        if best is not None and any(T0 <= node.T + 1e-9 and s0 >= node.stats.surv - 1e-12 for T0, s0 in best):
            return True
        self.closed.setdefault(key, []).append((node.T, node.stats.surv))
        return False

    def _expand(self, node: Node, f: float) -> None:
        """Queue every extension of the node unbuilt, keyed by its cheap admissible bound."""
        self.expansions += 1
        weight, eps_h = self.weight, self.eps_h
        surv_w = node.stats.surv ** weight if weight > 0.0 else 1.0
        T_node = node.T
        queue = self.queue
        counter = self.counter
        exts = self.planner._extensions(node.end, self.tables, self.T_trim, self.world)
        key = self._key
        for T_ext, h0, child in exts:
            T = T_node + T_ext
            counter += 1
            bound = max((T + h0) / surv_w, f)
            heapq.heappush(queue, (bound if eps_h == 1.0 else key(bound, h0, surv_w), -T, counter, node, child, bound))
        self.counter = counter
        self.generated += len(exts)


def start_free(world: World, t0_abs: float = 0.0) -> bool:
    """The hull fits at the start (obstacles, moving ones at `t0_abs`, and the bounds): else INVALID_START."""
    return float(world.clearance(np.array([[world.start.x_m, world.start.y_m]]), t0_abs)[0]) > 0.0


def goal_point(world: World) -> tuple[bool, FloatArray]:
    """(goal_free(world), the goal's waypoint planner.waypoints.goal_waypoint), from one search of the circle."""
    fixed = world.fixed()
    wp = goal_waypoint(fixed)
    return float(fixed.clearance(wp[None, :])[0]) > 0.0, wp


def goal_free(world: World) -> bool:
    """Some point of the goal circle is free for the hull on the static map and of the parked moving obstacles
    (World.fixed; planner.waypoints.goal_waypoint: its centre, or a point on its rings at 5-95 % of the radius):
    else INVALID_GOAL.  A moving obstacle on the goal now may be gone on arrival and does not count; a parked one
    (zero velocity) stays, and the search for a plan into it used to run its whole budget to `timeout`.  Judged
    by the search that places the goal's waypoint, so a valid goal never keeps a blocked waypoint (the
    heuristic's goal node: h would be infinite everywhere)."""
    return goal_point(world)[0]


def refusal(world: World, t0_abs: float = 0.0) -> Status | None:
    """INVALID_START or INVALID_GOAL as Planner.plan answers them before any search, else None."""
    if not start_free(world, t0_abs):
        return Status.INVALID_START
    if not goal_free(world):
        return Status.INVALID_GOAL
    return None


def plan_scenario(world: World, trims: TrimLibrary, no_risk: bool = False,
                  nu0: tuple[float, float, float] | None = None, budget: Budget | None = None,
                  record_tree: bool = False) -> PlanResult:
    """One-shot planning from the world's start with the start velocity nu0 (convenience)."""
    start = initial_state(None if nu0 is None else np.asarray(nu0, dtype=float))
    return Planner(trims).plan(world, start, no_risk=no_risk, budget=budget, record_tree=record_tree)
