"""The shared types: one vehicle's observation, a pair of them, and their ground truth.

Frames: an observation's positions and boxes are in its sensor's frame, tagged ``frame``:
- ``camera`` (CAD's, the default): x right, y down, z forward, metres;
- ``lidar`` (OpenCOOD's): x forward, y left, z up, metres;
- world frame: the map, x-y horizontal, z up, metres, reached through the vehicle's GNSS pose
  (which carries the GNSS noise); CAD's world is left-handed, so the camera-to-world rotation may
  have determinant -1.

The bird's-eye plane (``Observation.bev``) has one meaning in every frame: u right, v forward,
seen from above (u x v points up). Camera: (x, z); lidar: (-y, x). So a rigid motion about the
vertical axis is a proper SE(2) rotation in the plane for either frame (and between a camera and a
lidar observation), and the matchers' field-of-view and pose conventions hold unchanged.
A box's yaw is its rotation about the frame's own vertical axis: camera, about +y (down), KITTI's
``rotation_y`` (the length axis is (cos, 0, -sin) at yaw); lidar, about +z (up), OpenCOOD's
(the length axis is (cos, sin, 0)). ``Observation.heading`` gives it in the plane.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

# COCO class ids as YOLOv5 gives them, the ones CAD uses.
CLASS_NAMES = {0: "person", 2: "car", 3: "motorcycle", 5: "bus", 7: "truck"}

FEATURE_DIM = 900  # HOG: 48x48 crop, 8x8 cells, 2x2 blocks, 9 orientations

FRAMES = ("camera", "lidar")
# Rows map sensor coordinates to (u right, v forward, up); both are proper rotations (det +1).
_TO_BEV_UP = {"camera": np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]]),
              "lidar": np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])}


def yaw_of(r: np.ndarray) -> float:
    """The heading (rad, counter-clockwise) of a rotation's first axis: [2, 2] or the x-y block
    of [3, 3]."""
    return float(np.arctan2(r[1, 0], r[0, 0]))


def bev_basis(frame: str) -> np.ndarray:
    """[3, 3] rotation from a sensor frame's coordinates to (u right, v forward, up)."""
    if frame not in _TO_BEV_UP:
        raise DataError(f"unknown frame {frame!r}, expected one of {', '.join(FRAMES)}")
    return _TO_BEV_UP[frame]


def horizontal_fov(frame: str, camera_fov_deg: float, lidar_fov_deg: float = 360.0) -> float:
    """The horizontal field of view (degrees) of a ``frame``'s sensor: a camera's
    ``camera_fov_deg``, a LiDAR's ``lidar_fov_deg`` (all round, unless the detections given in
    a LiDAR frame came from a narrower sensor)."""
    bev_basis(frame)
    return float(lidar_fov_deg) if frame == "lidar" else float(camera_fov_deg)


def bev_heading(yaw: np.ndarray, frame: str) -> np.ndarray:
    """[n] bird's-eye heading (radians from u toward v) of boxes of yaw [n] in ``frame``."""
    bev_basis(frame)
    yaw = np.asarray(yaw, np.float64)
    return -yaw if frame == "camera" else yaw + np.pi / 2


class DataError(ValueError):
    """Input data that cannot be used, with a message naming the source and the problem."""


