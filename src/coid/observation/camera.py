"""Camera frame + detections -> ``Observation``: the public observation builder.

``observe(rgb, depth, detections, intrinsics, camera_to_world)`` works on any RGB-D frame and any
detector's boxes; the simulator uses the same pieces (``hog48``, ``backproject``, ``assemble``) on
the rays it casts. Conventions:

- images: ``rgb`` [H, W, 3] (uint8 0-255 or float 0-1), ``depth`` [H, W] z-depth in metres (the
  distance along the optical axis, not the ray length; non-finite or <= 0 = no depth);
- pixels: (u, v) = (column, row); pixel (i, j) covers [j, j+1) x [i, i+1), so its centre is
  (j + 0.5, i + 0.5); boxes are ``[x1, y1, x2, y2]`` in these continuous coordinates;
- intrinsics: K [3, 3] mapping camera-frame points to (u, v, 1) * z in the same coordinates;
- camera frame: x right, y down, z forward, metres;
- ``camera_to_world`` [4, 4]: world point = R @ camera point + t; the world frame is the map's
  (x-y horizontal, z up); its rotation may be improper (CAD's world is left-handed);
- the position of a detection is its box centre's ray at the median depth of the object's pixels
  inside the box (its mask when given, else the central half of the box), so it lies on the
  object's visible surface, as CAD's positions from the depth camera do.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coid.data.types import Observation
from coid.observation.hog import CROP, hog48


@dataclass
class Detections:
    """k detections: boxes [k, 4] (x1, y1, x2, y2 pixels), COCO labels [k], and optionally ground
    truth ids [k] and boolean masks [k, H, W] (or a list of [H, W])."""

    boxes: np.ndarray
    labels: np.ndarray
    ids: np.ndarray | None = None
    masks: object = None

    @classmethod
    def of(cls, d) -> Detections:
        if isinstance(d, Detections):
            return d
        if isinstance(d, dict):
            return cls(np.asarray(d["boxes"], np.float64).reshape(-1, 4),
                       np.asarray(d["labels"]).astype(np.int16), d.get("ids"), d.get("masks"))
        raise TypeError("detections must be a Detections or a dict with 'boxes' and 'labels'")


def grey(rgb: np.ndarray) -> np.ndarray:
    """Luma in [0, 1] with the ITU-R BT.709 weights (0.2125, 0.7154, 0.0721), as
    skimage.color.rgb2gray computes it (not BT.601's 0.299, 0.587, 0.114)."""
    x = rgb.astype(np.float64)
    if rgb.dtype == np.uint8:
        x = x / 255.0
    return x[..., 0] * 0.2125 + x[..., 1] * 0.7154 + x[..., 2] * 0.0721


def resize_bilinear(img: np.ndarray, h: int, w: int) -> np.ndarray:
    """[H, W] -> [h, w], sampling at cell centres with linear interpolation (OpenCV's INTER_LINEAR
    convention); from twice the size it is exactly the 2x2 mean."""
    def axis(n_in, n_out):
        x = np.clip((np.arange(n_out) + 0.5) * n_in / n_out - 0.5, 0, n_in - 1)
        i0 = np.minimum(np.floor(x).astype(int), n_in - 1)
        i1 = np.minimum(i0 + 1, n_in - 1)
        return i0, i1, (x - i0)

    r0, r1, fr = axis(img.shape[0], h)
    c0, c1, fc = axis(img.shape[1], w)
    rows = img[r0] * (1 - fr)[:, None] + img[r1] * fr[:, None]
    return rows[:, c0] * (1 - fc) + rows[:, c1] * fc


def crop_shape(box, cap: int = 2 * CROP) -> tuple[int, int]:
    """(nx, ny) samples a box is read at: one per pixel, at most ``cap`` a side."""
    x1, y1, x2, y2 = box
    return (int(min(cap, max(2, np.ceil(x2 - x1)))), int(min(cap, max(2, np.ceil(y2 - y1)))))


def crop48(image_grey: np.ndarray, box, cap: int = 2 * CROP) -> np.ndarray:
    """The box read on ``crop_shape`` cell centres (nearest pixel), resized bilinearly to 48x48:
    a small box is up-sampled from its own pixels, a large one averaged down from up to twice
    the crop's size. The simulator casts its rays at exactly these points."""
    H, W = image_grey.shape
    x1, y1, x2, y2 = box
    nx, ny = crop_shape(box, cap)
    xs = x1 + (np.arange(nx) + 0.5) * (x2 - x1) / nx
    ys = y1 + (np.arange(ny) + 0.5) * (y2 - y1) / ny
    ci = np.clip(np.floor(xs).astype(int), 0, W - 1)
    ri = np.clip(np.floor(ys).astype(int), 0, H - 1)
    return resize_bilinear(image_grey[np.ix_(ri, ci)], CROP, CROP)


def backproject(pix: np.ndarray, z: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Camera-frame points [k, 3] of pixels [k, 2] at z-depths [k]."""
    x = (pix[:, 0] - K[0, 2]) / K[0, 0]
    y = (pix[:, 1] - K[1, 2]) / K[1, 1]
    return np.c_[x * z, y * z, z]


def to_world(pos: np.ndarray, pose: np.ndarray) -> np.ndarray:
    return pos @ pose[:3, :3].T + pose[:3, 3]


def assemble(features, pix, z, labels, K, camera_to_world, ids=None, clean_pose=None,
             depth_noise: float = 0.0, rng=None, meta=None) -> Observation:
    """An observation of k detections from their features [k, 900], centres and depths.

    ``depth_noise`` (m, standard deviation) perturbs each depth along its camera ray.
    ``camera_to_world`` is the pose as measured (GNSS); ``clean_pose``, where known, is the true
    one, kept with the clean world positions so that GNSS noise can be re-sampled later.
    """
    z = np.asarray(z, np.float64)
    if depth_noise:
        rng = rng or np.random.default_rng()
        z = np.maximum(z + rng.normal(0, depth_noise, z.shape), 0.1)
    pos = backproject(np.asarray(pix, np.float64), z, K)
    pose = np.asarray(camera_to_world, np.float64)
    return Observation(
        features=np.asarray(features, np.float32).reshape(len(z), 900), pos=pos.astype(np.float32),
        pos_world=to_world(pos, pose).astype(np.float32), pix=np.asarray(pix, np.float32),
        label=np.asarray(labels, np.int16), object_id=None if ids is None else np.asarray(ids),
        gnss_pose=pose, clean_pose=None if clean_pose is None else np.asarray(clean_pose),
        pos_world_clean=None if clean_pose is None
        else to_world(pos, clean_pose).astype(np.float32),
        meta=dict(meta or {}))


def observe(rgb: np.ndarray, depth: np.ndarray, detections, intrinsics: np.ndarray,
            camera_to_world: np.ndarray, *, clean_pose: np.ndarray | None = None,
            depth_noise: float = 0.0, rng: np.random.Generator | None = None) -> Observation:
    """An ``Observation`` of one RGB-D frame and a detector's boxes (conventions above).

    Detections without any valid depth inside their box are dropped (``meta['dropped']`` lists
    their indices in the input).
    """
    det = Detections.of(detections)
    H, W = depth.shape
    g = grey(rgb)
    K = np.asarray(intrinsics, np.float64)
    feats, pix, zs, keep = [], [], [], []
    for i, box in enumerate(det.boxes):
        x1, y1, x2, y2 = np.clip(box, [0, 0, 0, 0], [W, H, W, H])
        if x2 - x1 < 1 or y2 - y1 < 1:
            continue
        r0, r1 = int(np.floor(y1)), int(np.ceil(y2))
        c0, c1 = int(np.floor(x1)), int(np.ceil(x2))
        d = depth[r0:r1, c0:c1]
        if det.masks is not None:
            sel = np.asarray(det.masks[i], bool)[r0:r1, c0:c1]
        else:  # no mask: the central half of the box, where the object most likely is
            sel = np.zeros(d.shape, bool)
            h4, w4 = d.shape[0] // 4, d.shape[1] // 4
            sel[h4:d.shape[0] - h4 or None, w4:d.shape[1] - w4 or None] = True
        vals = d[sel & np.isfinite(d) & (d > 0)]
        if len(vals) == 0:
            continue
        feats.append(hog48(crop48(g, (x1, y1, x2, y2)))[0])
        pix.append(((x1 + x2) / 2, (y1 + y2) / 2))
        zs.append(float(np.median(vals)))
        keep.append(i)
    keep = np.array(keep, np.int64)
    feats = np.array(feats, np.float32).reshape(-1, 900)
    ids = None if det.ids is None else np.asarray(det.ids)[keep]
    dropped = sorted(set(range(len(det.boxes))) - set(keep.tolist()))
    return assemble(feats, np.array(pix).reshape(-1, 2), np.array(zs), det.labels[keep], K,
                    camera_to_world, ids, clean_pose, depth_noise, rng, {"dropped": dropped})
