"""Independent reference implementations for the planner tests: brute-force plan enumeration and an
exact visibility-graph shortest path around outer C-space approximations (own Dijkstra)."""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import numpy as np

from planner.maneuvers import Maneuver, make_alignment, make_trim, make_waypoint_maneuver
from planner.risk import StatState, initial_state, propagate_maneuver
from planner.search import Planner
from planner.waypoints import waypoint_library
from planner.world import Pose, World

GOAL_EPS = 1e-9


def in_circle(p: Pose, world: World) -> bool:
    return math.hypot(p.x_m - world.goal.x_m, p.y_m - world.goal.y_m) <= world.goal.radius_m + GOAL_EPS


def in_goal(p: Pose, world: World) -> bool:
    """The planner's goal test (planner.world.Goal.reached_by), restated: in the circle, and on the goal heading
    within its tolerance when the goal has one."""
    g = world.goal
    if not in_circle(p, world):
        return False
    if math.isnan(g.heading_rad):
        return True
    off = (p.psi_rad - g.heading_rad + math.pi) % (2.0 * math.pi) - math.pi
    return abs(off) <= g.heading_tol_rad


@dataclass
class Best:
    cost: float = math.inf
    T: float = math.inf
    surv: float = 0.0
    seq: tuple[Maneuver, ...] = ()
    visited: int = 0


def exhaustive(planner: Planner, world: World, depth: int, no_risk: bool = False,
               start: StatState | None = None, t0_abs: float = 0.0) -> Best:
    """Minimum cost over every maneuver sequence of at most `depth` extensions (each a fixed trim of
    cfg.trims or a waypoint maneuver with an aligning turn of cfg.turn_trims, and with a goal heading,
    in the goal circle off heading, the arrival alignments 'd' and 'f' that end in the circle) whose
    nominal reference is clear and that ends in the goal region.  Cost T / surv^w (risk) or T (no_risk).

    Branches are cut only when their duration alone already exceeds the best cost found (every
    cost is >= T, so this loses nothing); the same feasibility rules as the planner apply (nominal
    reference clear, heading spread within max_heading_sd_rad, survival > 0).
    """
    cfg = planner.cfg.planner
    trims = planner.trims
    weight = 0.0 if no_risk else cfg.risk_weight
    wps = waypoint_library(world, cfg.waypoint_buffer_m)
    best = Best()

    def extensions(pose: Pose) -> list[tuple[Maneuver, ...]]:
        out: list[tuple[Maneuver, ...]] = [(make_trim(trims[ch], pose, cfg.trim_duration_s),) for ch in cfg.trims]
        for i, w in enumerate(wps):
            if math.hypot(float(w[0]) - pose.x_m, float(w[1]) - pose.y_m) < 1e-6:
                continue
            for ch in cfg.turn_trims:
                pair = make_waypoint_maneuver(trims[ch], trims["b"], pose, w, i)
                if pair is not None:
                    out.append(pair)
        if not math.isnan(world.goal.heading_rad) and in_circle(pose, world) and not in_goal(pose, world):
            for ch in ("d", "f"):
                al = make_alignment(trims[ch], pose, world.goal.heading_rad)
                if al is not None and in_circle(al.end, world):      # an alignment ends its plan
                    out.append((al,))
        return out

    def rec(seq: tuple[Maneuver, ...], pose: Pose, T: float, state: StatState, d: int) -> None:
        if d > 0 and in_goal(pose, world):
            cost = T / state.surv ** weight if weight > 0 else T
            if cost < best.cost:
                best.cost, best.T, best.surv, best.seq = cost, T, state.surv, seq
            return
        if d == depth:
            return
        for ext in extensions(pose):
            T2 = T + sum(m.duration_s for m in ext)
            if best.cost < T2:
                continue
            if not planner.reference_clear(world, ext, t0_abs + T):
                continue
            best.visited += 1
            st = state
            if weight > 0:
                for m in ext:
                    st = propagate_maneuver(trims, world, st, m, cfg.dt_obs_s, t0_abs)
                if math.sqrt(max(float(st.Sigma[5, 5]), 0.0)) > cfg.max_heading_sd_rad or st.surv <= 0.0:
                    continue
            rec(seq + ext, ext[-1].end, T2, st, d + 1)

    rec((), world.start, 0.0, start if start is not None else initial_state(), 0)
    return best


