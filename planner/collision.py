"""Collision probability of one predicted sample against the obstacles (paper IV-B, eqs 5-10 as restored
in analytic-risk.md 4), with the corner refinements of docs/risk-model.md. Pure.

Per sample time t_k and obstacle j (4.1): the nearest point q of the C-space obstacle to the
predicted mean position p_hat, the unit direction n towards it, the separation d from the
*reference* position and the error component y = h'e along n.  Then (4.2, 4.4, 4.5)

    P_kj     = 1 - Phi(alpha),  alpha = (d - ybar) / sqrt(Sigma_y)
    ybar+    = ybar - sigma lambda,      Sigma_y+ = Sigma_y (1 - alpha lambda - lambda^2),  lambda = phi/Phi
    ebar+    = ebar + k (ybar+ - ybar),  Sigma+ = Sigma + k k' (Sigma_y+ - Sigma_y),  k = Sigma h / Sigma_y
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy.special import log_ndtr, ndtr, ndtri

from planner.geometry import EdgeSet, vertex_at
from planner.world import World

FloatArray = NDArray[np.float64]

ALPHA_SKIP = 8.0        # P < 1e-15 beyond this many sigmas: skip the obstacle
SIGMA_EPS = 1e-14       # m^2: below this the position is deterministic (P is a step function)
CORNER_ALPHA = 3.7      # corner refinements only where the half-plane P exceeds ~1e-4 (alpha < 3.7)
_LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)


def truncate_gaussian(ybar: float, Sy: float, d: float) -> tuple[float, float, float]:
    """Survivors of y <= d for y ~ N(ybar, Sy): (P(y > d), mean+, variance+), stable in the tails."""
    if Sy <= SIGMA_EPS:
        return (1.0, ybar, Sy) if ybar >= d else (0.0, ybar, Sy)
    sy = math.sqrt(Sy)
    alpha = (d - ybar) / sy
    P = float(ndtr(-alpha))
    lam = math.exp(-0.5 * alpha * alpha - _LOG_SQRT_2PI - float(log_ndtr(alpha)))
    var_ratio = max(1.0 - alpha * lam - lam * lam, 0.0)
    return P, ybar - sy * lam, Sy * var_ratio


_GL_X, _GL_W = np.polynomial.legendre.leggauss(24)
_CONE_S = np.linspace(0.0, 1.0, 17)   # directions searched across a corner's normal cone


def bvn_cdf(h: float, k: float, rho: float) -> float:
    """P(X <= h, Y <= k) for standard normals with correlation rho (Sheppard's integral):
    Phi(h) Phi(k) + 1/(2 pi) int_0^asin(rho) exp(-(h^2 - 2 h k sin t + k^2) / (2 cos^2 t)) dt,
    by 24-point Gauss-Legendre; rho is clipped to +/-0.999."""
    rho = min(0.999, max(-0.999, rho))
    base = float(ndtr(h)) * float(ndtr(k))
    top = math.asin(rho)
    if top == 0.0:
        return base
    t = 0.5 * top * (_GL_X + 1.0)
    st, ct2 = np.sin(t), np.cos(t) ** 2
    f = np.exp(-(h * h - 2.0 * h * k * st + k * k) / (2.0 * ct2))
    return min(1.0, max(0.0, base + 0.5 * top * float(np.dot(_GL_W, f)) / (2.0 * math.pi)))


_Edge = tuple[float, float, float, float, float]
_Corner = tuple[float, float, float, float, float, float]


def _edge_tables(edges: EdgeSet) -> tuple[list[list[_Edge]], list[list[_Corner | None]]]:
    """Per polygon its real edges as (sx, sy, vx, vy, 1/len2) and per vertex, if convex, the vertex and
    the outward unit normals of its two incident edges; Python floats, built once per EdgeSet (the
    per-sample queries touch a handful of edges, where scalar code beats numpy's per-call overhead)."""
    cached = edges.__dict__.get("_scalar_tables")
    if cached is not None:
        return cached  # type: ignore[no-any-return]
    tab: list[list[_Edge]] = []
    corners: list[list[_Corner | None]] = []
    for row in range(edges.n_poly):
        n = int(edges.n_edges[row])
        st, vec, inv = edges.start[row].tolist(), edges.vec[row].tolist(), edges.inv_len2[row].tolist()
        tab.append([(st[k][0], st[k][1], vec[k][0], vec[k][1], inv[k]) for k in range(n)])
        cs: list[_Corner | None] = []
        for k in range(n):
            c = edges.corner_normals(row, k, 0.0)
            cs.append(None if c is None else (float(c[0][0]), float(c[0][1]), float(c[1][0]), float(c[1][1]),
                                              float(c[2][0]), float(c[2][1])))
        corners.append(cs)
    out = (tab, corners)
    object.__setattr__(edges, "_scalar_tables", out)
    return out


_Cone = tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]


def _cone_tables(edges: EdgeSet) -> list[list[_Cone | None]]:
    """Per convex vertex the directions searched across its normal cone (_CONE_S) as arrays
    (ux, uy, ux ux, 2 ux uy, uy uy), computed once per EdgeSet with the arithmetic condition_on_obstacles
    used per sample (translation leaves them unchanged, so moving obstacles share them)."""
    cached = edges.__dict__.get("_cone_tables")
    if cached is not None:
        return cached  # type: ignore[no-any-return]
    out: list[list[_Cone | None]] = []
    for row in _edge_tables(edges)[1]:
        cones: list[_Cone | None] = []
        for c in row:
            if c is None:
                cones.append(None)
                continue
            th1 = math.atan2(c[3], c[2])
            dth = (math.atan2(c[5], c[4]) - th1) % (2.0 * math.pi)
            th = th1 + dth * _CONE_S
            ux, uy = np.cos(th), np.sin(th)
            cones.append((ux, uy, ux * ux, 2.0 * ux * uy, uy * uy))
        out.append(cones)
    object.__setattr__(edges, "_cone_tables", out)
    return out


def _nearest_one(tab: list[_Edge], px: float, py: float, ox: float, oy: float
                 ) -> tuple[float, float, float, bool, int, float]:
    """EdgeSet.nearest for one point and one polygon (translated by (ox, oy)), in scalar arithmetic with
    the same operations: (qx, qy, dist, inside, edge, t); the first nearest edge wins, as argmin."""
    best_d2 = math.inf
    bq = (0.0, 0.0)
    be, bt = 0, 0.0
    crossings = 0
    for k, (sx, sy, vx, vy, inv) in enumerate(tab):
        sx += ox
        sy += oy
        rx, ry = px - sx, py - sy
        t = (rx * vx + ry * vy) * inv
        t = 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)
        dx, dy = rx - t * vx, ry - t * vy
        d2 = dx * dx + dy * dy
        if d2 < best_d2:
            best_d2, be, bt = d2, k, t
            bq = (sx + t * vx, sy + t * vy)
        if (sy > py) != (sy + vy > py) and px < sx + (py - sy) * vx / vy:
            crossings += 1
    return bq[0], bq[1], math.sqrt(best_d2), crossings % 2 == 1, be, bt


