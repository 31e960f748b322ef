"""Procedural triangle meshes: road users, and the static street around them (no asset download).

A mesh here is a ``Mesh`` of numpy arrays with one colour per triangle, so that a whole frame can be
concatenated into one Open3D geometry and the triangle index maps straight to colour and instance.
Object frames: x forward, y left, z up, origin on the ground at the footprint's centre.
Colours come from small palettes on purpose: look-alike objects (the paper's perceptual aliasing).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# vehicle paints and clothes: few, so that objects of one class often look the same
PAINTS = np.array([[0.92, 0.92, 0.92], [0.08, 0.08, 0.09], [0.62, 0.63, 0.65], [0.35, 0.36, 0.38],
                   [0.55, 0.07, 0.07], [0.10, 0.18, 0.42]])
CLOTHES = np.array([[0.10, 0.10, 0.12], [0.25, 0.27, 0.35], [0.55, 0.50, 0.42], [0.70, 0.70, 0.70],
                    [0.45, 0.12, 0.12], [0.15, 0.30, 0.20]])
SKIN = np.array([[0.85, 0.68, 0.55], [0.55, 0.38, 0.26], [0.35, 0.24, 0.17]])
GLASS = np.array([0.12, 0.14, 0.17])
TYRE = np.array([0.05, 0.05, 0.05])
BUILDING = np.array([[0.72, 0.66, 0.58], [0.58, 0.52, 0.47], [0.80, 0.79, 0.76], [0.50, 0.34, 0.28],
                     [0.64, 0.66, 0.70]])

# the unit cube [0,1]^3, triangles wound outward
_CUBE_V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1],
                    [0, 1, 1]], np.float32)
_CUBE_F = np.array([[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4], [1, 2, 6],
                    [1, 6, 5], [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]], np.int32)


@dataclass
class Mesh:
    v: np.ndarray  # [V, 3] float32
    f: np.ndarray  # [F, 3] int32
    c: np.ndarray  # [F, 3] float32 colour per triangle

    @staticmethod
    def concat(meshes: list[Mesh]) -> Mesh:
        if not meshes:
            return Mesh(np.zeros((0, 3), np.float32), np.zeros((0, 3), np.int32),
                        np.zeros((0, 3), np.float32))
        offs = np.cumsum([0] + [len(m.v) for m in meshes[:-1]])
        return Mesh(np.concatenate([m.v for m in meshes]).astype(np.float32),
                    np.concatenate([m.f + o for m, o in zip(meshes, offs, strict=True)])
                    .astype(np.int32),
                    np.concatenate([m.c for m in meshes]).astype(np.float32))

    def placed(self, x: float, y: float, yaw: float, z: float = 0.0) -> np.ndarray:
        """The vertices moved to (x, y, z), turned by yaw (radians, counter-clockwise from +x)."""
        c, s = np.cos(yaw), np.sin(yaw)
        v = self.v
        out = np.empty_like(v)
        out[:, 0] = c * v[:, 0] - s * v[:, 1] + x
        out[:, 1] = s * v[:, 0] + c * v[:, 1] + y
        out[:, 2] = v[:, 2] + z
        return out


def box(x0, x1, y0, y1, z0, z1, colour) -> Mesh:
    v = _CUBE_V * np.array([x1 - x0, y1 - y0, z1 - z0], np.float32) + np.array([x0, y0, z0])
    return Mesh(v.astype(np.float32), _CUBE_F.copy(), np.tile(np.asarray(colour, np.float32),
                                                                 (12, 1)))


def prism(poly: np.ndarray, z0: float, z1: float, colour) -> Mesh:
    """A vertical prism over a convex-ish polygon [k, 2] (fan triangulated from its centroid)."""
    poly = np.asarray(poly, np.float64)
    if np.allclose(poly[0], poly[-1]):
        poly = poly[:-1]
    k = len(poly)
    if k < 3:
        return Mesh.concat([])
    cen = poly.mean(0)
    area = 0.5 * np.sum(poly[:, 0] * np.roll(poly[:, 1], -1) - np.roll(poly[:, 0], -1) * poly[:, 1])
    if area < 0:
        poly = poly[::-1]
    v = np.concatenate([np.c_[poly, np.full(k, z1)], [[*cen, z1]], np.c_[poly, np.full(k, z0)]])
    i = np.arange(k)
    top = np.c_[np.full(k, k), i, (i + 1) % k]
    if z1 - z0 < 0.05:  # paint on the road: its top is all a camera sees, sides cost triangles
        if k == 4:  # a quad: two triangles, no centre vertex
            f = np.array([[0, 1, 2], [0, 2, 3]], np.int32)
            v = np.c_[poly, np.full(4, z1)]
            return Mesh(v.astype(np.float32), f, np.tile(np.asarray(colour, np.float32), (2, 1)))
        v = np.concatenate([np.c_[poly, np.full(k, z1)], [[*cen, z1]]])
        return Mesh(v.astype(np.float32), top.astype(np.int32),
                    np.tile(np.asarray(colour, np.float32), (k, 1)))
    side1 = np.c_[i, k + 1 + i, k + 1 + (i + 1) % k]
    side2 = np.c_[i, k + 1 + (i + 1) % k, (i + 1) % k]
    f = np.concatenate([top, side1, side2]).astype(np.int32)
    return Mesh(v.astype(np.float32), f, np.tile(np.asarray(colour, np.float32), (len(f), 1)))


def strip(shape: np.ndarray, width: float, z0: float, z1: float, colour) -> Mesh:
    """A polyline swept to a band of ``width`` (each segment a box), for lanes and kerbs.

    All segments at once: the same vertices and triangles, in the same order, as concatenating
    ``prism`` of each segment's quad (``_strip_loop``, tested), without a Python loop over them."""
    shape = np.asarray(shape, np.float64)
    p, q = shape[:-1], shape[1:]
    d = q - p
    n = np.hypot(d[:, 0], d[:, 1])
    keep = n >= 1e-6
    p, q, d, n = p[keep], q[keep], d[keep], n[keep]
    if not len(p):
        return Mesh.concat([])
    u = d / n[:, None]
    w = np.stack([-u[:, 1], u[:, 0]], 1) * width / 2
    ext = u * min(0.25, width / 4)
    poly = np.stack([p - ext - w, q + ext - w, q + ext + w, p - ext + w], 1)  # [s, 4, 2]
    closed = np.isclose(poly[:, 0], poly[:, -1]).all(1)
    if closed.any():  # a degenerate (zero-width) quad: prism drops its repeated corner
        return _strip_loop(shape, width, z0, z1, colour)
    area = 0.5 * np.sum(poly[..., 0] * np.roll(poly[..., 1], -1, 1)
                        - np.roll(poly[..., 0], -1, 1) * poly[..., 1], 1)
    poly[area < 0] = poly[area < 0][:, ::-1]
    s = len(poly)
    col = np.asarray(colour, np.float32)
    if z1 - z0 < 0.05:  # paint on the road: two triangles a segment (prism's quad case)
        v = np.concatenate([poly, np.full((s, 4, 1), z1)], 2).reshape(-1, 3)
        f = (np.array([[0, 1, 2], [0, 2, 3]])[None] + 4 * np.arange(s)[:, None, None])
        return Mesh(v.astype(np.float32), f.reshape(-1, 3).astype(np.int32),
                    np.tile(col, (2 * s, 1)))
    cen = poly.mean(1)
    v = np.concatenate([np.concatenate([poly, np.full((s, 4, 1), z1)], 2),
                        np.c_[cen, np.full(s, z1)][:, None],
                        np.concatenate([poly, np.full((s, 4, 1), z0)], 2)], 1).reshape(-1, 3)
    i = np.arange(4)
    k = 4
    one = np.concatenate([np.c_[np.full(k, k), i, (i + 1) % k],
                          np.c_[i, k + 1 + i, k + 1 + (i + 1) % k],
                          np.c_[i, k + 1 + (i + 1) % k, (i + 1) % k]])
    f = one[None] + 9 * np.arange(s)[:, None, None]
    return Mesh(v.astype(np.float32), f.reshape(-1, 3).astype(np.int32),
                np.tile(col, (12 * s, 1)))


