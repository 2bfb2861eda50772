"""The planning problem's world: start, goal, static and moving polygon obstacles, operating bounds. Pure."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from planner.geometry import EdgeSet, convex_halfplanes, polygon_area

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Pose:
    """Planar pose: x north (m), y east (m), heading clockwise from north (rad)."""

    x_m: float
    y_m: float
    psi_rad: float

    def xy(self) -> FloatArray:
        return np.array([self.x_m, self.y_m])


@dataclass(frozen=True)
class Goal:
    x_m: float
    y_m: float
    radius_m: float

    def xy(self) -> FloatArray:
        return np.array([self.x_m, self.y_m])


@dataclass(frozen=True)
class MovingObstacle:
    """A polygon (vertices at t = 0 of the plan) moving at a constant velocity (m/s, north/east)."""

    vertices_m: FloatArray
    velocity_mps: tuple[float, float]


@dataclass(frozen=True)
class World:
    """Obstacles are polygons in the work space; the C-space inflates them by `footprint_radius_m`."""

    name: str
    start: Pose
    goal: Goal
    obstacles: tuple[FloatArray, ...]
    bounds: FloatArray | None = None
    moving: tuple[MovingObstacle, ...] = ()
    footprint_radius_m: float = 0.0
    edges: EdgeSet = field(init=False, repr=False, compare=False)
    moving_edges: EdgeSet = field(init=False, repr=False, compare=False)
    moving_vel: FloatArray = field(init=False, repr=False, compare=False)
    bound_edges: EdgeSet = field(init=False, repr=False, compare=False)
    bound_halfplanes: tuple[FloatArray, FloatArray] | None = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        obs = tuple(_ccw(np.asarray(v, dtype=float)) for v in self.obstacles)
        object.__setattr__(self, "obstacles", obs)
        object.__setattr__(self, "edges", EdgeSet.from_polygons(list(obs)))
        mov = [_ccw(np.asarray(m.vertices_m, dtype=float)) for m in self.moving]
        object.__setattr__(self, "moving_edges", EdgeSet.from_polygons(mov))
        object.__setattr__(self, "moving_vel", np.array([m.velocity_mps for m in self.moving], dtype=float).reshape(-1, 2))
        b = [] if self.bounds is None else [_ccw(np.asarray(self.bounds, dtype=float))]
        object.__setattr__(self, "bound_edges", EdgeSet.from_polygons(b))
        object.__setattr__(self, "bound_halfplanes", convex_halfplanes(b[0]) if b else None)

    def clearance_field(self) -> ClearanceField:
        """Grid of the static clearance (obstacles and bounds), built on first use; see ClearanceField."""
        f = self.__dict__.get("_field")
        if f is None:
            f = ClearanceField.build(self)
            object.__setattr__(self, "_field", f)
        return f

    def built_clearance_field(self) -> ClearanceField | None:
        """The grid if it has been built (or adopted), else None."""
        f = self.__dict__.get("_field")
        return f if isinstance(f, ClearanceField) else None

    def use_clearance_field(self, f: ClearanceField) -> None:
        """Adopt a grid built for the same static map (obstacles, bounds, footprint radius), e.g. by an
        earlier World of the map with another start, instead of building it again."""
        if "_field" not in self.__dict__:
            object.__setattr__(self, "_field", f)

    def _share_field(self, other: World) -> World:
        f = self.built_clearance_field()
        if f is not None:
            other.use_clearance_field(f)
        return other

    def moving_offset(self, t_s: float) -> FloatArray:
        return self.moving_vel * t_s

    def static(self) -> World:
        """The same world without its moving obstacles (for checks that must not depend on time)."""
        if not self.moving:
            return self
        return self._share_field(World(self.name, self.start, self.goal, self.obstacles, self.bounds, (),
                                       self.footprint_radius_m))

    def with_start(self, start: Pose) -> World:
        return self._share_field(World(self.name, start, self.goal, self.obstacles, self.bounds, self.moving,
                                       self.footprint_radius_m))

    def clearance(self, pts: FloatArray, t_s: float | FloatArray = 0.0) -> FloatArray:
        """Signed clearance of the footprint centred at each point (m, 2): > 0 free, <= 0 collision.

        Static obstacles, moving obstacles at time t_s, and the bounds (leaving them is a collision).
        """
        r = self.footprint_radius_m
        out = np.full(len(pts), np.inf)
        if self.edges.n_poly:
            d, inside = self.edges.min_distance_points(pts)
            out = np.minimum(out, np.where(inside, -d, d) - r)
        if self.moving_edges.n_poly and np.ndim(t_s) == 0:
            d, inside = self.moving_edges.min_distance_points(pts, self.moving_offset(float(t_s)))
            out = np.minimum(out, np.where(inside, -d, d) - r)
        elif self.moving_edges.n_poly:
            ts = np.broadcast_to(np.asarray(t_s, dtype=float), (len(pts),))
            for k in range(len(pts)):
                d, inside = self.moving_edges.min_distance_points(pts[k:k + 1], self.moving_offset(float(ts[k])))
                out[k] = min(out[k], float(np.where(inside, -d, d)[0]) - r)
        if self.bound_edges.n_poly:
            d, inside = self.bound_edges.min_distance_points(pts)
            out = np.minimum(out, np.where(inside, d, -d) - r)
        return out


def _ccw(v: FloatArray) -> FloatArray:
    return v if polygon_area(v) >= 0 else v[::-1].copy()


FIELD_CAP_M = 2.0   # the clearance grid holds min(clearance, this): farther is "far" for every broad phase


@dataclass(frozen=True)
class ClearanceField:
    """Static clearance sampled on a grid, for broad-phase rejection; each node holds
    min(clearance, FIELD_CAP_M), still a lower bound (and exact below the cap).

    Clearance is 1-Lipschitz, so at any point p the true clearance is at least
    field(nearest node) - |p - node| >= field(nearest node) - half_diag.  Points off the grid get
    -inf (no shortcut).
    """

    x0: float
    y0: float
    step: float
    values: FloatArray

    @staticmethod
    def build(world: World, step: float = 0.05) -> ClearanceField:
        pts = [o for o in world.obstacles]
        if world.bounds is not None:
            pts.append(world.bounds)
        if not pts:
            return ClearanceField(0.0, 0.0, step, np.full((1, 1), np.inf))
        allv = np.vstack(pts)
        pad = 2.0
        lo = allv.min(axis=0) - (0.0 if world.bounds is not None else pad)
        hi = allv.max(axis=0) + (0.0 if world.bounds is not None else pad)
        nx = int(np.ceil((hi[0] - lo[0]) / step)) + 1
        ny = int(np.ceil((hi[1] - lo[1]) / step)) + 1
        gx = lo[0] + step * np.arange(nx)
        gy = lo[1] + step * np.arange(ny)
        r = world.footprint_radius_m
        vals = np.full((nx, ny), FIELD_CAP_M)
        reach = FIELD_CAP_M + r + step
        # per obstacle only the nodes within reach of its bounding box: a node farther from every obstacle
        # (and the bounds) than that has clearance >= FIELD_CAP_M, which is what it keeps
        for poly in world.obstacles:
            i0 = max(0, int(math.floor((float(poly[:, 0].min()) - reach - lo[0]) / step)))
            i1 = min(nx, int(math.ceil((float(poly[:, 0].max()) + reach - lo[0]) / step)) + 1)
            j0 = max(0, int(math.floor((float(poly[:, 1].min()) - reach - lo[1]) / step)))
            j1 = min(ny, int(math.ceil((float(poly[:, 1].max()) + reach - lo[1]) / step)) + 1)
            if i0 >= i1 or j0 >= j1:
                continue
            X, Y = np.meshgrid(gx[i0:i1], gy[j0:j1], indexing="ij")
            nodes = np.stack([X.ravel(), Y.ravel()], axis=1)
            d, inside = EdgeSet.from_polygons([poly]).min_distance_points(nodes)
            c = (np.where(inside, -d, d) - r).reshape(i1 - i0, j1 - j0)
            np.minimum(vals[i0:i1, j0:j1], c, out=vals[i0:i1, j0:j1])
        if world.bounds is not None:
            hp = world.bound_halfplanes
            if hp is not None:
                # convex bounds: inside, the distance to the boundary is the nearest edge line's (exact);
                # outside (<= 0) the exact distance is computed for those nodes only
                (nrm, off) = hp
                dist_in = np.min(gx[:, None, None] * nrm[None, None, :, 0] + gy[None, :, None] * nrm[None, None, :, 1]
                                 - off[None, None, :], axis=2)
                c = dist_in - r - 1e-12          # (a rounding below the exact distance: still a lower bound)
                out = dist_in <= 0.0
                if out.any():
                    io, jo = np.nonzero(out)
                    d, inside = world.bound_edges.min_distance_points(np.stack([gx[io], gy[jo]], axis=1))
                    c[io, jo] = np.where(inside, d, -d) - r
            else:
                X, Y = np.meshgrid(gx, gy, indexing="ij")
                nodes = np.stack([X.ravel(), Y.ravel()], axis=1)
                d, inside = world.bound_edges.min_distance_points(nodes)
                c = (np.where(inside, d, -d) - r).reshape(nx, ny)
            np.minimum(vals, c, out=vals)
        return ClearanceField(float(lo[0]), float(lo[1]), step, vals)

    def lower_bound(self, x: float, y: float) -> float:
        """A lower bound on the static clearance at (x, y) (-inf off the grid)."""
        i = round((x - self.x0) / self.step)
        j = round((y - self.y0) / self.step)
        if i < 0 or j < 0 or i >= self.nx or j >= self.ny:
            return -math.inf
        # 1-Lipschitz: the node's clearance less the exact distance to the node (<= half a cell diagonal)
        return self.rows[i][j] - math.hypot(x - (self.x0 + i * self.step), y - (self.y0 + j * self.step)) - 1e-12

    def lower_bounds(self, pts: FloatArray) -> FloatArray:
        """Lower bounds on the static clearance at points (m, 2): the nearest node's value less half a
        cell diagonal (lower_bound's bound, with the worst-case distance to the node); -inf off the grid."""
        return self.value_bounds(pts)[0]

    def value_bounds(self, pts: FloatArray) -> tuple[FloatArray, FloatArray]:
        """(lower, upper) bounds on the static clearance at points (m, 2): the nearest node's value -/+ half a
        cell diagonal (1-Lipschitz).  Off the grid -inf, inf; at a node held at FIELD_CAP_M there is no upper
        bound (inf)."""
        i = np.rint((pts[:, 0] - self.x0) / self.step).astype(np.int64)
        j = np.rint((pts[:, 1] - self.y0) / self.step).astype(np.int64)
        ok = (i >= 0) & (j >= 0) & (i < self.nx) & (j < self.ny)
        half_diag = 0.7072 * self.step
        if ok.all():
            v = self.values[i, j]
            return v - half_diag, np.where(v < FIELD_CAP_M, v + half_diag, math.inf)
        lo = np.full(len(pts), -math.inf)
        hi = np.full(len(pts), math.inf)
        v = self.values[i[ok], j[ok]]
        lo[ok] = v - half_diag
        hi[ok] = np.where(v < FIELD_CAP_M, v + half_diag, math.inf)
        return lo, hi

    @property
    def nx(self) -> int:
        return int(self.values.shape[0])

    @property
    def ny(self) -> int:
        return int(self.values.shape[1])

    @property
    def rows(self) -> list[list[float]]:
        """The grid as nested Python lists (scalar lookups without numpy overhead), built once."""
        cached = self.__dict__.get("_rows")
        if cached is None:
            cached = self.values.tolist()
            object.__setattr__(self, "_rows", cached)
        return cached  # type: ignore[no-any-return]