def plan_depth(maneuvers: tuple[Maneuver, ...]) -> int:
    """Number of search extensions in a plan: fixed trims, waypoint maneuvers (turn + leg = one) and the
    arrival alignment."""
    return sum(1 for m in maneuvers if m.kind in ("trim", "leg", "align"))


# --- geometry for the heuristic upper bound ---------------------------------------------------

def ngon(radius: float, n: int = 16) -> np.ndarray:
    """Regular n-gon circumscribed about the circle of `radius` (its edges touch the circle)."""
    R = radius / math.cos(math.pi / n)
    ang = 2.0 * math.pi * (np.arange(n) + 0.5) / n
    return np.stack([R * np.cos(ang), R * np.sin(ang)], axis=1)


def convex_hull(pts: np.ndarray) -> np.ndarray:
    """Andrew's monotone chain, counter-clockwise, no collinear points."""
    P = sorted({(float(x), float(y)) for x, y in pts})
    if len(P) < 3:
        return np.array(P)

    def cross(o: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[tuple[float, float]] = []
    for p in P:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list[tuple[float, float]] = []
    for p in reversed(P):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


def is_convex(poly: np.ndarray) -> bool:
    e = np.roll(poly, -1, axis=0) - poly
    cross = e[:, 0] * np.roll(e[:, 1], -1) - e[:, 1] * np.roll(e[:, 0], -1)
    return bool(np.all(cross > 0) or np.all(cross < 0))


def outer_cspace_pieces(poly: np.ndarray, radius: float) -> list[np.ndarray]:
    """Convex polygons whose union covers poly (+) disc(radius) except the polygon's interior: per
    edge, the convex hull of the edge (+) a circumscribed 16-gon.  A point within `radius` of the
    polygon is within `radius` of one of its edges or inside the polygon, and the polygon's boundary
    lies in the interior of the pieces (radius > 0), so a path from outside can never reach the
    polygon's interior without entering a piece: for shortest paths the pieces are the outer
    C-space obstacle."""
    g = ngon(radius)
    n = len(poly)
    if is_convex(poly):
        return [convex_hull(np.vstack([v + g for v in poly]))]  # convex: one piece, the exact sum
    return [convex_hull(np.vstack([poly[i] + g, poly[(i + 1) % n] + g])) for i in range(n)]


class Pieces:
    """Convex CCW polygons in padded arrays, for vectorised interior and separating-axis queries."""

    def __init__(self, pieces: list[np.ndarray]) -> None:
        m = max(len(q) for q in pieces)
        self.V = np.stack([np.vstack([q, np.repeat(q[:1], m - len(q), axis=0)]) for q in pieces])  # (P, m, 2)
        N = []
        for q in pieces:
            e = np.roll(q, -1, axis=0) - q
            nrm = np.stack([e[:, 1], -e[:, 0]], axis=1) / np.hypot(e[:, 0], e[:, 1])[:, None]  # outward (CCW)
            N.append(np.vstack([nrm, np.repeat(nrm[:1], m - len(q), axis=0)]))
        self.N = np.stack(N)                                              # (P, m, 2)
        proj = np.einsum("pak,pvk->pav", self.N, self.V)                  # every vertex on every own axis
        self.qmax = proj.max(axis=2)                                       # (P, m): = offset of that edge
        self.qmin = proj.min(axis=2)

    def blocked(self, pts: np.ndarray, tol: float = 1e-9) -> np.ndarray:
        """(k,) points strictly inside some piece (more than tol inside every edge line)."""
        s = np.einsum("pak,jk->jpa", self.N, np.atleast_2d(pts)) - self.qmax[None]
        return np.asarray((s < -tol).all(axis=2).any(axis=1), dtype=bool)

    def segments_free(self, a: np.ndarray, b: np.ndarray, eps: float = 1e-9) -> np.ndarray:
        """(k,) segments a[k] b[k] that enter no piece's interior (separating-axis test: the piece's
        edge normals and the segment's normal; touching is allowed)."""
        pa = np.einsum("pak,jk->jpa", self.N, a)
        pb = np.einsum("pak,jk->jpa", self.N, b)
        sep = ((np.maximum(pa, pb) <= self.qmin[None] + eps) | (np.minimum(pa, pb) >= self.qmax[None] - eps)).any(axis=2)
        d = b - a
        L = np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-300)
        n = np.stack([-d[:, 1], d[:, 0]], axis=1) / L[:, None]           # (k, 2)
        off = np.einsum("jk,jk->j", n, a)
        pv = np.einsum("jk,pvk->jpv", n, self.V) - off[:, None, None]
        sep |= (pv.max(axis=2) <= eps) | (pv.min(axis=2) >= -eps)
        return np.asarray(sep.all(axis=1), dtype=bool)