def _strip_loop(shape: np.ndarray, width: float, z0: float, z1: float, colour) -> Mesh:
    """``strip`` one segment at a time (the reference the vectorised one is tested against)."""
    parts = []
    for p, q in zip(shape[:-1], shape[1:], strict=False):
        d = q - p
        n = np.hypot(*d)
        if n < 1e-6:
            continue
        u = d / n
        w = np.array([-u[1], u[0]]) * width / 2
        ext = u * min(0.25, width / 4)  # overlap the joints so that no crack shows between segments
        poly = np.array([p - ext - w, q + ext - w, q + ext + w, p - ext + w])
        parts.append(prism(poly, z0, z1, colour))
    return Mesh.concat(parts)


def cylinder(radius, z0, z1, colour, n=8, x=0.0, y=0.0) -> Mesh:
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return prism(np.c_[x + radius * np.cos(a), y + radius * np.sin(a)], z0, z1, colour)


def blob(radius, zc, colour, x=0.0, y=0.0, n=8) -> Mesh:
    """A low-polygon ball (a tree crown): an octagonal double pyramid with a belt."""
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    ring_lo = np.c_[x + radius * np.cos(a), y + radius * np.sin(a), np.full(n, zc - radius * .35)]
    ring_hi = np.c_[x + radius * .8 * np.cos(a + .3), y + radius * .8 * np.sin(a + .3),
                    np.full(n, zc + radius * .45)]
    v = np.concatenate([ring_lo, ring_hi, [[x, y, zc - radius]], [[x, y, zc + radius]]])
    i, j = np.arange(n), (np.arange(n) + 1) % n
    f = np.concatenate([np.c_[2 * n + np.zeros(n, int), j, i], np.c_[i, j, n + j],
                        np.c_[i, n + j, n + i],
                        np.c_[n + i, n + j, 2 * n + 1 + np.zeros(n, int)]]).astype(np.int32)
    return Mesh(v.astype(np.float32), f, np.tile(np.asarray(colour, np.float32), (len(f), 1)))


