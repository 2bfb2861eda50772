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
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum

import numpy as np
from numpy.typing import NDArray

from planner.heuristic import Heuristic
from planner.maneuvers import Maneuver, TurnCircle, WaypointFan, displacement, make_trim, waypoint_fan, waypoint_pair
from planner.plan import Plan
from planner.progress import progress_bound
from planner.reference_check import reference_clear
from planner.risk import PlanRisk, StatState, evaluate_plan, initial_state, propagate_maneuver
from planner.trims import TrimDesign, TrimLibrary
from planner.waypoints import waypoint_library
from planner.world import ClearanceField, Pose, World

FloatArray = NDArray[np.float64]



class Status(Enum):
    EXACT = "exact"
    TIMEOUT = "timeout"
    INFEASIBLE = "infeasible"
    INVALID_START = "invalid_start"
    INVALID_GOAL = "invalid_goal"


@dataclass(frozen=True)
class Budget:
    """Search budget: node expansions, and optionally a deadline on an injected clock (ns)."""

    max_expansions: int = 20000
    deadline_ns: int | None = None
    clock_ns: Callable[[], int] | None = None

    def expired(self, expansions: int) -> bool:
        if expansions >= self.max_expansions:
            return True
        return self.deadline_ns is not None and self.clock_ns is not None and self.clock_ns() >= self.deadline_ns


@dataclass(frozen=True)
class PlanResult:
    status: Status
    plan: Plan | None
    duration_s: float
    p_hit: float
    cost_s: float
    iterations: int            # expansions (paper: "iterations of the search algorithm")
    evaluations: int           # children whose risk was propagated
    generated: int             # children queued
    tree: tuple[tuple[Maneuver, ...], ...] = ()
    risk: PlanRisk | None = None


class _Node:
    """An evaluated partial plan: its last extension's maneuvers, end pose, duration, error statistics
    and cost.  (Children wait in the queue unbuilt, as their parent and a _Child.)"""

    __slots__ = ("parent", "maneuvers", "end", "T", "stats", "g", "depth")

    def __init__(self, parent: _Node | None, maneuvers: tuple[Maneuver, ...], end: Pose, T: float,
                 stats: StatState, g: float = 0.0, depth: int = 0) -> None:
        self.parent = parent
        self.maneuvers = maneuvers
        self.end = end
        self.T = T
        self.stats = stats
        self.g = g
        self.depth = depth

    def plan_maneuvers(self) -> list[Maneuver]:
        out: list[Maneuver] = []
        node: _Node | None = self
        while node is not None:
            out[:0] = node.maneuvers
            node = node.parent
        return out


class _Child:
    """An extension of a pose, queued unbuilt: a fixed trim (`letter`), or entry `i` of the pose's
    waypoint fan (waypoint `wp` at (wx, wy), aligning turn `turn`).  Once popped it keeps its maneuvers
    and whether their reference is clear of the static map, so that a replan reaching the same pose
    (children are cached per pose, _Tables.children) does not redo them."""

    __slots__ = ("letter", "fan", "i", "wp", "wx", "wy", "turn", "ms", "clear")

    def __init__(self, letter: str | None, fan: WaypointFan | None = None, i: int = 0, wp: int = -1,
                 wx: float = 0.0, wy: float = 0.0, turn: TrimDesign | None = None) -> None:
        self.letter = letter
        self.fan = fan
        self.i = i
        self.wp = wp
        self.wx = wx
        self.wy = wy
        self.turn = turn
        self.ms: tuple[Maneuver, ...] | None = None
        self.clear: bool | None = None

    def maneuvers(self, trims: TrimLibrary, start: Pose, T_trim: float) -> tuple[Maneuver, ...]:
        if self.ms is None:
            if self.letter is not None:
                self.ms = (make_trim(trims[self.letter], start, T_trim),)
            else:
                assert self.fan is not None and self.turn is not None
                self.ms = waypoint_pair(self.turn, trims["b"], start, self.fan, self.i, (self.wx, self.wy), self.wp)
        return self.ms