def shortest_path_length(start: np.ndarray, goal: np.ndarray, pieces: list[np.ndarray]) -> float:
    """Exact shortest path from start to goal avoiding the interiors of the convex pieces: Dijkstra on
    the visibility graph of start, goal and every piece vertex not strictly inside another piece."""
    P = Pieces(pieces)
    verts = np.vstack(pieces)
    verts = verts[~P.blocked(verts)]
    nodes = np.vstack([np.asarray(start, float)[None], np.asarray(goal, float)[None], verts])
    n = len(nodes)
    dist = np.full(n, math.inf)
    dist[0] = 0.0
    heap = [(0.0, 0)]
    done = np.zeros(n, dtype=bool)
    while heap:
        dk, k = heapq.heappop(heap)
        if done[k]:
            continue
        done[k] = True
        if k == 1:
            return dk
        w = np.hypot(*(nodes - nodes[k]).T)
        cand = np.flatnonzero(~done & (dk + w < dist))
        if len(cand) == 0:
            continue
        ok = P.segments_free(np.repeat(nodes[k][None], len(cand), axis=0), nodes[cand])
        for j in cand[ok]:
            dist[j] = dk + w[j]
            heapq.heappush(heap, (float(dist[j]), int(j)))
    return math.inf


class GoalDistances:
    """Shortest distances to `goal` around the convex pieces, for many query points: Dijkstra from the
    goal over the visibility graph once, then d(x) = min over nodes n visible from x of |x n| + D(n)
    (a shortest path leaves x straight towards a graph node or the goal)."""

    def __init__(self, goal: np.ndarray, pieces: list[np.ndarray]) -> None:
        self.P = Pieces(pieces)
        verts = np.vstack(pieces)
        verts = verts[~self.P.blocked(verts)]
        self.nodes = np.vstack([np.asarray(goal, float)[None], verts])
        n = len(self.nodes)
        dist = np.full(n, math.inf)
        dist[0] = 0.0
        heap = [(0.0, 0)]
        done = np.zeros(n, dtype=bool)
        while heap:
            dk, k = heapq.heappop(heap)
            if done[k]:
                continue
            done[k] = True
            w = np.hypot(*(self.nodes - self.nodes[k]).T)
            cand = np.flatnonzero(~done & (dk + w < dist))
            if len(cand) == 0:
                continue
            ok = self.P.segments_free(np.repeat(self.nodes[k][None], len(cand), axis=0), self.nodes[cand])
            for j in cand[ok]:
                dist[j] = dk + w[j]
                heapq.heappush(heap, (float(dist[j]), int(j)))
        self.D = dist

    def __call__(self, x: np.ndarray) -> float:
        w = np.hypot(*(self.nodes - x).T) + self.D
        cand = np.flatnonzero(np.isfinite(w))
        ok = self.P.segments_free(np.repeat(np.asarray(x, float)[None], len(cand), axis=0), self.nodes[cand])
        return float(w[cand][ok].min()) if ok.any() else math.inf
