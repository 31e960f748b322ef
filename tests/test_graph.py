import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from coid.data.types import Observation
from coid.graph import build_graph, delaunay_edges


def check_valid(ei: np.ndarray, n: int):
    assert ei.dtype == np.int64 and ei.shape[0] == 2
    if n < 2:
        assert ei.shape[1] == 0
        return
    assert ((ei >= 0) & (ei < n)).all()
    assert (ei[0] != ei[1]).all(), "no self loops"
    fwd = set(map(tuple, ei.T))
    assert fwd == {(j, i) for i, j in fwd}, "undirected: both directions present"
    assert len(fwd) == ei.shape[1], "no duplicate edges"
    assert set(ei.ravel()) == set(range(n)), "every object is connected"


coords = st.floats(-50, 50, allow_nan=False, allow_infinity=False, width=32)


@settings(max_examples=150, deadline=None)
@given(st.lists(st.tuples(coords, coords), min_size=0, max_size=14))
def test_any_point_set_gives_a_valid_graph(points):
    pts = np.array(points, np.float64).reshape(-1, 2)
    check_valid(delaunay_edges(pts), len(pts))


@settings(max_examples=60, deadline=None)
@given(st.integers(2, 12), coords, coords, st.floats(-3, 3))
def test_collinear_points_give_a_chain(n, x0, y0, slope):
    xs = np.arange(n, dtype=np.float64)
    pts = np.stack([x0 + xs, y0 + slope * xs], 1)
    ei = delaunay_edges(pts)
    check_valid(ei, n)
    if n > 3:
        assert ei.shape[1] == 2 * (n - 1)


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 8), coords, coords)
def test_duplicate_points_are_connected(n, x, y):
    pts = np.array([[x, y]] * n + [[x + 5, y], [x, y + 5], [x + 5, y + 5]])
    check_valid(delaunay_edges(pts), len(pts))


def test_square_with_centre():
    pts = np.array([[0, 0], [10, 0], [0, 10], [10, 10], [5, 5.0]])
    ei = delaunay_edges(pts)
    und = {tuple(sorted(e)) for e in ei.T}
    assert {(0, 4), (1, 4), (2, 4), (3, 4)} <= und  # the centre joins every corner
    assert len(und) == 8  # 4 sides + 4 spokes; no diagonal crosses the centre


def test_edge_attributes_are_squared_3d_distances():
    pos = np.array([[0, 1.5, 10], [3, 1.5, 14], [-4, 1.0, 20]], np.float32)
    obs = Observation(features=np.zeros((3, 900), np.float16), pos=pos)
    ei, ea = build_graph(obs)
    d2 = ((pos[ei[0]] - pos[ei[1]]) ** 2).sum(1)
    assert np.allclose(ea[:, 0], d2)
    _, norm = build_graph(obs, edge_attr="dist_norm")
    assert norm.max() == np.float32(1.0)
    ei_xy, _ = build_graph(obs, plane="xy")
    check_valid(ei_xy, 3)