_MAX_CACHED_CHILDREN = 10000  # per map: several replans' worth (under 1 kB each once built)


@dataclass
class _Tables:
    """Per (map, goal), kept across replans: heuristic, waypoints (also as lists), the heuristic at
    every waypoint and at other points asked for (trim ends, starts), and the children of the poses
    expanded (Planner._extensions)."""

    heur: Heuristic
    wps: FloatArray
    wx: list[float]
    wy: list[float]
    h_wp: list[float]
    h_at: dict[tuple[float, float], float] = field(default_factory=dict)
    children: dict[tuple[float, float, float], list[tuple[float, float, _Child]]] = field(default_factory=dict)
    n_children: int = 0

    def h(self, p: Pose) -> float:
        """heur(p.xy()), cached."""
        key = (p.x_m, p.y_m)
        hit = self.h_at.get(key)
        if hit is None:
            if len(self.h_at) > 50000:
                self.h_at.clear()
            hit = self.h_at[key] = self.heur(p.xy())
        return hit


class Planner:
    """A* planner holding caches across replans: trim library (per vessel); per (map, goal) waypoints,
    visibility-graph heuristic, goal checks and the children of expanded poses (_Tables)."""

    def __init__(self, trims: TrimLibrary) -> None:
        self.trims = trims
        self.cfg = trims.cfg
        self._maps: dict[tuple[object, ...], _Tables] = {}
        self._goals: dict[tuple[object, ...], bool] = {}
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

    def _map_key(self, world: World) -> tuple[object, ...]:
        return (tuple(o.tobytes() for o in world.obstacles), None if world.bounds is None else world.bounds.tobytes(),
                world.goal, world.footprint_radius_m, self.cfg.planner.waypoint_buffer_m)

    def _goal_valid(self, world: World, key: tuple[object, ...]) -> bool:
        """The goal is free on the static map (or a region) and some point of it is free; kept per map."""
        hit = self._goals.get(key)
        if hit is None:
            static = world.static()
            # the goal is judged against the static map: a moving obstacle on it now may be gone on arrival
            hit = not (float(static.clearance(world.goal.xy()[None, :])[0]) <= 0.0 and world.goal.radius_m < 1e-9) \
                and _goal_reachable(static)
            if len(self._goals) > 16:
                self._goals.clear()
            self._goals[key] = hit
        return hit

    def _tables(self, world: World, key: tuple[object, ...]) -> _Tables:
        hit = self._maps.get(key)
        if hit is None:
            heur = Heuristic(world, self.u_max, self.progress)
            wps = waypoint_library(world, self.cfg.planner.waypoint_buffer_m)
            hit = _Tables(heur, wps, wps[:, 0].tolist(), wps[:, 1].tolist(), [heur(w) for w in wps])
            if len(self._maps) > 16:
                self._maps.clear()
            self._maps[key] = hit
        return hit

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
        trims = self.trims
        weight = 0.0 if no_risk else cfg.risk_weight
        budget = budget or Budget(cfg.max_expansions)
        st0 = start if start is not None else initial_state()
        pts0 = np.array([[world.start.x_m, world.start.y_m]])
        if float(world.clearance(pts0, t0_abs)[0]) <= 0.0:
            return PlanResult(Status.INVALID_START, None, 0.0, 1.0, math.inf, 0, 0, 0)
        if not self._goal_valid(world, key):
            return PlanResult(Status.INVALID_GOAL, None, 0.0, 1.0, math.inf, 0, 0, 0)
        tables = self._tables(world, key)
        wps, h_wp = tables.wps, tables.h_wp  # exact heuristic at every waypoint, for the children's bounds
        h_start = tables.h(world.start)
        if math.isinf(h_start) and tables.heur.goal_free:
            # no path at all around the (inner) C-space obstacles joins the start to the goal: no plan can
            # exist, whatever the dynamics; say so now instead of exhausting the budget
            return PlanResult(Status.INFEASIBLE, None, 0.0, 1.0, math.inf, 0, 0, 0)
        root = _Node(None, (), world.start, 0.0, stats=st0, g=0.0)
        counter = 0
        # (f, -T, counter, node, None) for an evaluated node; (bound, -T, counter, parent, child) for a child
        queue: list[tuple[float, float, int, _Node, _Child | None]] = []
        heapq.heappush(queue, (h_start, 0.0, counter, root, None))
        expansions = evaluations = generated = 0
        tree: list[tuple[Maneuver, ...]] = []
        max_sd = cfg.max_heading_sd_rad
        eps_h = cfg.heuristic_weight  # 1: admissible A* (optimal); > 1: weighted A*, cost within that factor
        closed: dict[tuple[int, ...], list[tuple[float, float]]] = {}
        pruned = 0
        merge = None if cfg.merge_heading_deg <= 0.0 else (cfg.merge_position_m, math.radians(cfg.merge_heading_deg))

        def merge_key(n: _Node) -> tuple[int, ...]:
            """End state cell: waypoint (legs) or position cell, heading cell, last reference velocity."""
            assert merge is not None
            last = n.maneuvers[-1]
            psi = round(n.end.psi_rad / merge[1]) % round(2 * math.pi / merge[1])
            if last.kind == "leg":
                return (-1, int(last.waypoint or 0), 0, psi)
            return (ord(last.letter), round(n.end.x_m / merge[0]), round(n.end.y_m / merge[0]), psi)
        dt_obs = cfg.dt_obs_s
        T_trim = cfg.trim_duration_s
        static = not world.moving_edges.n_poly
        while queue:
            if budget.expired(expansions):
                return PlanResult(Status.TIMEOUT, None, 0.0, 1.0, math.inf, expansions, evaluations, generated,
                                  tuple(tree))
            f, neg_T, _, node, child = heapq.heappop(queue)
            if child is not None:
                # lazy evaluation of a child: its maneuvers, collision check, risk propagation, true heuristic
                parent = node
                ms = child.maneuvers(trims, parent.end, T_trim)
                if static:  # the outcome depends on the maneuvers and the static map only: kept
                    if child.clear is None:
                        child.clear = self.reference_clear(world, ms, t0_abs + parent.T)
                    if not child.clear:
                        continue
                elif not self.reference_clear(world, ms, t0_abs + parent.T):
                    continue
                state = parent.stats
                if weight > 0.0:
                    for m in ms:
                        state = propagate_maneuver(trims, world, state, m, dt_obs, t0_abs)
                    evaluations += 1
                    if math.sqrt(max(float(state.Sigma[5, 5]), 0.0)) > max_sd:
                        continue  # heading spread beyond the linearisation's reach (analytic-risk.md 6.18)
                    if state.surv <= 0.0:
                        continue
                # duration only (--no-risk): no statistics are needed during the search
                T = -neg_T
                node = _Node(parent, ms, ms[-1].end, T, state,
                             T / (state.surv ** weight) if weight > 0.0 else T, parent.depth + 1)
                if record_tree:
                    tree.append(ms)
                counter += 1
                # a leg ends on its waypoint, where the heuristic is known
                h = h_wp[child.wp] if child.letter is None else tables.h(node.end)
                # f = (T + h) / surv^w: the final cost is T_final / surv_final^w with T_final >= T + h and
                # surv_final <= surv, so this bound is admissible and tighter than g + h
                f_true = (T + eps_h * h) / state.surv ** weight if weight > 0.0 else T + eps_h * h
                heapq.heappush(queue, (max(f_true, f), neg_T, counter, node, None))
                continue
            if node.parent is not None and _in_goal(node.end, world):
                plan_ms = node.plan_maneuvers()
                plan = Plan(tuple(plan_ms), len(wps) - 1)
                risk = evaluate_plan(trims, world, plan_ms, dt_obs, start=st0)
                return PlanResult(Status.EXACT, plan, node.T, risk.p_hit, node.g if weight > 0 else node.T,
                                  expansions, evaluations, generated, tuple(tree), risk)
            if merge is not None and node.parent is not None:
                key = merge_key(node)
                best = closed.get(key)
                if best is not None and any(T0 <= node.T + 1e-9 and s0 >= node.stats.surv - 1e-12 for T0, s0 in best):
                    pruned += 1
                    continue  # an expanded plan reached the same state sooner and safer (dominance)
                closed.setdefault(key, []).append((node.T, node.stats.surv))
            expansions += 1
            surv_w = node.stats.surv ** weight if weight > 0.0 else 1.0
            T_node = node.T
            for T_ext, h0, child in self._extensions(node.end, tables, T_trim, world):
                T = T_node + T_ext
                bound = (T + eps_h * h0) / surv_w
                counter += 1
                generated += 1
                heapq.heappush(queue, (max(bound, f), -T, counter, node, child))
        return PlanResult(Status.INFEASIBLE, None, 0.0, 1.0, math.inf, expansions, evaluations, generated, tuple(tree))

    def _extensions(self, pose: Pose, tables: _Tables, T_trim: float, world: World) -> list[tuple[float, float, _Child]]:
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
        u_prog, slack = self.progress.speed_mps, self.progress.slack_m
        bx, by = self._fixed_bx, self._fixed_by
        dist = np.hypot([(x + c * p - s * q) - gx for p, q in zip(bx, by, strict=True)],
                        [(y + s * p + c * q) - gy for p, q in zip(bx, by, strict=True)]).tolist()
        # the straight-line parts of the heuristic (Heuristic.__call__): over U_max, and the progress bound
        out = [(T_trim, max(max(d - gr, 0.0) / u_max, max((d - gr) - slack, 0.0) / u_prog), _Child(ch))
               for d, ch in zip(dist, self.cfg.planner.trims, strict=True)]
        fan = waypoint_fan(self._circles, pose, tables.wps, skip_within_m=1e-6)
        if fan.target:
            ok = tables.heur.segments_clear(fan.starts, fan.ends).tolist()
            u_leg = self.trims["b"].u_r
            h_wp, turns, wx, wy = tables.h_wp, self._turns, tables.wx, tables.wy
            for i, leg_m in enumerate(fan.leg_m):
                # a turn ending on its waypoint leaves no leg
                if ok[i] and leg_m >= 1e-6:
                    k = fan.target[i]
                    child = _Child(None, fan, i, k, wx[k], wy[k], turns[fan.turn[i]])
                    out.append((fan.tau[i] + leg_m / u_leg, h_wp[k], child))
        if tables.n_children > _MAX_CACHED_CHILDREN:
            tables.children.clear()
            tables.n_children = 0
        tables.children[key] = out
        tables.n_children += len(out)
        return out


def _in_goal(p: Pose, world: World) -> bool:
    return math.hypot(p.x_m - world.goal.x_m, p.y_m - world.goal.y_m) <= world.goal.radius_m + 1e-9


def _goal_reachable(world: World) -> bool:
    """Some point of the goal region is free (centre, or a point on a ring inside it)."""
    g = world.goal
    ang = np.linspace(0.0, 2.0 * math.pi, 16, endpoint=False)
    pts = [np.array([[g.x_m, g.y_m]])]
    for frac in (0.5, 1.0):
        pts.append(np.stack([g.x_m + frac * g.radius_m * np.cos(ang), g.y_m + frac * g.radius_m * np.sin(ang)], axis=1))
    return bool(np.any(world.clearance(np.vstack(pts)) > 0.0))


def plan_scenario(world: World, trims: TrimLibrary, no_risk: bool = False,
                  nu0: tuple[float, float, float] | None = None, budget: Budget | None = None,
                  record_tree: bool = False) -> PlanResult:
    """One-shot planning from the world's start with the start velocity nu0 (convenience)."""
    start = initial_state(None if nu0 is None else np.asarray(nu0, dtype=float))
    return Planner(trims).plan(world, start, no_risk=no_risk, budget=budget, record_tree=record_tree)