def _corner_at(corners: list[_Corner | None], n: int, edge: int, t: float) -> _Corner | None:
    """EdgeSet.corner_normals from the table: the convex vertex the nearest point (edge, t) sits on."""
    k = vertex_at(n, edge, t)
    return None if k is None else corners[k]


def _skip_distance(Sxx: float, Sxy: float, Syy: float) -> float:
    """ALPHA_SKIP sd of the position in its widest direction (the 2x2 block's top eigenvalue): every
    per-obstacle test skips at margin >= ALPHA_SKIP sqrt(n' S n) <= this, so no test beyond it counts."""
    half_tr, half_df = 0.5 * (Sxx + Syy), 0.5 * (Sxx - Syy)
    lam_max = half_tr + math.sqrt(half_df * half_df + Sxy * Sxy)
    return ALPHA_SKIP * math.sqrt(max(lam_max, 0.0))


def beyond_reach(clear_ref: float, ebar: FloatArray, Sigma: FloatArray) -> bool:
    """condition_on_obstacles' broad phase from a lower bound `clear_ref` on the static clearance at the
    *reference* position: the mean lies within |p_e| of it (clearance is 1-Lipschitz), so if even then
    nothing is within ALPHA_SKIP sd of the mean, every test would skip (survival 1, statistics unchanged)."""
    skip = _skip_distance(Sigma.item(3, 3), Sigma.item(3, 4), Sigma.item(4, 4))
    return clear_ref - math.hypot(ebar.item(3), ebar.item(4)) > skip


