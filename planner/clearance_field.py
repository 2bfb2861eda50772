"""The static clearance of a World sampled on a grid, filled tile by tile as queries reach it, for the
broad phases of the risk evaluation and the reference checks (World.clearance_field). Pure.

Split off planner.world, which builds and keeps one per static map; FIELD_CAP_M and ClearanceField are
re-exported there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from planner.geometry import EdgeSet

if TYPE_CHECKING:
    from planner.world import World

FloatArray = NDArray[np.float64]


FIELD_CAP_M = 2.0   # the clearance grid holds min(clearance, this): farther is "far" for every broad phase
FIELD_TILE_SHIFT = 4                # the grid is filled in tiles of 2**FIELD_TILE_SHIFT (16) nodes square
_TILE = 1 << FIELD_TILE_SHIFT
_TILE_MASK = _TILE - 1


@dataclass(frozen=True, eq=False)
class _FieldSource:
    """What a ClearanceField's tiles are computed from: the node coordinates, the obstacles with per obstacle
    the node ranges [i0, i1) x [j0, j1) it can hold below the cap (boxes: (n, 4) rows i0, i1, j0, j1), the
    footprint radius and the bounds."""

    gx: FloatArray
    gy: FloatArray
    base: float                                               # a node's value before any obstacle
    edges: EdgeSet
    boxes: NDArray[np.int64]
    radius: float
    bound_edges: EdgeSet | None
    bound_halfplanes: tuple[FloatArray, FloatArray] | None


@dataclass(frozen=True, eq=False)
class ClearanceField:
    """Static clearance sampled on a grid (nodes x0 + i step, y0 + j step), for broad-phase rejection; each
    node holds min(clearance, FIELD_CAP_M), still a lower bound (and exact below the cap).

    Clearance is 1-Lipschitz, so at any point p the true clearance is at least
    field(nearest node) - |p - node| >= field(nearest node) - half_diag.  Points off the grid get
    -inf (no shortcut).

    The grid is lazy: `build` only lays it out, and a tile of 16 x 16 nodes is computed the first time a
    query needs one of its nodes (a plan reads a few percent of a harbour-sized grid).  A tile is always
    computed whole, by the same per-node arithmetic - per obstacle (in the map's order) the distance to
    its polygon at the nodes within reach of its bounding box, then the bounds - so a node's value does
    not depend on which queries came first.  `values` computes every tile and returns the whole grid.
    The field is shared by the Worlds of one static map (World.use_clearance_field); the tiles it has
    computed are kept for all of them.
    """

    x0: float
    y0: float
    step: float
    nx: int
    ny: int
    source: _FieldSource = field(repr=False)
    _grid: FloatArray = field(init=False, repr=False)                # (nx, ny), valid in the filled tiles
    _filled: NDArray[np.bool_] = field(init=False, repr=False)       # (tiles along x, tiles along y)
    _rows: list[list[list[float]] | None] = field(init=False, repr=False)   # per tile its nodes as lists
    _nty: int = field(init=False, repr=False)
    _boxes: list[list[int]] = field(init=False, repr=False)                # source.boxes as lists

    def __post_init__(self) -> None:
        ntx = (self.nx + _TILE - 1) >> FIELD_TILE_SHIFT
        nty = (self.ny + _TILE - 1) >> FIELD_TILE_SHIFT
        object.__setattr__(self, "_grid", np.empty((self.nx, self.ny)))
        object.__setattr__(self, "_filled", np.zeros((ntx, nty), dtype=bool))
        object.__setattr__(self, "_rows", [None] * (ntx * nty))
        object.__setattr__(self, "_nty", nty)
        object.__setattr__(self, "_boxes", self.source.boxes.tolist())

    @staticmethod
    def build(world: World, step: float = 0.05) -> ClearanceField:
        """Lay out the grid of a world's static map (obstacles' and bounds' extent); no node is computed yet."""
        pts = [o for o in world.obstacles]
        if world.bounds is not None:
            pts.append(world.bounds)
        if not pts:
            empty = _FieldSource(np.zeros(1), np.zeros(1), math.inf, world.edges, np.zeros((0, 4), dtype=np.int64),
                                 0.0, None, None)
            return ClearanceField(0.0, 0.0, step, 1, 1, empty)
        allv = np.vstack(pts)
        pad = 2.0
        lo = allv.min(axis=0) - (0.0 if world.bounds is not None else pad)
        hi = allv.max(axis=0) + (0.0 if world.bounds is not None else pad)
        nx = int(np.ceil((hi[0] - lo[0]) / step)) + 1
        ny = int(np.ceil((hi[1] - lo[1]) / step)) + 1
        gx = lo[0] + step * np.arange(nx)
        gy = lo[1] + step * np.arange(ny)
        r = world.footprint_radius_m
        reach = FIELD_CAP_M + r + step
        # per obstacle only the nodes within reach of its bounding box: a node farther from every obstacle
        # (and the bounds) than that has clearance >= FIELD_CAP_M, which is what it keeps
        boxes = np.zeros((len(world.obstacles), 4), dtype=np.int64)
        for k, poly in enumerate(world.obstacles):
            i0 = max(0, int(math.floor((float(poly[:, 0].min()) - reach - lo[0]) / step)))
            i1 = min(nx, int(math.ceil((float(poly[:, 0].max()) + reach - lo[0]) / step)) + 1)
            j0 = max(0, int(math.floor((float(poly[:, 1].min()) - reach - lo[1]) / step)))
            j1 = min(ny, int(math.ceil((float(poly[:, 1].max()) + reach - lo[1]) / step)) + 1)
            boxes[k] = (i0, i1, j0, j1) if i0 < i1 and j0 < j1 else (0, 0, 0, 0)
        has_bounds = world.bounds is not None
        src = _FieldSource(gx, gy, FIELD_CAP_M, world.edges, boxes, r, world.bound_edges if has_bounds else None,
                           world.bound_halfplanes if has_bounds else None)
        return ClearanceField(float(lo[0]), float(lo[1]), step, nx, ny, src)

    def _fill(self, ti: int, tj: int) -> list[list[float]]:
        """Compute tile (ti, tj): nodes [ti, ti + 1) x [tj, tj + 1) times the tile size, clipped to the grid."""
        s = self.source
        a0, b0 = ti << FIELD_TILE_SHIFT, tj << FIELD_TILE_SHIFT
        a1, b1 = min(self.nx, a0 + _TILE), min(self.ny, b0 + _TILE)
        gx, gy, r = s.gx, s.gy, s.radius
        vals = np.full((a1 - a0, b1 - b0), s.base)
        tx, ty = gx[a0:a1], gy[b0:b1]
        boxes = self._boxes
        near = [k for k, (i0, i1, j0, j1) in enumerate(boxes) if i0 < a1 and i1 > a0 and j0 < b1 and j1 > b0]
        if near:
            # every obstacle whose range meets the tile, at every node of the tile in one call (per node and
            # obstacle the numbers of that obstacle's own min_distance_points), applied in the map's order
            # on its range only
            d, inside = s.edges.polygon_distance_grid(tx, ty, np.array(near, dtype=np.int64))
            cs = np.where(inside, -d, d) - r
            for c, k in zip(cs, near, strict=True):
                i0, i1, j0, j1 = boxes[k]
                p0, p1, q0, q1 = max(i0, a0) - a0, min(i1, a1) - a0, max(j0, b0) - b0, min(j1, b1) - b0
                np.minimum(vals[p0:p1, q0:q1], c[p0:p1, q0:q1], out=vals[p0:p1, q0:q1])
        if s.bound_edges is not None:
            hp = s.bound_halfplanes
            if hp is not None:
                # convex bounds: inside, the distance to the boundary is the nearest edge line's (exact);
                # outside (<= 0) the exact distance is computed for those nodes only.  (The half-planes on
                # the first axis: numpy is slow on a short last one.)
                (nrm, off) = hp
                dist_in = np.min(tx[None, :, None] * nrm[:, 0, None, None] + ty[None, None, :] * nrm[:, 1, None, None]
                                 - off[:, None, None], axis=0)
                c = dist_in - r - 1e-12          # (a rounding below the exact distance: still a lower bound)
                out = dist_in <= 0.0
                if out.any():
                    io, jo = np.nonzero(out)
                    d, inside = s.bound_edges.min_distance_points(np.stack([tx[io], ty[jo]], axis=1))
                    c[io, jo] = np.where(inside, d, -d) - r
            else:
                X, Y = np.meshgrid(tx, ty, indexing="ij")
                nodes = np.stack([X.ravel(), Y.ravel()], axis=1)
                d, inside = s.bound_edges.min_distance_points(nodes)
                c = (np.where(inside, d, -d) - r).reshape(a1 - a0, b1 - b0)
            np.minimum(vals, c, out=vals)
        self._grid[a0:a1, b0:b1] = vals
        rows: list[list[float]] = vals.tolist()
        self._rows[ti * self._nty + tj] = rows
        self._filled[ti, tj] = True
        return rows

    def _fill_tiles(self, i: NDArray[np.int64], j: NDArray[np.int64]) -> None:
        """Compute the tiles holding nodes (i, j) (on the grid) that are not computed yet."""
        ti, tj = i >> FIELD_TILE_SHIFT, j >> FIELD_TILE_SHIFT
        filled = self._filled[ti, tj]
        if not filled.all():
            missing = ~filled
            for k in np.unique(ti[missing] * self._nty + tj[missing]).tolist():
                self._fill(k // self._nty, k % self._nty)

    @property
    def values(self) -> FloatArray:
        """The whole grid (nx, ny), every tile computed (read-only: the field is shared)."""
        if not self._filled.all():
            for ti, tj in zip(*np.nonzero(~self._filled), strict=True):
                self._fill(int(ti), int(tj))
        v = self._grid.view()
        v.flags.writeable = False
        return v

    def lower_bound(self, x: float, y: float) -> float:
        """A lower bound on the static clearance at (x, y) (-inf off the grid)."""
        i = round((x - self.x0) / self.step)
        j = round((y - self.y0) / self.step)
        if i < 0 or j < 0 or i >= self.nx or j >= self.ny:
            return -math.inf
        rows = self._rows[(i >> FIELD_TILE_SHIFT) * self._nty + (j >> FIELD_TILE_SHIFT)]
        if rows is None:
            rows = self._fill(i >> FIELD_TILE_SHIFT, j >> FIELD_TILE_SHIFT)
        # 1-Lipschitz: the node's clearance less the exact distance to the node (<= half a cell diagonal)
        return (rows[i & _TILE_MASK][j & _TILE_MASK]
                - math.hypot(x - (self.x0 + i * self.step), y - (self.y0 + j * self.step)) - 1e-12)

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
        every = bool(ok.all())
        if not every:
            i, j = i[ok], j[ok]
        self._fill_tiles(i, j)
        v = self._grid[i, j]
        half_diag = 0.7072 * self.step
        v_lo, v_hi = v - half_diag, np.where(v < FIELD_CAP_M, v + half_diag, math.inf)
        if every:
            return v_lo, v_hi
        lo = np.full(len(pts), -math.inf)
        hi = np.full(len(pts), math.inf)
        lo[ok], hi[ok] = v_lo, v_hi
        return lo, hi

    def value_bounds_lists(self, xs: list[float], ys: list[float]) -> tuple[list[float], list[float]]:
        """value_bounds at the points (xs[k], ys[k]) as lists, in scalar arithmetic with the same operations
        (the nearest node by round-half-even, as np.rint; its value -/+ the same half diagonal; the same
        tiles filled; off the grid, NaN included, -inf, inf): the same numbers.  Faster than numpy's
        per-call overhead for up to some 60 points (propagate_maneuver's search grids; not the reference
        check's samples, whose callers need arrays again)."""
        x0, y0, step, nx, ny, nty, tiles = self.x0, self.y0, self.step, self.nx, self.ny, self._nty, self._rows
        half_diag = 0.7072 * self.step
        lo: list[float] = []
        hi: list[float] = []
        for x, y in zip(xs, ys, strict=True):
            fi, fj = (x - x0) / step, (y - y0) / step
            if not (-1.0 < fi < nx and -1.0 < fj < ny):     # (False for NaN) round() below stays finite
                lo.append(-math.inf)
                hi.append(math.inf)
                continue
            i, j = round(fi), round(fj)
            if i < 0 or j < 0 or i >= nx or j >= ny:
                lo.append(-math.inf)
                hi.append(math.inf)
                continue
            rows = tiles[(i >> FIELD_TILE_SHIFT) * nty + (j >> FIELD_TILE_SHIFT)]
            if rows is None:
                rows = self._fill(i >> FIELD_TILE_SHIFT, j >> FIELD_TILE_SHIFT)
            v = rows[i & _TILE_MASK][j & _TILE_MASK]
            lo.append(v - half_diag)
            hi.append(v + half_diag if v < FIELD_CAP_M else math.inf)
        return lo, hi
