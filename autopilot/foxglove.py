"""Foxglove well-known messages (jsonschema) for the map view: pose, frames, obstacles, plan, envelopes.

The schema texts live in ``autopilot/data/foxglove/<Name>.json`` and are registered under their
well-known names (``foxglove.PoseInFrame`` ...), which is what makes Foxglove's 3D panel draw
them.  The helpers return plain dicts ready for ``Recorder.write``; they are pure.

Frames: riskpilot's local frame is NED-like (x north, y east, heading clockwise from north,
z down), published as frame ``ned``.  Foxglove's scene is z-up, so ``ned_in_map`` gives the fixed
``map`` (ENU: x east, y north, z up) -> ``ned`` transform; publish it once and set the 3D panel's
display frame to ``map`` to see the chart the right way up.  In NED a clockwise heading is a
positive rotation about +z (down), so the vessel orientation is q = (w=cos(ψ/2), z=sin(ψ/2)).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from importlib import resources
from typing import Any

POSE_IN_FRAME = "foxglove.PoseInFrame"
SCENE_UPDATE = "foxglove.SceneUpdate"
FRAME_TRANSFORM = "foxglove.FrameTransform"
WELL_KNOWN = (POSE_IN_FRAME, SCENE_UPDATE, FRAME_TRANSFORM)

NED_FRAME = "ned"
MAP_FRAME = "map"
VESSEL_FRAME = "base_link"

LINE_STRIP, LINE_LOOP, LINE_LIST = 0, 1, 2

Color = tuple[float, float, float, float]
OBSTACLE_COLOR: Color = (0.85, 0.2, 0.2, 1.0)
PLAN_COLOR: Color = (0.1, 0.5, 0.95, 1.0)
ENVELOPE_COLOR: Color = (0.95, 0.65, 0.1, 0.8)


def schema_bytes(name: str) -> bytes:
    """The jsonschema text of a Foxglove well-known schema shipped in autopilot/data/foxglove."""
    if name not in WELL_KNOWN:
        raise KeyError(f"no Foxglove schema {name!r} shipped (have: {', '.join(WELL_KNOWN)})")
    short = name.split(".", 1)[1]
    return resources.files("autopilot").joinpath("data", "foxglove", f"{short}.json").read_bytes()


def timestamp(t_ns: int) -> dict[str, int]:
    """Foxglove time {sec, nsec} of a non-negative integer-ns time."""
    if t_ns < 0:
        raise ValueError(f"Foxglove timestamps cannot be negative: {t_ns} ns")
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


def heading_quaternion(heading_rad: float) -> dict[str, float]:
    """Orientation in the NED frame of a heading ψ clockwise from north: rotation ψ about +z (down)."""
    half = 0.5 * heading_rad
    return {"x": 0.0, "y": 0.0, "z": math.sin(half), "w": math.cos(half)}


def _pose(x_m: float, y_m: float, heading_rad: float = 0.0) -> dict[str, Any]:
    return {"position": {"x": x_m, "y": y_m, "z": 0.0}, "orientation": heading_quaternion(heading_rad)}


def _color(c: Color) -> dict[str, float]:
    return {"r": c[0], "g": c[1], "b": c[2], "a": c[3]}


def vessel_pose(t_ns: int, x_m: float, y_m: float, heading_rad: float, frame_id: str = NED_FRAME) -> dict[str, Any]:
    """foxglove.PoseInFrame of the vessel at (x_m north, y_m east) with heading ψ."""
    return {"timestamp": timestamp(t_ns), "frame_id": frame_id, "pose": _pose(x_m, y_m, heading_rad)}


def vessel_transform(t_ns: int, x_m: float, y_m: float, heading_rad: float) -> dict[str, Any]:
    """foxglove.FrameTransform ned -> base_link (the vessel body frame)."""
    return {
        "timestamp": timestamp(t_ns),
        "parent_frame_id": NED_FRAME,
        "child_frame_id": VESSEL_FRAME,
        "translation": {"x": x_m, "y": y_m, "z": 0.0},
        "rotation": heading_quaternion(heading_rad),
    }


def ned_in_map(t_ns: int) -> dict[str, Any]:
    """foxglove.FrameTransform map (ENU, z up) -> ned: p_map = (y, x, -z)_ned, 180° about (1,1,0)/√2."""
    h = math.sqrt(0.5)
    return {
        "timestamp": timestamp(t_ns),
        "parent_frame_id": MAP_FRAME,
        "child_frame_id": NED_FRAME,
        "translation": {"x": 0.0, "y": 0.0, "z": 0.0},
        "rotation": {"x": h, "y": h, "z": 0.0, "w": 0.0},
    }


def line(
    points_m: Iterable[Sequence[float]],
    kind: int = LINE_STRIP,
    color: Color = PLAN_COLOR,
    thickness_m: float = 0.03,
) -> dict[str, Any]:
    """A foxglove.LinePrimitive through (x_m, y_m) points, in world units (not screen pixels)."""
    return {
        "type": kind,
        "pose": _pose(0.0, 0.0),
        "thickness": thickness_m,
        "scale_invariant": False,
        "points": [{"x": float(p[0]), "y": float(p[1]), "z": 0.0} for p in points_m],
        "color": _color(color),
        "colors": [],
        "indices": [],
    }


def entity(t_ns: int, entity_id: str, lines: list[dict[str, Any]], frame_id: str = NED_FRAME) -> dict[str, Any]:
    """A foxglove.SceneEntity made of line primitives; it replaces any earlier entity with the same id."""
    return {
        "timestamp": timestamp(t_ns),
        "frame_id": frame_id,
        "id": entity_id,
        "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": False,
        "metadata": [],
        "arrows": [],
        "cubes": [],
        "spheres": [],
        "cylinders": [],
        "lines": lines,
        "triangles": [],
        "texts": [],
    }


def obstacle_edges(polygons_m: Iterable[Sequence[Sequence[float]]]) -> list[tuple[float, float]]:
    """The closed polygons' edges as LINE_LIST point pairs: (v0, v1), (v1, v2), ..., (vn, v0) per polygon."""
    pts: list[tuple[float, float]] = []
    for poly in polygons_m:
        vs = [(float(v[0]), float(v[1])) for v in poly]
        for a, b in zip(vs, vs[1:] + vs[:1]):
            pts += [a, b]
    return pts