# ----------------------------------------------------------------------------------------------
# road users: kind -> (COCO label, length, width)
KINDS = {"car": (2, 4.5, 1.8), "van": (2, 5.1, 2.0), "truck": (7, 8.5, 2.5), "bus": (5, 11.5, 2.55),
         "motorcycle": (3, 2.1, 0.8), "person": (0, 0.35, 0.5)}


def _wheels(width, radius, xs):
    hw = width / 2
    sides = ((hw - 0.28, hw + 0.02), (-hw - 0.02, -hw + 0.28))
    return [box(x - radius, x + radius, y0, y1, 0, 2 * radius, TYRE)
            for x in xs for y0, y1 in sides]


def vehicle(kind: str, rng: np.random.Generator) -> Mesh:
    """A road user of ``kind`` with a colour drawn from the palettes."""
    paint = PAINTS[rng.integers(len(PAINTS))]
    _, length, w = KINDS[kind]
    hl, hw = length / 2, w / 2
    if kind == "car":
        h = rng.choice([1.45, 1.5, 1.65])  # saloon, hatchback, SUV
        parts = [box(-hl, hl, -hw, hw, 0.3, 0.95, paint),
                 box(-hl + 0.9, hl - 1.3, -hw + 0.1, hw - 0.1, 0.95, h - 0.05, GLASS),
                 box(-hl + 1.0, hl - 1.4, -hw + 0.12, hw - 0.12, h - 0.05, h, paint),
                 box(hl - 0.02, hl + 0.01, -hw + 0.15, -hw + 0.45, 0.65, 0.8, [0.9, 0.9, 0.8]),
                 box(hl - 0.02, hl + 0.01, hw - 0.45, hw - 0.15, 0.65, 0.8, [0.9, 0.9, 0.8]),
                 box(-hl - 0.01, -hl + 0.02, -hw + 0.15, -hw + 0.45, 0.7, 0.85, [0.6, 0.05, 0.05]),
                 box(-hl - 0.01, -hl + 0.02, hw - 0.45, hw - 0.15, 0.7, 0.85, [0.6, 0.05, 0.05])]
        parts += _wheels(w, 0.33, (-hl + 0.8, hl - 0.8))
    elif kind == "van":
        parts = [box(-hl, hl, -hw, hw, 0.35, 2.1, paint),
                 box(hl - 0.6, hl + 0.01, -hw + 0.1, hw - 0.1, 1.25, 1.9, GLASS),
                 box(hl - 1.5, hl - 0.6, -hw - 0.01, hw + 0.01, 1.25, 1.85, GLASS)]
        parts += _wheels(w, 0.35, (-hl + 0.9, hl - 0.9))
    elif kind == "truck":
        cargo = PAINTS[rng.integers(len(PAINTS))]
        parts = [box(hl - 2.2, hl, -hw, hw, 0.5, 2.9, paint),
                 box(hl - 0.05, hl + 0.01, -hw + 0.15, hw - 0.15, 1.7, 2.6, GLASS),
                 box(-hl, hl - 2.4, -hw, hw, 0.9, 3.6, cargo)]
        parts += _wheels(w, 0.5, (-hl + 1.2, -hl + 2.4, hl - 1.2))
    elif kind == "bus":
        parts = [box(-hl, hl, -hw, hw, 0.35, 3.1, paint),
                 box(-hl + 0.5, hl - 0.3, -hw - 0.01, hw + 0.01, 1.4, 2.6, GLASS),
                 box(hl - 0.05, hl + 0.01, -hw + 0.1, hw - 0.1, 1.0, 2.7, GLASS)]
        parts += _wheels(w, 0.5, (-hl + 2.5, hl - 2.5))
    elif kind == "motorcycle":
        jacket = CLOTHES[rng.integers(len(CLOTHES))]
        parts = [box(-hl + 0.3, hl - 0.3, -0.2, 0.2, 0.35, 0.95, paint),
                 box(-hl, -hl + 0.6, -0.08, 0.08, 0, 0.6, TYRE),
                 box(hl - 0.6, hl, -0.08, 0.08, 0, 0.6, TYRE),
                 box(-0.45, 0.1, -0.25, 0.25, 0.95, 1.6, jacket),
                 box(-0.3, 0.0, -0.15, 0.15, 1.6, 1.9, [0.1, 0.1, 0.1])]
    elif kind == "person":
        shirt, trousers = CLOTHES[rng.integers(len(CLOTHES))], CLOTHES[rng.integers(len(CLOTHES))]
        skin = SKIN[rng.integers(len(SKIN))]
        h = rng.uniform(1.6, 1.9)
        leg = 0.47 * h
        parts = [box(-0.12, 0.12, -0.2, -0.02, 0, leg, trousers),
                 box(-0.12, 0.12, 0.02, 0.2, 0, leg, trousers),
                 box(-0.14, 0.14, -0.24, 0.24, leg, 0.82 * h, shirt),
                 box(-0.1, 0.1, -0.1, 0.1, 0.84 * h, h, skin)]
    else:
        raise KeyError(f"unknown road-user kind {kind!r}")
    return Mesh.concat(parts)


def tree(x, y, rng) -> Mesh:
    h = rng.uniform(4.0, 7.5)
    green = np.array([0.16, 0.32, 0.12]) * rng.uniform(0.8, 1.2)
    return Mesh.concat([cylinder(0.18, 0, h * 0.55, [0.30, 0.22, 0.15], 6, x, y),
                        blob(rng.uniform(1.6, 2.6), h * 0.72, green, x, y)])


def pole(x, y) -> Mesh:
    return Mesh.concat([cylinder(0.1, 0, 6.5, [0.35, 0.36, 0.38], 6, x, y),
                        box(x - 0.3, x + 0.3, y - 0.15, y + 0.15, 6.3, 6.5, [0.3, 0.3, 0.3])])
