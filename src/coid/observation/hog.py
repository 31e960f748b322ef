"""The CAD appearance feature: HOG of a 48x48 grey crop, batched.

The same numbers as ``skimage.feature.hog(crop, orientations=9, pixels_per_cell=(8, 8),
cells_per_block=(2, 2), block_norm="L2-Hys")`` (tested against it), computed for many crops at once
in numpy because scikit-image's per-crop call costs ~3 ms and a frame holds ~20 crops.
"""

from __future__ import annotations

import numpy as np

CROP = 48
CELL = 8
ORIENT = 9


def hog48(crops: np.ndarray) -> np.ndarray:
    """[k, 48, 48] grey crops (any scale) -> [k, 900] float32 HOG rows, each of norm ~5."""
    img = np.asarray(crops, np.float64)
    if img.ndim == 2:
        img = img[None]
    k = len(img)
    if img.shape[1:] != (CROP, CROP):
        raise ValueError(f"crops must be [k, {CROP}, {CROP}], got {img.shape}")
    # central differences, zero on the border rows/columns (scikit-image's _hog_channel_gradient)
    gr = np.zeros_like(img)
    gc = np.zeros_like(img)
    gr[:, 1:-1, :] = img[:, 2:, :] - img[:, :-2, :]
    gc[:, :, 1:-1] = img[:, :, 2:] - img[:, :, :-2]
    mag = np.hypot(gc, gr)
    ori = np.rad2deg(np.arctan2(gr, gc)) % 180
    # bin i holds orientations in [20 i, 20 (i + 1)); compared in float32 as the Cython code does
    edges = (np.float32(180.0 / ORIENT) * np.arange(ORIENT + 1, dtype=np.float32))
    b = np.searchsorted(edges.astype(np.float64), ori, side="right") - 1
    b = np.clip(b, 0, ORIENT - 1)
    n = CROP // CELL
    cell_r = (np.arange(CROP) // CELL)
    idx = ((np.arange(k)[:, None, None] * n + cell_r[None, :, None]) * n
           + cell_r[None, None, :]) * ORIENT + b
    hist = np.bincount(idx.ravel(), mag.ravel(), minlength=k * n * n * ORIENT)
    hist = hist.reshape(k, n, n, ORIENT) / (CELL * CELL)
    nb = n - 1
    blocks = np.stack([hist[:, r:r + 2, c:c + 2, :] for r in range(nb) for c in range(nb)], 1)
    blocks = blocks.reshape(k, nb * nb, 4 * ORIENT)
    eps = 1e-5
    out = blocks / np.sqrt((blocks ** 2).sum(-1, keepdims=True) + eps ** 2)
    out = np.minimum(out, 0.2)
    out = out / np.sqrt((out ** 2).sum(-1, keepdims=True) + eps ** 2)
    return out.reshape(k, -1).astype(np.float32)
