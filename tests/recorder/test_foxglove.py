"""Foxglove map helpers: messages conform to the shipped schemas; frames and ellipses are geometrically right."""

from __future__ import annotations

import json
import math

import pytest

from autopilot import foxglove as fx

TYPES = {"number": (int, float), "integer": (int,), "string": (str,), "boolean": (bool,), "array": (list,)}


def _conforms(value, schema, where="$"):
    """A small JSON-schema subset check: types, known properties only, arrays, const enums."""
    if "oneOf" in schema:
        assert value in [o["const"] for o in schema["oneOf"]], f"{where}: {value!r} not in enum"
        return
    t = schema.get("type")
    if t == "object":
        assert isinstance(value, dict), where
        props = schema["properties"]
        extra = set(value) - set(props)
        assert not extra, f"{where}: keys not in the schema: {extra}"
        for k, v in value.items():
            _conforms(v, props[k], f"{where}.{k}")
    elif t == "array":
        assert isinstance(value, list), where
        for i, v in enumerate(value):
            _conforms(v, schema["items"], f"{where}[{i}]")
    elif t is not None:
        assert isinstance(value, TYPES[t]) and not (t != "boolean" and isinstance(value, bool)), where


@pytest.mark.parametrize("name", fx.WELL_KNOWN)
def test_shipped_schema_is_valid_json_named_as_the_well_known_type(name):
    s = json.loads(fx.schema_bytes(name))
    assert s["title"] == name and s["type"] == "object"


def test_helper_messages_conform_to_their_schemas():
    t = 12_345_678_901
    pose_schema = json.loads(fx.schema_bytes(fx.POSE_IN_FRAME))
    tf_schema = json.loads(fx.schema_bytes(fx.FRAME_TRANSFORM))
    scene_schema = json.loads(fx.schema_bytes(fx.SCENE_UPDATE))
    _conforms(fx.vessel_pose(t, 1.0, 2.0, 0.3), pose_schema)
    _conforms(fx.vessel_transform(t, 1.0, 2.0, 0.3), tf_schema)
    _conforms(fx.ned_in_map(t), tf_schema)
    scene = fx.scene_update(
        [
            fx.obstacles_entity(t, [[(1.5, -0.9), (2.6, -0.9), (2.6, -0.25)]]),
            fx.plan_entity(t, [(0.0, 0.0, 0.0, 0.0), (1.0, 0.1, 0.5, 0.0)]),
            fx.envelope_entity(t, [(1.0, 0.0, 0.04, 0.01, 0.09)], n_sigma=2.0),
        ]
    )
    _conforms(scene, scene_schema)
    assert fx.timestamp(t) == {"sec": 12, "nsec": 345_678_901}
    lines = scene["entities"][0]["lines"]
    assert lines[0]["type"] == fx.LINE_LIST and len(lines[0]["points"]) == 6  # 3 edges, 2 points each


def test_obstacle_edges_close_every_polygon():
    square = [(0, 0), (1, 0), (1, 1), (0, 1)]
    tri = [(5, 5), (6, 5), (5, 6)]
    pts = fx.obstacle_edges([square, tri])
    assert len(pts) == 2 * (4 + 3)
    assert pts[6:8] == [(0.0, 1.0), (0.0, 0.0)]  # the closing edge of the square
    assert pts[-2:] == [(5.0, 6.0), (5.0, 5.0)]


def _rotate(q, v):
    w, x, y, z = q["w"], q["x"], q["y"], q["z"]
    r = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ]
    return [sum(r[i][j] * v[j] for j in range(3)) for i in range(3)]


def test_heading_east_points_the_bow_along_ned_y():
    bow = _rotate(fx.heading_quaternion(math.pi / 2), [1.0, 0.0, 0.0])
    assert bow == pytest.approx([0.0, 1.0, 0.0], abs=1e-12)


def test_ned_in_map_swaps_north_east_and_flips_down():
    q = fx.ned_in_map(0)["rotation"]
    assert _rotate(q, [1.0, 0.0, 0.0]) == pytest.approx([0.0, 1.0, 0.0], abs=1e-12)  # north -> map y
    assert _rotate(q, [0.0, 1.0, 0.0]) == pytest.approx([1.0, 0.0, 0.0], abs=1e-12)  # east -> map x
    assert _rotate(q, [0.0, 0.0, 1.0]) == pytest.approx([0.0, 0.0, -1.0], abs=1e-12)  # down -> -up


def test_ellipse_points_lie_on_the_n_sigma_mahalanobis_contour():
    sxx, sxy, syy = 0.04, 0.015, 0.09
    det = sxx * syy - sxy * sxy
    for px, py in fx.ellipse_points(3.0, -1.0, sxx, sxy, syy, n_sigma=2.0, n=36):
        dx, dy = px - 3.0, py + 1.0
        d2 = (syy * dx * dx - 2 * sxy * dx * dy + sxx * dy * dy) / det
        assert d2 == pytest.approx(4.0, rel=1e-9)


def test_negative_time_is_rejected():
    with pytest.raises(ValueError):
        fx.timestamp(-1)
