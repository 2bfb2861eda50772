"""Helpers of the core tests (worlds, finite differences, random covariances); a uniquely named module,
importable from tests/core."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from planner.world import Goal, Pose, World


def open_world(radius: float = 0.15) -> World:
    """No obstacles, no bounds."""
    return World("open", Pose(0.0, 0.0, 0.0), Goal(100.0, 0.0, 1.0), (), None, (), radius)


def wall_world(y_wall: float, radius: float = 0.0, thickness: float = 5.0, half_length: float = 20.0) -> World:
    """A wall y >= y_wall: a rectangle that acts as a half-plane within +-20 m of the origin (hundreds of sd).

    Kept small on purpose: World.clearance_field grids the obstacles' bounding box at 5 cm, so a
    2 km x 50 m wall would cost a 4e7-node grid (320 MB laid out; its tiles are computed as queries reach them)."""
    poly = np.array([[-half_length, y_wall], [half_length, y_wall],
                     [half_length, y_wall + thickness], [-half_length, y_wall + thickness]])
    return World("wall", Pose(0.0, 0.0, 0.0), Goal(100.0, 0.0, 1.0), (poly,), None, (), radius)


def central_diff(f: Callable[[np.ndarray], np.ndarray], x: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """Jacobian of f at x by central differences, columns per component of x."""
    x = np.asarray(x, dtype=float)
    cols = []
    for k in range(len(x)):
        dx = np.zeros_like(x)
        dx[k] = h
        cols.append((np.asarray(f(x + dx)) - np.asarray(f(x - dx))) / (2 * h))
    return np.stack(cols, axis=-1)


def psd_floor(S: np.ndarray) -> float:
    """The tolerance for 'positive semidefinite': -1e-12 times the scale of S."""
    return -1e-12 * max(1.0, float(np.abs(S).max()))


def random_cov(rng: np.random.Generator, sd: np.ndarray) -> np.ndarray:
    """A random 6x6 covariance with standard deviations sd (a random correlation matrix, kept away from singular)."""
    L = rng.normal(size=(6, 6))
    C = L @ L.T + 0.5 * np.eye(6)
    D = np.sqrt(np.diag(C))
    corr = C / np.outer(D, D)
    return corr * np.outer(sd, sd)
