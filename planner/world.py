"""The planning problem's world: start, goal, static and moving polygon obstacles, operating bounds. Pure."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from planner.clearance_field import FIELD_CAP_M, FIELD_TILE_SHIFT, ClearanceField
from planner.geometry import EdgeSet, convex_halfplanes, polygon_area, wrap_pi

FloatArray = NDArray[np.float64]

__all__ = ["Pose", "Goal", "MovingObstacle", "World", "ClearanceField", "FIELD_CAP_M", "FIELD_TILE_SHIFT"]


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
    """The goal region: a circle (m), and optionally the heading to arrive on (rad, clockwise from north)
    within `heading_tol_rad`; NaN heading: any.

    A NaN heading is stored as the one object `math.nan`, so that two goals without a heading compare
    (and hash) equal whatever NaN they were given."""

    x_m: float
    y_m: float
    radius_m: float
    heading_rad: float = math.nan
    heading_tol_rad: float = math.radians(10.0)

    def __post_init__(self) -> None:
        if math.isnan(self.heading_rad) and self.heading_rad is not math.nan:
            object.__setattr__(self, "heading_rad", math.nan)

    @property
    def has_heading(self) -> bool:
        return not math.isnan(self.heading_rad)

    def encloses(self, p: Pose) -> bool:
        """p's position in the circle (1e-9 m of slack for rounding)."""
        return math.hypot(p.x_m - self.x_m, p.y_m - self.y_m) <= self.radius_m + 1e-9

    def on_heading(self, psi_rad: float) -> bool:
        """Within the heading tolerance (a goal without a heading: always)."""
        return not self.has_heading or abs(wrap_pi(psi_rad - self.heading_rad)) <= self.heading_tol_rad

    def reached_by(self, p: Pose) -> bool:
        """The planner's goal test: in the circle, and on the heading within its tolerance when there is one."""
        return self.encloses(p) and self.on_heading(p.psi_rad)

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

    def inside_bounds_by(self, x: float, y: float, reach: float) -> bool:
        """A broad phase for the convex bounds' half-plane test (bound_halfplanes: N p - c, unit normals N):
        True if every distance N p - c, in scalar arithmetic, exceeds `reach` by more than any rounding
        of the numpy form hp[0] @ p - hp[1] could differ from it (a 1e-9 relative margin), so that every
        numpy distance is > reach too.  False (also without convex bounds): the exact test must run."""
        hp = self.bound_halfplanes
        if hp is None:
            return False
        rows: tuple[list[tuple[float, float, float]], float] | None = self.__dict__.get("_halfplane_rows")
        if rows is None:
            rows = ([(a, b, c) for (a, b), c in zip(hp[0].tolist(), hp[1].tolist(), strict=True)],
                    float(np.max(np.abs(hp[1]))) if len(hp[1]) else 0.0)
            object.__setattr__(self, "_halfplane_rows", rows)
        lines, c_max = rows
        need = reach + 1e-9 * (1.0 + abs(x) + abs(y) + c_max)
        return all(a * x + b * y - c > need for a, b, c in lines)

    def clearance_field(self) -> ClearanceField:
        """Grid of the static clearance (obstacles and bounds), laid out on first use and computed tile by tile
        as queries reach it; see ClearanceField."""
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

    def parked(self) -> tuple[MovingObstacle, ...]:
        """The moving obstacles whose velocity is zero: they stay where they are for good (a boat at anchor)."""
        return tuple(m for m in self.moving if m.velocity_mps[0] == 0.0 and m.velocity_mps[1] == 0.0)

    def fixed(self) -> World:
        """The static map plus the parked moving obstacles as static ones: what is there whenever the vessel
        arrives (the goal check; a moving obstacle on the goal now may be gone on arrival, a parked one not)."""
        parked = self.parked()
        if not parked:
            return self.static()
        return World(self.name, self.start, self.goal, self.obstacles + tuple(m.vertices_m for m in parked),
                     self.bounds, (), self.footprint_radius_m)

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
