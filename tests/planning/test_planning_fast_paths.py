"""The search's fast paths against the straightforward computations they replace, bit for bit:
the leg pre-filter (Heuristic.segments_clear)."""

from __future__ import annotations

import numpy as np
import pytest

from autopilot.scenario import Scenario
from planner.heuristic import Heuristic
from planner.search import Planner
from planner.trims import TrimLibrary


def _segments_clear_reference(h: Heuristic, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Proper-crossing test of every segment against every inner C-space edge, written out."""
    d = (b - a)[:, None, :]
    A, B = a[:, None, :], b[:, None, :]
    ea, eb = h.ea[None], h.eb[None]
    c1 = d[..., 0] * (ea[..., 1] - A[..., 1]) - d[..., 1] * (ea[..., 0] - A[..., 0])
    c2 = d[..., 0] * (eb[..., 1] - A[..., 1]) - d[..., 1] * (eb[..., 0] - A[..., 0])
    e = eb - ea
    c3 = e[..., 0] * (A[..., 1] - ea[..., 1]) - e[..., 1] * (A[..., 0] - ea[..., 0])
    c4 = e[..., 0] * (B[..., 1] - ea[..., 1]) - e[..., 1] * (B[..., 0] - ea[..., 0])
    eps = 1e-12
    proper = (((c1 > eps) & (c2 < -eps)) | ((c1 < -eps) & (c2 > eps))) & \
             (((c3 > eps) & (c4 < -eps)) | ((c3 < -eps) & (c4 > eps)))
    return np.asarray(~proper.any(axis=1))


@pytest.mark.parametrize("which", ["two_islands", "harbour"])
def test_segments_clear_is_the_written_out_crossing_test(which: str, request: pytest.FixtureRequest) -> None:
    sc: Scenario = request.getfixturevalue(which)
    h, wps = Planner(TrimLibrary(sc.vessel)).map_tables(sc.world)
    rng = np.random.default_rng(3)
    lo, hi = h.nodes.min(axis=0) - 1.0, h.nodes.max(axis=0) + 1.0
    a = rng.uniform(lo, hi, (400, 2))
    b = np.vstack([rng.uniform(lo, hi, (200, 2)), wps[rng.integers(0, len(wps), 200)]])
    # segments between graph nodes (touching vertices and running along edges) and to waypoints
    i, j = rng.integers(0, len(h.nodes), (2, 300))
    a = np.vstack([a, h.nodes[i], h.nodes[i][:50]])
    b = np.vstack([b, h.nodes[j], wps[rng.integers(0, len(wps), 50)]])
    got = h.segments_clear(a, b)
    np.testing.assert_array_equal(got, _segments_clear_reference(h, a, b))
    assert 0 < int(got.sum()) < len(got)
    for k in range(0, len(a), 97):  # one segment at a time: the same answers
        assert h.segments_clear(a[k:k + 1], b[k:k + 1])[0] == got[k]
