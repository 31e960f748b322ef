"""Delaunay graphs over an observation's objects (paper §III-A).

Planes: ``bev`` (``Observation.bev``, camera x-z; the default), ``image`` (pixel centres) and
``xy`` (camera x-y, as the authors' code did; nearly degenerate, since every object sits near the
camera's height). Edge attributes: ``sqdist`` (the paper's A_ij = |v_i - v_j|^2, from the 3D
camera-frame positions), ``dist_norm`` (distance over the graph's largest edge) or ``cartesian``
(the spline networks' pseudo-coordinates: the in-plane offset v_i - v_j of each edge, scaled by the
graph's largest offset component into [0, 1]², as PyG's ``Cartesian(norm=True)``).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import Delaunay, QhullError

from coid.data.types import Observation

PLANES = ("bev", "image", "xy")
EDGE_ATTRS = ("sqdist", "dist_norm", "cartesian")


def plane_points(obs: Observation, plane: str = "bev") -> np.ndarray:
    if plane == "bev":
        return obs.bev.astype(np.float64)
    if plane == "xy":
        return obs.pos[:, :2].astype(np.float64)
    if plane == "image":
        if obs.pix is None:
            raise ValueError("the image plane needs pixel centres")
        return obs.pix.astype(np.float64)
    raise ValueError(f"unknown plane {plane!r}, expected one of {PLANES}")


def delaunay_edges(points: np.ndarray) -> np.ndarray:
    """[2, E] directed edges (both directions) of the Delaunay graph of [n, 2] points.

    Degenerate sets never raise: up to three points (or a set Qhull rejects, such as collinear
    points) give a chain along the main axis, or a complete graph for n <= 3; a point left out by
    Qhull (a duplicate) is joined to its nearest neighbour.
    """
    n = len(points)
    if n < 2:
        return np.zeros((2, 0), np.int64)
    tri = None
    if n > 3:
        try:
            tri = Delaunay(points)
        except (QhullError, ValueError):
            tri = None
    if tri is not None:  # every triangle's three sides as (low, high)
        sides = np.sort(tri.simplices[:, [[0, 1], [1, 2], [0, 2]]].reshape(-1, 2), axis=1)
    elif n <= 3:
        sides = np.array([(i, j) for i in range(n) for j in range(i + 1, n)], np.int64)
    else:
        centred = points - points.mean(0)
        axis = np.linalg.svd(centred, full_matrices=False)[2][0]
        order = np.argsort(centred @ axis, kind="stable")
        sides = np.sort(np.stack([order[:-1], order[1:]], 1), axis=1)
    touched = np.zeros(n, bool)
    touched[sides.ravel()] = True
    extra = []
    for i in np.flatnonzero(~touched):
        d = np.linalg.norm(points - points[i], axis=1)
        d[i] = np.inf
        j = int(np.argmin(d))
        extra.append((min(i, j), max(i, j)))
    if extra:
        sides = np.concatenate([sides, np.array(extra, np.int64)])
    # one code a side, low·n + high: its sorted unique values are the sides in (low, high) order
    codes = np.unique(sides[:, 0].astype(np.int64) * n + sides[:, 1])
    und = np.stack([codes // n, codes % n])
    return np.concatenate([und, und[::-1]], axis=1)


def edge_attributes(pos: np.ndarray, edge_index: np.ndarray, kind: str = "sqdist") -> np.ndarray:
    """[E, 1] edge attributes from [n, 3] positions."""
    if edge_index.shape[1] == 0:
        return np.zeros((0, 1), np.float32)
    d2 = ((pos[edge_index[0]] - pos[edge_index[1]]) ** 2).sum(1)
    if kind == "sqdist":
        return d2[:, None].astype(np.float32)
    if kind == "dist_norm":
        d = np.sqrt(d2)
        return (d / max(d.max(), 1e-9))[:, None].astype(np.float32)
    raise ValueError(f"unknown edge attribute {kind!r}, expected one of {EDGE_ATTRS}")


def cartesian_pseudo(points: np.ndarray, edge_index: np.ndarray) -> np.ndarray:
    """[E, 2] pseudo-coordinates in [0, 1]² of edges over [n, 2] plane points.

    u_ij = (v_i - v_j) / (2 max |v_k - v_l|) + 1/2 over the graph's edges (PyG's ``Cartesian``,
    row i = edge_index[0]): a B-spline kernel is defined on [0, 1] only, and one scale per graph
    keeps the offsets' directions and relative lengths.
    """
    if edge_index.shape[1] == 0:
        return np.zeros((0, points.shape[1]), np.float32)
    cart = points[edge_index[0]] - points[edge_index[1]]
    scale = max(float(np.abs(cart).max()), 1e-9)
    return (cart / (2 * scale) + 0.5).astype(np.float32)


def build_graph(obs: Observation, plane: str = "bev", edge_attr: str = "sqdist"):
    """(edge_index [2, E] int64, edge_attr float32) of one observation.

    edge_attr is [E, 1], or [E, 2] for ``cartesian`` (offsets in the graph's plane).
    """
    pts = plane_points(obs, plane)
    ei = delaunay_edges(pts)
    if edge_attr == "cartesian":
        return ei, cartesian_pseudo(pts, ei)
    return ei, edge_attributes(obs.pos.astype(np.float64), ei, edge_attr)
