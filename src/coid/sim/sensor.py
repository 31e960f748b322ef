"""A connected vehicle's camera: detections from the rendered instance map, as CARLA's instance
segmentation gives them, and their observation, casting only the rays the observation needs.

Per view: one coarse grid of rays (every ``stride``-th pixel) finds the visible objects, a finer
grid over each finds its box, visible area and occlusion; then, only for pairs that pass the
dataset's filter, one 48x48 grid per detection (``supersample``^2 rays per cell, averaged, for
boxes larger than the crop) renders exactly the crop HOG is computed on and the depth inside it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coid.data.types import Observation
from coid.observation.camera import assemble, crop_shape, resize_bilinear
from coid.observation.hog import CROP, hog48
from coid.sim import gnss
from coid.sim.render import Camera, Frame, pixel_grid

LUMA = np.array([0.2125, 0.7154, 0.0721], np.float32)


@dataclass
class SensorConfig:
    width: int = 1920
    height: int = 1080
    hfov_deg: float = 120.0
    mount_height: float = 2.4  # camera above the ground, m
    mask_stride: int = 0  # coarse grid step in pixels; 0: 8 at 1920 wide, scaled with the width
    min_area: float = 500.0  # visible pixels at 1920x1080 (scaled with the image area)
    min_visible: float = 0.2  # visible share of the object's projected box: occlusion limit
    max_range: float = 80.0  # m, z-depth
    miss_rate: float = 0.03  # detections dropped at random (detector misses)
    box_jitter: float = 0.04  # box edge noise, share of the box size (standard deviation)
    depth_noise: float = 0.0  # m, along the ray (standard deviation)
    supersample: int = 2
    image_noise: float = 0.01  # grey-level sensor noise (0-1 scale)
    gnss_xy: float = gnss.SIGMA_XY
    gnss_yaw_deg: float = gnss.SIGMA_YAW_DEG
    # a 3D detector's box errors (the model card says how these were chosen): yaw, normal, in
    # degrees; each full size times exp(normal(0, box_size_noise))
    box_yaw_noise_deg: float = 5.0
    box_size_noise: float = 0.1

    @property
    def camera(self) -> Camera:
        return Camera(self.width, self.height, self.hfov_deg)

    @property
    def stride(self) -> int:
        return self.mask_stride or max(1, round(8 * self.width / 1920))


@dataclass
class ObjectInfo:
    label: int  # COCO id
    corners: np.ndarray  # [8, 3] world corners of its bounding box (the occlusion test's)
    # [2, 3] world min and max of its mesh's vertices: where its triangles can be; with it for
    # every object, the coarse grid casts only the rays that can hit one (the rest see none)
    extent: np.ndarray | None = None
    box: np.ndarray | None = None  # [4] its true 3D box: length, width, height, world yaw


def mesh_extent(v: np.ndarray) -> np.ndarray:
    """[2, 3] min and max of vertices [k, 3]."""
    return np.stack([v.min(0), v.max(0)])


# the 12 edges of a box whose corner i has bit 4, 2, 1 = max in x, y, z
_EDGES = np.array([(a, a | b) for a in range(8) for b in (1, 2, 4) if not a & b])
_NEAR = 0.01  # m: nothing lies nearer the camera than this (its mast is ahead of the bumper)


def screen_boxes(extents: np.ndarray, pose: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Image boxes [n, 4] (x1, y1, x2, y2) that hold the projection of everything inside the
    world boxes ``extents`` [n, 2, 3] in front of the camera (z >= 1 cm); a box wholly behind it
    is NaN. Each box is clipped by the plane z = 1 cm, then its corners projected."""
    n = len(extents)
    bits = (np.arange(8)[:, None] >> np.array([2, 1, 0])) & 1  # [8, 3]
    world = np.where(bits[None].astype(bool), extents[:, 1][:, None], extents[:, 0][:, None])
    cam = rotate_into(world.reshape(-1, 3) - pose[:3, 3], pose[:3, :3]).reshape(n, 8, 3)
    a, b = cam[:, _EDGES[:, 0]], cam[:, _EDGES[:, 1]]  # [n, 12, 3]
    za, zb = a[..., 2], b[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (_NEAR - za) / (zb - za)
    cross = (za - _NEAR) * (zb - _NEAR) < 0
    hit = a + np.clip(np.nan_to_num(t), 0, 1)[..., None] * (b - a)
    hit[..., 2] = _NEAR
    pts = np.concatenate([cam, hit], 1)  # [n, 20, 3]
    ok = np.concatenate([cam[..., 2] >= _NEAR, cross], 1)
    z = np.where(ok, pts[..., 2], 1.0)
    u = np.where(ok, pts[..., 0] / z * K[0, 0] + K[0, 2], np.nan)
    v = np.where(ok, pts[..., 1] / z * K[1, 1] + K[1, 2], np.nan)
    out = np.full((n, 4), np.nan)
    any_ok = ok.any(1)
    if any_ok.any():
        uu, vv = u[any_ok], v[any_ok]
        out[any_ok] = np.stack([np.nanmin(uu, 1), np.nanmin(vv, 1), np.nanmax(uu, 1),
                                np.nanmax(vv, 1)], 1)
    return out


def rotate_into(x: np.ndarray, R: np.ndarray) -> np.ndarray:
    """x @ R for tall x [k, 3] (world offsets into the camera frame), by broadcasting."""
    return x[:, 0:1] * R[0] + x[:, 1:2] * R[1] + x[:, 2:3] * R[2]


def project(points: np.ndarray, pose: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Pixels [k, 2] of world points, NaN behind the camera."""
    cam = (points - pose[:3, 3]) @ pose[:3, :3]
    z = cam[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = (cam[:, :2] / z[:, None]) * K[[0, 1], [0, 1]] + K[:2, 2]
    uv[z < 0.2] = np.nan
    return uv


@dataclass
class Detection:
    oid: int
    label: int
    box: np.ndarray  # [4] x1, y1, x2, y2 as detected (jittered)
    z: float  # median z-depth of its visible pixels on the detection grid
    area: float  # visible pixels


def _bounds(inst: np.ndarray) -> tuple[list[int], np.ndarray, np.ndarray]:
    """The ids > 0 of an instance map [h, w] in increasing order, each one's bounding slice as
    (row start, column start, row stop, column stop) [n, 4] (scipy's ``find_objects``) and its
    pixel count [n]."""
    r, c = np.nonzero(inst)
    ids = inst[r, c]
    order = np.argsort(ids, kind="stable")
    ids, r, c = ids[order], r[order], c[order]
    uniq, first, n = np.unique(ids, return_index=True, return_counts=True)
    if not len(uniq):
        return [], np.zeros((0, 4), int), np.zeros(0, int)
    b = np.stack([np.minimum.reduceat(r, first), np.minimum.reduceat(c, first),
                  np.maximum.reduceat(r, first) + 1, np.maximum.reduceat(c, first) + 1], 1)
    return [int(u) for u in uniq], b, n


def candidates(frame: Frame, pose: np.ndarray, objects: dict[int, ObjectInfo],
               cfg: SensorConfig) -> list[tuple[int, np.ndarray]]:
    """The objects the coarse grid (``stride``) sees enough of to look at closer, with their
    boxes grown by one coarse cell: (id, box) in increasing id. Every detection ``detect`` can
    report is among them, so a frame whose candidates already fail the dataset's filter can be
    skipped before any finer ray (or random number) is spent on it."""
    cam = cfg.camera
    K = cam.intrinsics
    W, H, s = cam.width, cam.height, cfg.stride
    nx, ny = W // s, H // s
    cw, ch = W / nx, H / ny
    grid = pixel_grid(0, 0, W, H, nx, ny)
    if all(o.extent is not None for o in objects.values()):
        # a ray outside every object's screen box cannot hit one: cast only the others
        inst = np.zeros(ny * nx, np.int64)
        need = np.zeros((ny, nx), bool)
        if objects:
            boxes = screen_boxes(np.stack([o.extent for o in objects.values()]), pose, K)
            xs, ys = grid[:nx, 0], grid[::nx, 1]
            for x1, y1, x2, y2 in boxes[np.isfinite(boxes[:, 0])]:
                c0, c1 = np.searchsorted(xs, x1 - 1), np.searchsorted(xs, x2 + 1, "right")
                r0, r1 = np.searchsorted(ys, y1 - 1), np.searchsorted(ys, y2 + 1, "right")
                need[r0:r1, c0:c1] = True
        need = need.ravel()
        if need.any():
            inst[need] = frame.cast(pose, K, grid[need], shade=False)["instance"]
        inst = inst.reshape(ny, nx)
    else:
        inst = frame.cast(pose, K, grid, shade=False)["instance"].reshape(ny, nx)
    min_area = cfg.min_area * (W * H) / (1920 * 1080)
    cands = []
    for oid, (r0, c0, r1, c1), n in zip(*_bounds(inst), strict=True):
        # the coarse count is noisy: keep those within half of the limit for the fine look
        if oid not in objects or n * cw * ch < 0.5 * min_area:
            continue
        box = np.array([(c0 - 1) * cw, (r0 - 1) * ch, (c1 + 1) * cw, (r1 + 1) * ch])
        cands.append((oid, np.clip(box, 0, [W, H, W, H])))
    return cands


def detect(frame: Frame, pose: np.ndarray, objects: dict[int, ObjectInfo], cfg: SensorConfig,
           rng: np.random.Generator,
           cands: list[tuple[int, np.ndarray]] | None = None) -> list[Detection]:
    """The objects a detector reports: visible enough, near enough, not missed; boxes jittered.

    A coarse grid (``stride``) finds candidates (``candidates``, or ``cands`` when given); each
    candidate's box, grown by one coarse cell, is cast again at half the stride, which gives its
    visible area and tight box.
    """
    cam = cfg.camera
    K = cam.intrinsics
    W, H, s = cam.width, cam.height, cfg.stride
    min_area = cfg.min_area * (W * H) / (1920 * 1080)
    if cands is None:
        cands = candidates(frame, pose, objects, cfg)
    # half the stride (4 px at 1920: finer than the box jitter), at most 48 x 48 rays a candidate
    step, cap = max(1, s // 2), 48
    shapes = [(max(1, min(cap, round((b[2] - b[0]) / step))),
               max(1, min(cap, round((b[3] - b[1]) / step)))) for _, b in cands]
    grids = [pixel_grid(*b, *sh) for (_, b), sh in zip(cands, shapes, strict=False)]
    dets = []
    if not cands:
        return dets
    pts = np.concatenate(grids)
    off = np.cumsum([0] + [len(g) for g in grids])
    inst = np.zeros(len(pts), np.int64)
    depth = np.full(len(pts), np.inf, np.float32)
    if all(objects[oid].extent is not None for oid, _ in cands):
        # a ray outside the candidate's own screen box cannot hit it: only its own pixels count
        sb = screen_boxes(np.stack([objects[oid].extent for oid, _ in cands]), pose, K)
        lo = np.repeat(sb[:, :2] - 1, np.diff(off), 0)
        hi = np.repeat(sb[:, 2:] + 1, np.diff(off), 0)
        need = ((pts >= lo) & (pts <= hi)).all(1)  # NaN (behind the camera): not needed
    else:
        need = np.ones(len(pts), bool)
    if need.any():
        hit = frame.cast(pose, K, pts[need], shade=False)
        inst[need], depth[need] = hit["instance"], hit["depth"]
    hit = {"instance": inst, "depth": depth}
    for (oid, b), g, sh, a0, a1 in zip(cands, grids, shapes, off[:-1], off[1:], strict=False):
        own = hit["instance"][a0:a1] == oid
        fx, fy = (b[2] - b[0]) / sh[0], (b[3] - b[1]) / sh[1]
        area = own.sum() * fx * fy
        if area < min_area:
            continue
        z = float(np.median(hit["depth"][a0:a1][own]))
        if z > cfg.max_range:
            continue
        p = g[own]
        box = np.array([p[:, 0].min() - fx / 2, p[:, 1].min() - fy / 2, p[:, 0].max() + fx / 2,
                        p[:, 1].max() + fy / 2])
        uv = project(objects[oid].corners, pose, K)
        if np.isfinite(uv).all():
            lo = np.clip(uv.min(0), 0, [W, H])
            hi = np.clip(uv.max(0), 0, [W, H])
            if area / max((hi - lo).prod(), 1.0) < cfg.min_visible:
                continue  # mostly occluded
        if rng.random() < cfg.miss_rate:
            continue
        size = np.array([box[2] - box[0], box[3] - box[1]] * 2)
        box = np.clip(box + rng.normal(0, cfg.box_jitter, 4) * size, 0, [W, H, W, H])
        if box[2] - box[0] < 2 or box[3] - box[1] < 2:
            continue
        dets.append(Detection(oid, objects[oid].label, box, z, float(area)))
    return dets


def observe_detections(frame: Frame, clean_pose: np.ndarray, dets: list[Detection],
                       cfg: SensorConfig, rng: np.random.Generator,
                       meta: dict | None = None) -> Observation:
    """The observation of ``dets``. Each box is cast at the camera's own pixel pitch (at most
    ``supersample`` x 48 rays a side), and resized to the 48x48 crop as a detector pipeline resizes
    a crop of the full image: a small box is up-sampled from its few pixels, a large one averaged.
    It gives nearly the crop a full image would (tested), with no more rays than it has pixels."""
    K = cfg.camera.intrinsics
    feats = np.zeros((len(dets), 900), np.float32)
    zs = np.array([d.z for d in dets], np.float64)
    shapes = [crop_shape(d.box, CROP * cfg.supersample) for d in dets]
    if dets:
        grids = [pixel_grid(*d.box, *sh) for d, sh in zip(dets, shapes, strict=True)]
        hit = frame.cast(clean_pose, K, np.concatenate(grids), luma=LUMA)
        off = np.cumsum([0] + [len(g) for g in grids])
        g = hit["grey"]
        g = np.clip(g + rng.normal(0, cfg.image_noise, g.shape).astype(np.float32), 0, 1)
        crops = np.empty((len(dets), CROP, CROP))
        for i, (d, (nx, ny)) in enumerate(zip(dets, shapes, strict=True)):
            a0, a1 = off[i], off[i + 1]
            crops[i] = resize_bilinear(g[a0:a1].reshape(ny, nx), CROP, CROP)
            own = hit["instance"][a0:a1] == d.oid
            if own.any():
                zs[i] = float(np.median(hit["depth"][a0:a1][own]))
        feats = hog48(crops)
    noisy = gnss.noisy_pose(clean_pose, rng, cfg.gnss_xy, cfg.gnss_yaw_deg)
    pix = np.array([((d.box[0] + d.box[2]) / 2, (d.box[1] + d.box[3]) / 2)
                    for d in dets]).reshape(-1, 2)
    obs = assemble(feats, pix, zs, [d.label for d in dets], K, noisy,
                   ids=np.array([d.oid for d in dets], np.int64), clean_pose=clean_pose,
                   depth_noise=cfg.depth_noise, rng=rng, meta=meta)
    obs.meta["boxes"] = np.array([d.box for d in dets]).reshape(-1, 4)
    return obs


def add_boxes(obs: Observation, objects: dict[int, ObjectInfo], clean_pose: np.ndarray,
              cfg: SensorConfig, rng: np.random.Generator) -> None:
    """Give ``obs`` each detection's 3D box as a detector would: the object's true size and
    heading, in the camera frame (yaw about +y, down: the length axis is (cos, 0, -sin)), with
    ``cfg``'s yaw and size noise."""
    true = np.array([objects[int(i)].box for i in obs.object_id], np.float64).reshape(-1, 4)
    axis = np.column_stack([np.cos(true[:, 3]), np.sin(true[:, 3]), np.zeros(len(true))])
    cam = axis @ clean_pose[:3, :3]  # world -> camera (the pose's rotation is orthogonal)
    yaw = np.arctan2(-cam[:, 2], cam[:, 0])
    yaw = yaw + np.radians(cfg.box_yaw_noise_deg) * rng.normal(size=len(yaw))
    size = true[:, :3] * np.exp(cfg.box_size_noise * rng.normal(size=(len(yaw), 3)))
    obs.box_size = size.astype(np.float32)
    obs.box_yaw = np.angle(np.exp(1j * yaw)).astype(np.float32)  # wrapped to (-pi, pi]