class _Probe:
    """One sample's obstacle tests (condition_on_obstacles): the mean position p_hat = (hx, hy) placed by
    the reference pose (px, py, heading cos c / sin s) and the mean error (ex, ey), the position block of
    Sigma in the reference frame, and the queue of half-plane tests (margin, n_ref_x, n_ref_y, d)."""

    __slots__ = ("c", "s", "px", "py", "ex", "ey", "hx", "hy", "radius", "Sxx", "Sxy", "Syy", "tests")

    def __init__(self, ref: FloatArray | tuple[float, float, float], ebar: FloatArray, Sigma: FloatArray,
                 radius: float) -> None:
        psi = float(ref[2])
        self.c, self.s = c, s = math.cos(psi), math.sin(psi)
        self.px, self.py = px, py = float(ref[0]), float(ref[1])
        self.ex, self.ey = ex, ey = ebar.item(3), ebar.item(4)
        self.hx, self.hy = px + c * ex - s * ey, py + s * ex + c * ey
        self.radius = radius
        self.Sxx, self.Sxy, self.Syy = Sigma.item(3, 3), Sigma.item(3, 4), Sigma.item(4, 4)
        self.tests: list[tuple[float, float, float, float]] = []

    def add(self, qx: float, qy: float, dist: float, corner: _Corner | None = None, cone: _Cone | None = None) -> bool:
        """Queue the test towards boundary point q at `dist` from p_hat; False: the mean is inside.

        Half-plane (eq 6) through q.  If q is a convex corner, the half-plane is the least likely of the
        corner's supporting half-planes (in the Mahalanobis sense), and its probability is replaced by
        that of the wedge between the two offset edges (a bivariate normal orthant) when smaller - all
        contain the rounded corner - carried by an equivalent half-plane distance so that the
        truncation (eqs 8-10) stays one-dimensional (_corner_test).
        """
        margin = dist - self.radius
        if margin <= 0.0:
            return False
        c, s, hx, hy = self.c, self.s, self.hx, self.hy
        Sxx, Sxy, Syy = self.Sxx, self.Sxy, self.Syy
        nx, ny = (qx - hx) / dist, (qy - hy) / dist
        rx, ry = c * nx + s * ny, -s * nx + c * ny       # n in the reference frame
        Sy = rx * rx * Sxx + 2.0 * rx * ry * Sxy + ry * ry * Syy
        if margin >= ALPHA_SKIP * math.sqrt(max(Sy, 0.0)):
            return True
        d = nx * (qx - self.px) + ny * (qy - self.py) - self.radius
        # the corner refinements only ever lower P: not worth their cost where the half-plane P is negligible
        if corner is not None and cone is not None and Sy > SIGMA_EPS and margin < CORNER_ALPHA * math.sqrt(Sy):
            refined = self._corner_test(margin, Sy, rx, ry, d, corner, cone)
            if refined is None:
                return True
            rx, ry, d = refined
        self.tests.append((margin, rx, ry, d))
        return True

    def _corner_test(self, margin: float, Sy: float, rx: float, ry: float, d: float, corner: _Corner,
                     cone: _Cone) -> tuple[float, float, float] | None:
        """The corner refinements of add's half-plane (rx, ry, d): the test's (n_ref_x, n_ref_y, d), or None
        when its probability is below 1e-15 (no test)."""
        c, s, hx, hy, ex, ey, radius = self.c, self.s, self.hx, self.hy, self.ex, self.ey, self.radius
        Sxx, Sxy, Syy = self.Sxx, self.Sxy, self.Syy
        vx_, vy_, n1x, n1y, n2x, n2y = corner
        # world-frame covariance of the position error
        wxx = c * c * Sxx - 2 * c * s * Sxy + s * s * Syy
        wyy = s * s * Sxx + 2 * c * s * Sxy + c * c * Syy
        wxy = c * s * (Sxx - Syy) + (c * c - s * s) * Sxy
        # (1) every outward normal u of the corner's normal cone gives a half-plane containing the whole
        # (convex) C-obstacle, touching it at v + r u: take the least likely one (largest margin / sd)
        # instead of the tangent at the Euclidean nearest point
        ux, uy, uxx, uxy2, uyy = cone     # the cone's directions (_cone_tables)
        m_u = ux * (hx - vx_) + uy * (hy - vy_) - radius
        sd_u = np.sqrt(np.maximum(uxx * wxx + uxy2 * wxy + uyy * wyy, 1e-300))
        k = int(np.argmax(m_u / sd_u))
        if m_u[k] / sd_u[k] > margin / math.sqrt(Sy):
            nx, ny = -float(ux[k]), -float(uy[k])
            rx, ry = c * nx + s * ny, -s * nx + c * ny
            Sy = rx * rx * Sxx + 2.0 * rx * ry * Sxy + ry * ry * Syy
            d = (ex * rx + ey * ry) + float(m_u[k])   # d - ybar = the margin along n
        P_hp = float(ndtr(-(d - (ex * rx + ey * ry)) / math.sqrt(Sy)))
        if P_hp < 1e-15:
            return None
        # (2) the mitred wedge between the two offset edges also contains the rounded corner: its
        # probability (a bivariate normal orthant) is used when it is the smaller bound
        s1 = math.sqrt(max(n1x ** 2 * wxx + 2 * n1x * n1y * wxy + n1y ** 2 * wyy, 0.0))
        s2 = math.sqrt(max(n2x ** 2 * wxx + 2 * n2x * n2y * wxy + n2y ** 2 * wyy, 0.0))
        if s1 > 1e-12 and s2 > 1e-12:
            rho = (n1x * n2x * wxx + (n1x * n2y + n1y * n2x) * wxy + n1y * n2y * wyy) / (s1 * s2)
            a1 = radius - (n1x * (hx - vx_) + n1y * (hy - vy_))
            a2 = radius - (n2x * (hx - vx_) + n2y * (hy - vy_))
            P_w = bvn_cdf(a1 / s1, a2 / s2, rho)
            if P_w < 1e-15:
                return None
            if P_w < P_hp:
                ybar_now = ex * rx + ey * ry
                d = ybar_now - math.sqrt(Sy) * float(ndtri(P_w))  # 1 - Phi((d - ybar)/sd) = P_w
        return rx, ry, d

    def add_polygons(self, edges: EdgeSet, offset: FloatArray | None, reach: float) -> bool:
        """Queue the tests of the polygons of `edges` (translated by `offset`'s rows) within `reach` of
        p_hat; False: the mean is inside one (6.11)."""
        hx, hy = self.hx, self.hy
        tab, corners = _edge_tables(edges)
        cones = _cone_tables(edges)
        for row in edges.candidate_list(hx, hy, reach, offset):
            ox, oy = (0.0, 0.0) if offset is None else (float(offset[row, 0]), float(offset[row, 1]))
            qx, qy, dist, inside, edge, tpar = _nearest_one(tab[row], hx, hy, ox, oy)
            if inside:
                return False
            n_row = len(tab[row])
            k_v = vertex_at(n_row, edge, tpar)
            corner = None if k_v is None else corners[row][k_v]
            if corner is not None and offset is not None:
                corner = (corner[0] + ox, corner[1] + oy) + corner[2:]
            if not self.add(qx, qy, dist, corner, None if k_v is None else cones[row][k_v]):
                return False
        return True

    def add_bounds(self, world: World, reach: float) -> bool:
        """Queue the test of the operating area's boundary; False: p_hat (or the footprint) is outside."""
        hx, hy = self.hx, self.hy
        hp = world.bound_halfplanes
        if hp is None:
            bq, bdist, binside, _, _ = world.bound_edges.nearest(np.array([hx, hy]))
            return bool(binside[0]) and self.add(float(bq[0, 0]), float(bq[0, 1]), float(bdist[0]))
        if world.inside_bounds_by(hx, hy, reach):   # (else nothing below would act: dk > reach)
            return True
        sd = hp[0] @ np.array([hx, hy]) - hp[1]
        k = int(np.argmin(sd))
        dk = float(sd[k])
        if dk <= self.radius:
            return False
        if dk < reach:
            self.add(hx - dk * float(hp[0][k, 0]), hy - dk * float(hp[0][k, 1]), dk)
        return True


