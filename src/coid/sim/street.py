"""The static street of a scenario: road surface, kerbs, crossings, markings, buildings, walls,
trees, poles and parked cars, placed from the SUMO network so that nothing stands on a lane."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from coid.sim import meshes as M
from coid.sim.scenes import Layout

ASPHALT = [0.22, 0.22, 0.23]
KERB = [0.55, 0.54, 0.52]
GROUND = [0.36, 0.40, 0.30]
WHITE = [0.85, 0.85, 0.83]


@dataclass
class Parked:
    kind: str
    x: float
    y: float
    yaw: float
    mesh: M.Mesh


@dataclass
class Street:
    scenery: M.Mesh  # everything that is not an object (instance 0)
    parked: list[Parked]


def _resample(shape: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """Points every ``step`` m along a polyline, and the unit direction at each."""
    seg = np.diff(shape, axis=0)
    ln = np.hypot(seg[:, 0], seg[:, 1])
    keep = ln > 1e-6
    seg, ln, start = seg[keep], ln[keep], shape[:-1][keep]
    if len(ln) == 0:
        return np.zeros((0, 2)), np.zeros((0, 2))
    cum = np.concatenate([[0], np.cumsum(ln)])
    s = np.arange(0, cum[-1], step)
    i = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(ln) - 1)
    u = seg[i] / ln[i, None]
    return start[i] + u * (s - cum[i])[:, None], u


class Clearance:
    """Distance from a point to the nearest paved surface (lane, sidewalk, junction), metres."""

    def __init__(self, layout: Layout):
        pts, half = [], []
        for lane in layout.lanes:
            p, _ = _resample(lane.shape, 0.5)
            pts.append(p)
            half.append(np.full(len(p), lane.width / 2))
        for poly in layout.junctions:
            lo, hi = poly.min(0), poly.max(0)
            g = np.stack(np.meshgrid(np.arange(lo[0], hi[0], 1.0), np.arange(lo[1], hi[1], 1.0)),
                         -1).reshape(-1, 2)
            g = g[_inside(g, poly)]
            pts.append(np.concatenate([g, poly]))
            half.append(np.full(len(g) + len(poly), 0.5))
        self.tree = cKDTree(np.concatenate(pts))
        self.half = np.concatenate(half)

    def __call__(self, p: np.ndarray) -> np.ndarray:
        d, i = self.tree.query(np.atleast_2d(p), k=6)
        return (d - self.half[i]).min(1)


def _inside(p: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Even-odd point-in-polygon test, vectorised over points."""
    x, y = p[:, 0:1], p[:, 1:2]
    x0, y0 = poly[:, 0], poly[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    with np.errstate(divide="ignore", invalid="ignore"):
        cross = ((y0 > y) != (y1 > y)) & (x < (x1 - x0) * (y - y0) / (y1 - y0) + x0)
    return cross.sum(1) % 2 == 1


def _rect(c, u, along, across):
    """Corners of a rectangle centred at c, long side along unit u."""
    n = np.array([-u[1], u[0]])
    a, b = u * along / 2, n * across / 2
    return np.array([c - a - b, c + a - b, c + a + b, c - a + b])


def _rect_samples(corners, step=1.0):
    a, b, _, d = corners
    nu = max(2, int(np.hypot(*(b - a)) / step) + 1)
    nv = max(2, int(np.hypot(*(d - a)) / step) + 1)
    s, t = np.meshgrid(np.linspace(0, 1, nu), np.linspace(0, 1, nv))
    return a + s.reshape(-1, 1) * (b - a) + t.reshape(-1, 1) * (d - a)


def build_street(layout: Layout, rng: np.random.Generator, parked_density: float = 0.45,
                 tree_every: float = 14.0, extent: float = 170.0,
                 parked_radius: float = 60.0) -> Street:
    """The static scene of ``layout``; ``parked_density`` is the share of kerb slots with a car,
    within ``parked_radius`` of the junction (beyond it only one CAV would ever see them)."""
    parts = [M.box(-extent, extent, -extent, extent, -0.05, 0.0, GROUND)]
    for poly in layout.junctions:
        parts.append(M.prism(poly, 0.0, 0.012, ASPHALT))
    for lane in layout.lanes:
        if lane.kind == "road":
            parts.append(M.strip(lane.shape, lane.width, 0.0, 0.01, ASPHALT))
        elif lane.kind in ("sidewalk", "walkingarea"):
            if lane.kind == "sidewalk":
                parts.append(M.strip(lane.shape, lane.width, 0.0, 0.15, KERB))
        elif lane.kind == "crossing":
            parts += _zebra(lane)
    parts += _markings(layout)

    clear = Clearance(layout)
    occupied = np.zeros((int(2 * extent) + 1,) * 2, bool)  # 1 m raster of building footprints

    def free(pts):
        ij = np.clip(np.round(pts + extent).astype(int), 0, occupied.shape[0] - 1)
        return not occupied[ij[:, 0], ij[:, 1]].any()

    def occupy(pts):
        ij = np.clip(np.round(pts + extent).astype(int), 0, occupied.shape[0] - 1)
        occupied[ij[:, 0], ij[:, 1]] = True

    parked: list[Parked] = []
    for lane in layout.lanes:
        if lane.kind != "sidewalk":
            continue
        out = lane.width / 2  # the sidewalk's outer edge, to the right of its direction
        p, u = _resample(lane.shape, 1.0)
        if len(p) == 0:
            continue
        right = np.c_[u[:, 1], -u[:, 0]]
        # street furniture just behind the kerb
        for k in range(int(rng.uniform(0, tree_every)), len(p), int(tree_every)):
            q = p[k] + right[k] * (out + 0.8)
            if clear(q)[0] > 0.5 and free(q[None]):
                parts.append(M.tree(*q, rng) if rng.random() < 0.7 else M.pole(*q))
                occupy(q[None])
        # a parking strip behind the furniture, cars parallel to the road
        k = int(rng.uniform(0, 6))
        while k < len(p):
            kind = "van" if rng.random() < 0.12 else "car"
            q = p[k] + right[k] * (out + 3.0)
            corners = _rect(q, u[k], M.KINDS[kind][1] + 0.6, M.KINDS[kind][2] + 0.4)
            near = np.hypot(*(q - layout.centre)) < parked_radius
            if near and rng.random() < parked_density and clear(corners).min() > 1.5 \
                    and free(corners):
                yaw = float(np.arctan2(u[k, 1], u[k, 0]) + (np.pi if rng.random() < 0.3 else 0))
                parked.append(Parked(kind, float(q[0]), float(q[1]), yaw, M.vehicle(kind, rng)))
                occupy(_rect_samples(corners))
            k += 7
        # a row of buildings, and a wall where a gap is left
        k = int(rng.uniform(0, 8))
        while k < len(p):
            width, depth = rng.uniform(10, 28), rng.uniform(10, 22)
            setback = out + 6.0 + rng.uniform(0, 4)
            kk = min(k + int(width / 2), len(p) - 1)
            c = p[kk] + right[kk] * (setback + depth / 2)
            corners = _rect(c, u[kk], width, depth)
            samples = _rect_samples(corners)
            if clear(samples).min() > 5.0 and free(samples):
                h = rng.choice([rng.uniform(5, 10), rng.uniform(10, 30)], p=[0.5, 0.5])
                parts.append(M.prism(corners, 0, h, M.BUILDING[rng.integers(len(M.BUILDING))]))
                occupy(samples)
            elif rng.random() < 0.5:
                wc = p[kk] + right[kk] * (out + 6.5)
                wall = _rect(wc, u[kk], min(width, 12), 0.3)
                ws = _rect_samples(wall)
                if clear(ws).min() > 4.0 and free(ws):
                    parts.append(M.prism(wall, 0, rng.uniform(1.5, 2.5), [0.6, 0.58, 0.55]))
                    occupy(ws)
            k += int(width + rng.uniform(1, 8))
    return Street(M.Mesh.concat(parts), parked)


def _zebra(lane) -> list:
    """White stripes across a crossing lane (the lane runs across the road)."""
    p, u = _resample(lane.shape, 1.0)
    return [M.strip(np.array([q - d * 0.25, q + d * 0.25]), lane.width, 0.0, 0.02, WHITE)
            for q, d in zip(p[::1], u[::1], strict=False)][1:-1:1]


def _markings(layout: Layout) -> list:
    """Dashed lines between lanes of one direction, a solid line at each road's centre."""
    by_edge: dict[str, list] = {}
    for lane in layout.lanes:
        if lane.kind == "road":
            by_edge.setdefault(lane.edge, []).append(lane)
    parts = []
    for lanes in by_edge.values():
        for a, b in zip(lanes[:-1], lanes[1:], strict=False):
            if len(a.shape) == len(b.shape):
                mid = (a.shape + b.shape) / 2
                p, u = _resample(mid, 1.0)
                for k in range(0, len(p) - 3, 9):
                    parts.append(M.strip(np.array([p[k], p[k + 3]]), 0.15, 0, 0.02, WHITE))
        left = lanes[-1]
        p, u = _resample(left.shape, 1.0)
        if len(p) > 1:
            n = np.c_[-u[:, 1], u[:, 0]]
            parts.append(M.strip(p + n * (left.width / 2 - 0.1), 0.12, 0, 0.02, WHITE))
    return parts