@dataclass
class Observation:
    """One vehicle's view: n detected objects.

    Attributes:
        features: [n, d] appearance features (HOG in CAD).
        pos: [n, 3] camera-frame positions from depth (x right, y down, z forward), metres.
        pos_world: [n, 3] world positions through the vehicle's GNSS pose, or None where unknown.
        pix: [n, 2] object centres in the image, pixels, or None.
        label: [n] COCO class ids, or None.
        object_id: [n] ground-truth identities (CAD's actor ids), or None where unknown.
        gnss_pose: [4, 4] camera-to-world transform as measured (noisy), or None.
        clean_pose: [4, 4] the true camera-to-world transform, or None (simulated data only).
        pos_world_clean: [n, 3] world positions through the clean pose, or None.
        meta: free metadata: run, frame, source, image path.
        box_size: [n, 3] 3D box full sizes (length along the heading, width, height), metres,
            or None where the detector gives no boxes.
        box_yaw: [n] box yaw about the frame's vertical axis, radians, or None (see the module
            docstring; ``heading`` gives it in the bird's-eye plane).
        frame: the sensor frame of ``pos``, ``box_yaw`` and the poses: ``camera`` or ``lidar``.
    """

    features: np.ndarray
    pos: np.ndarray
    pos_world: np.ndarray | None = None
    pix: np.ndarray | None = None
    label: np.ndarray | None = None
    object_id: np.ndarray | None = None
    gnss_pose: np.ndarray | None = None
    clean_pose: np.ndarray | None = None
    pos_world_clean: np.ndarray | None = None
    meta: dict = field(default_factory=dict)
    box_size: np.ndarray | None = None
    box_yaw: np.ndarray | None = None
    frame: str = "camera"

    def __len__(self) -> int:
        return int(self.pos.shape[0])

    @property
    def bev(self) -> np.ndarray:
        """[n, 2] bird's-eye positions (u right, v forward): camera (x, z), lidar (-y, x)."""
        if self.frame == "camera":
            return self.pos[:, [0, 2]]
        return self.pos @ bev_basis(self.frame)[:2].T.astype(self.pos.dtype)

    @property
    def height(self) -> np.ndarray:
        """[n] positions along the vertical axis, up positive (camera -y, lidar z), metres."""
        return self.pos @ bev_basis(self.frame)[2].astype(self.pos.dtype)

    @property
    def has_boxes(self) -> bool:
        return self.box_size is not None and self.box_yaw is not None

    @property
    def heading(self) -> np.ndarray:
        """[n] boxes' bird's-eye headings (radians from u toward v, like ``bev``)."""
        if self.box_yaw is None:
            raise DataError("this observation has no boxes (no box_yaw)")
        return bev_heading(self.box_yaw, self.frame)

    @property
    def world_xy(self) -> np.ndarray:
        """[n, 2] world-frame horizontal positions."""
        if self.pos_world is None:
            raise DataError("this observation has no world positions (no GNSS pose)")
        return self.pos_world[:, :2]

    def labels_or_zeros(self) -> np.ndarray:
        return self.label if self.label is not None else np.zeros(len(self), np.int16)


@dataclass
class Pair:
    """Two observations of one scene, from vehicles a and b (CAD's s and t)."""

    a: Observation
    b: Observation
    pair_id: int = -1
    run: str = ""
    frame: str = ""

    def ground_truth(self) -> np.ndarray:
        """[k, 2] index pairs (i in a, j in b) of one object; needs object ids on both sides."""
        if self.a.object_id is None or self.b.object_id is None:
            raise DataError(f"pair {self.pair_id} has no object ids: no ground truth")
        return common_ids(self.a.object_id, self.b.object_id)

    def gt_matrix(self) -> np.ndarray:
        """[n, m] 0/1 ground-truth correspondence matrix Y*."""
        y = np.zeros((len(self.a), len(self.b)), np.float32)
        gt = self.ground_truth()
        y[gt[:, 0], gt[:, 1]] = 1.0
        return y


def common_ids(ids_a: np.ndarray, ids_b: np.ndarray) -> np.ndarray:
    """[k, 2] index pairs where ids_a[i] == ids_b[j]; ids are unique within a side."""
    _, ia, ib = np.intersect1d(ids_a, ids_b, assume_unique=False, return_indices=True)
    return np.stack([ia, ib], axis=1).astype(np.int64)


@dataclass
class Matches:
    """A matcher's answer for one pair.

    Attributes:
        pairs: [k, 2] one-to-one index pairs (i in a, j in b) retrieved as the same object.
        confidence: [k] in [0, 1], higher is surer.
        scores: [n, m] the score matrix behind the decision, higher is more alike.
        extra: method-specific outputs (the estimated relative pose, for example).
    """

    pairs: np.ndarray
    confidence: np.ndarray
    scores: np.ndarray
    extra: dict = field(default_factory=dict)

    @classmethod
    def empty(cls, n: int, m: int) -> Matches:
        return cls(np.zeros((0, 2), np.int64), np.zeros(0), np.zeros((n, m)))