def condition_on_obstacles(world: World, t_abs: float, ref: FloatArray | tuple[float, float, float], ebar: FloatArray,
                           Sigma: FloatArray) -> tuple[FloatArray, FloatArray, float]:
    """Test every obstacle (and the bounds) at one sample (reference pose `ref` = [x, y, psi]); return
    updated (ebar, Sigma) and survival.

    Obstacles are conditioned on one after another, nearest first (analytic-risk.md 4.6, 6.13).
    """
    probe = _Probe(ref, ebar, Sigma, world.footprint_radius_m)
    # >= 8 sd in any direction: farther, no test counts
    reach = probe.radius + _skip_distance(probe.Sxx, probe.Sxy, probe.Syy)
    if not world.moving_edges.n_poly and world.clearance_field().lower_bound(probe.hx, probe.hy) > reach - probe.radius:
        return ebar, Sigma, 1.0  # broad phase: nothing within 8 sd of the mean (static clearance grid)
    if world.edges.n_poly and not probe.add_polygons(world.edges, None, reach):
        return ebar, Sigma, 0.0  # the mean is inside a C-space obstacle: P = 1 (6.11)
    if world.moving_edges.n_poly and not probe.add_polygons(world.moving_edges, world.moving_offset(t_abs), reach):
        return ebar, Sigma, 0.0
    if world.bound_edges.n_poly and not probe.add_bounds(world, reach):
        return ebar, Sigma, 0.0  # outside the operating area (or the footprint is)
    if not probe.tests:
        return ebar, Sigma, 1.0
    return _condition_in_order(probe.tests, ebar, Sigma)


