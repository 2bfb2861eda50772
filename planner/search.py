"""Risk-aware A* over partial plans (paper Algorithm 1), with lazy evaluation and typed results. Pure.

Children are queued first with a cheap admissible bound (duration so far over the parent's
survival, plus straight-line time to the goal); only when a child reaches the front of the queue
is its nominal reference checked against the obstacles (with the footprint), its error statistics
and P(hit) propagated (planner.risk), and its visibility-graph heuristic computed; it is then
queued again with its true f = g + h.  Since every bound is below the true f, the first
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
from planner.maneuvers import Maneuver, make_trim, make_waypoint_maneuver
from planner.plan import Plan
from planner.risk import PlanRisk, StatState, evaluate_plan, initial_state, propagate_maneuver
from planner.trims import TrimLibrary
from planner.waypoints import waypoint_library
from planner.world import Pose, World

FloatArray = NDArray[np.float64]

COLLISION_STEP_M = 0.02      # spacing of the nominal-reference collision check along the path
COLLISION_STEP_S = 0.25      # ... and in time (turns in place barely move)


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


@dataclass(eq=False)
class _Node:
    parent: _Node | None
    maneuvers: tuple[Maneuver, ...]
    end: Pose
    T: float
    t_parent: float
    stats: StatState | None = None
    g: float = 0.0
    depth: int = 0
    bound: float = 0.0
    children: list[_Node] = field(default_factory=list)

    def plan_maneuvers(self) -> list[Maneuver]:
        out: list[Maneuver] = []
        node: _Node | None = self
        while node is not None:
            out[:0] = node.maneuvers
            node = node.parent
        return out


class Planner:
    """A* planner holding caches across replans: trim library (per vessel), waypoints and
    visibility-graph heuristic per (map, goal)."""

    def __init__(self, trims: TrimLibrary) -> None:
        self.trims = trims
        self.cfg = trims.cfg
        self._maps: dict[tuple[object, ...], tuple[Heuristic, FloatArray]] = {}
        self.u_max = max(float(np.hypot(t.nu_r[0], t.nu_r[1])) for t in trims.trims.values())

    def map_tables(self, world: World) -> tuple[Heuristic, FloatArray]:
        key = (tuple(o.tobytes() for o in world.obstacles),
               None if world.bounds is None else world.bounds.tobytes(),
               world.goal, world.footprint_radius_m, self.cfg.planner.waypoint_buffer_m)
        hit = self._maps.get(key)
        if hit is None:
            hit = (Heuristic(world, self.u_max), waypoint_library(world, self.cfg.planner.waypoint_buffer_m))
            if len(self._maps) > 16:
                self._maps.clear()
            self._maps[key] = hit
        return hit

    def reference_clear(self, world: World, ms: tuple[Maneuver, ...], t0: float) -> bool:
        """Nominal reference of the maneuvers (footprint included) clear of obstacles and inside bounds."""
        t = t0
        for m in ms:
            if not world.moving_edges.n_poly and self._far_from_everything(world, m):
                t += m.duration_s
                continue
            speed = math.hypot(m.nu_r[0], m.nu_r[1])
            n = max(1, int(math.ceil(max(m.duration_s * speed / COLLISION_STEP_M, m.duration_s / COLLISION_STEP_S))))
            taus = np.linspace(0.0, m.duration_s, n + 1)
            pts = m.reference(taus)[:, 0:2]
            clear = world.clearance(pts, t + taus) if world.moving_edges.n_poly else world.clearance(pts)
            if float(clear.min()) <= 0.0:
                return False
            t += m.duration_s
        return True

    @staticmethod
    def _far_from_everything(world: World, m: Maneuver) -> bool:
        """Broad phase: the maneuver's path (within a disc around its chord) is clear of every
        obstacle's bounding box and well inside the bounds' half-planes, so the fine check can be skipped."""
        r = world.footprint_radius_m
        cx, cy = 0.5 * (m.start.x_m + m.end.x_m), 0.5 * (m.start.y_m + m.end.y_m)
        speed = math.hypot(m.nu_r[0], m.nu_r[1])
        reach = 0.5 * speed * m.duration_s + r + 1e-6  # the path lies within half its length of the chord's middle
        if world.edges.n_poly:
            lo, hi = world.edges.lo, world.edges.hi
            gx = np.maximum(np.maximum(lo[:, 0] - cx, cx - hi[:, 0]), 0.0)
            gy = np.maximum(np.maximum(lo[:, 1] - cy, cy - hi[:, 1]), 0.0)
            if float(np.min(gx * gx + gy * gy)) <= reach * reach:
                return False
        if world.bound_edges.n_poly:
            hp = world.bound_halfplanes
            if hp is None or float(np.min(hp[0] @ np.array([cx, cy]) - hp[1])) <= reach:
                return False
        return True

    def plan(self, world: World, start: StatState | None = None, t0_abs: float = 0.0, no_risk: bool = False,
             budget: Budget | None = None, record_tree: bool = False) -> PlanResult:
        """Plan from world.start to the goal region.  `start` carries the measured velocity, mean pose
        error and covariance at the start (default: at rest, perfect knowledge)."""
        cfg = self.cfg.planner
        trims = self.trims
        weight = 0.0 if no_risk else cfg.risk_weight
        budget = budget or Budget(cfg.max_expansions)
        st0 = start if start is not None else initial_state()
        goal_xy = world.goal.xy()
        pts0 = np.array([[world.start.x_m, world.start.y_m]])
        if float(world.clearance(pts0, t0_abs)[0]) <= 0.0:
            return PlanResult(Status.INVALID_START, None, 0.0, 1.0, math.inf, 0, 0, 0)
        # the goal is judged against the static map: a moving obstacle on it now may be gone on arrival
        if float(world.static().clearance(goal_xy[None, :])[0]) <= 0.0 and world.goal.radius_m < 1e-9:
            return PlanResult(Status.INVALID_GOAL, None, 0.0, 1.0, math.inf, 0, 0, 0)
        if not _goal_reachable(world.static()):
            return PlanResult(Status.INVALID_GOAL, None, 0.0, 1.0, math.inf, 0, 0, 0)
        heur, wps = self.map_tables(world)
        h_wp = [heur(w) for w in wps]  # exact heuristic at every waypoint, for the children's bounds
        root = _Node(None, (), world.start, 0.0, 0.0, stats=st0, g=0.0)
        counter = 0
        queue: list[tuple[float, float, int, _Node]] = []
        heapq.heappush(queue, (heur(world.start.xy()), 0.0, counter, root))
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
        while queue:
            if budget.expired(expansions):
                return PlanResult(Status.TIMEOUT, None, 0.0, 1.0, math.inf, expansions, evaluations, generated,
                                  tuple(tree))
            f, _, _, node = heapq.heappop(queue)
            if node.stats is None:
                # lazy evaluation of a child: collision check, risk propagation, true heuristic
                parent = node.parent
                assert parent is not None and parent.stats is not None
                if not self.reference_clear(world, node.maneuvers, t0_abs + node.t_parent):
                    continue
                state = parent.stats
                if weight > 0.0:
                    for m in node.maneuvers:
                        state = propagate_maneuver(trims, world, state, m, dt_obs, t0_abs)
                    evaluations += 1
                    if math.sqrt(max(float(state.Sigma[5, 5]), 0.0)) > max_sd:
                        continue  # heading spread beyond the linearisation's reach (analytic-risk.md 6.18)
                    if state.surv <= 0.0:
                        continue
                # duration only (--no-risk): no statistics are needed during the search
                node.stats = state
                node.g = node.T / (state.surv ** weight) if weight > 0.0 else node.T
                if record_tree:
                    tree.append(node.maneuvers)
                counter += 1
                h = heur(node.end.xy())
                # f = (T + h) / surv^w: the final cost is T_final / surv_final^w with T_final >= T + h and
                # surv_final <= surv, so this bound is admissible and tighter than g + h
                f_true = (node.T + eps_h * h) / state.surv ** weight if weight > 0.0 else node.T + eps_h * h
                heapq.heappush(queue, (max(f_true, f), -node.T, counter, node))
                continue
            if node.parent is not None and _in_goal(node.end, world):
                ms = node.plan_maneuvers()
                plan = Plan(tuple(ms), len(wps) - 1)
                risk = evaluate_plan(trims, world, ms, dt_obs, start=st0)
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
            for ext in self._extensions(node.end, wps, T_trim, heur):
                T = node.T + sum(m.duration_s for m in ext)
                child = _Node(node, ext, ext[-1].end, T, node.T, depth=node.depth + 1)
                wp = ext[-1].waypoint
                h0 = h_wp[wp] if wp is not None else \
                    max(0.0, float(np.hypot(*(child.end.xy() - goal_xy))) - world.goal.radius_m) / self.u_max
                bound = (T + eps_h * h0) / surv_w
                counter += 1
                generated += 1
                heapq.heappush(queue, (max(bound, f), -T, counter, child))
        return PlanResult(Status.INFEASIBLE, None, 0.0, 1.0, math.inf, expansions, evaluations, generated, tuple(tree))

    def _extensions(self, pose: Pose, wps: FloatArray, T_trim: float, heur: Heuristic) -> list[tuple[Maneuver, ...]]:
        """Every fixed trim of the library and every waypoint maneuver (each allowed aligning turn)
        whose straight leg does not certainly cross an obstacle (Heuristic.segments_clear)."""
        cfg = self.cfg.planner
        out: list[tuple[Maneuver, ...]] = [(make_trim(self.trims[ch], pose, T_trim),) for ch in cfg.trims]
        leg = self.trims["b"]
        pairs: list[tuple[Maneuver, Maneuver]] = []
        for i, w in enumerate(wps):
            if math.hypot(float(w[0]) - pose.x_m, float(w[1]) - pose.y_m) < 1e-6:
                continue
            for ch in cfg.turn_trims:
                pair = make_waypoint_maneuver(self.trims[ch], leg, pose, w, i)
                if pair is not None:
                    pairs.append(pair)
        if pairs:
            a = np.array([[p[1].start.x_m, p[1].start.y_m] for p in pairs])
            b = np.array([[p[1].end.x_m, p[1].end.y_m] for p in pairs])
            ok = heur.segments_clear(a, b)
            out.extend(p for p, keep in zip(pairs, ok, strict=True) if keep)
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