def obstacles_entity(t_ns: int, polygons_m: Iterable[Sequence[Sequence[float]]]) -> dict[str, Any]:
    """Obstacles (polygons of (x_m, y_m) vertices) as one LINE_LIST of their edges, entity id 'obstacles'."""
    return entity(t_ns, "obstacles", [line(obstacle_edges(polygons_m), LINE_LIST, OBSTACLE_COLOR, 0.04)])


def plan_entity(t_ns: int, reference_m: Iterable[Sequence[float]], entity_id: str = "plan") -> dict[str, Any]:
    """The planned reference path ((x_m, y_m, ...) rows) as one polyline."""
    return entity(t_ns, entity_id, [line(reference_m, LINE_STRIP, PLAN_COLOR, 0.03)])


def ellipse_points(
    x_m: float,
    y_m: float,
    cov_xx_m2: float,
    cov_xy_m2: float,
    cov_yy_m2: float,
    n_sigma: float = 1.0,
    n: int = 24,
) -> list[tuple[float, float]]:
    """n points of the n_sigma ellipse of a 2×2 covariance Σ = L·Lᵀ: c + n_sigma·L·(cos θ, sin θ)."""
    a = max(cov_xx_m2, 0.0)
    l11 = math.sqrt(a)
    l21 = cov_xy_m2 / l11 if l11 > 0 else 0.0
    l22 = math.sqrt(max(cov_yy_m2 - l21 * l21, 0.0))
    pts = []
    for k in range(n):
        th = 2.0 * math.pi * k / n
        u, v = math.cos(th), math.sin(th)
        pts.append((x_m + n_sigma * l11 * u, y_m + n_sigma * (l21 * u + l22 * v)))
    return pts


def envelope_entity(
    t_ns: int, samples: Iterable[Sequence[float]], n_sigma: float = 1.0, entity_id: str = "envelope"
) -> dict[str, Any]:
    """Error envelopes: one n_sigma ellipse per (x_m, y_m, cov_xx_m2, cov_xy_m2, cov_yy_m2) sample."""
    loops = [
        line(ellipse_points(s[0], s[1], s[2], s[3], s[4], n_sigma=n_sigma), LINE_LOOP, ENVELOPE_COLOR, 0.015)
        for s in samples
    ]
    return entity(t_ns, entity_id, loops)


def scene_update(entities: list[dict[str, Any]], deletions: list[dict[str, Any]] | None = None) -> dict[str, Any]:
    """A foxglove.SceneUpdate adding or replacing `entities`."""
    return {"deletions": deletions or [], "entities": entities}