def _condition_in_order(tests: list[tuple[float, float, float, float]], ebar: FloatArray, Sigma: FloatArray
                        ) -> tuple[FloatArray, FloatArray, float]:
    """Condition (ebar, Sigma) on surviving each half-plane test (margin, n_ref_x, n_ref_y, d), nearest
    first (eqs 8-10); return them and the product of the survivals."""
    surv = 1.0
    tests.sort()
    for _, rx, ry, d in tests:
        Sh = Sigma[:, 3] * rx + Sigma[:, 4] * ry           # Sigma h, h = [0, 0, 0, n_ref, 0]
        Sy_j = Sh.item(3) * rx + Sh.item(4) * ry      # (Python floats: the same products and sum)
        ybar = ebar.item(3) * rx + ebar.item(4) * ry
        P, y_new, S_new = truncate_gaussian(ybar, Sy_j, d)
        surv *= 1.0 - P
        if surv <= 0.0:
            return ebar, Sigma, 0.0
        if Sy_j > SIGMA_EPS:
            gain = Sh / Sy_j
            ebar = ebar + gain * (y_new - ybar)
            Sigma = Sigma + gain[:, None] * (gain * (S_new - Sy_j))[None, :]     # np.outer's arithmetic
            Sigma = 0.5 * (Sigma + Sigma.T)
    return ebar, Sigma, surv
