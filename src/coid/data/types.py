"""The shared types: one vehicle's observation, a pair of them, and their ground truth.

Frames (the CAD convention, kept for every origin):
- camera frame: x right, y down, z forward, metres; the bird's-eye plane is camera x-z;
- world frame: the map, x-y horizontal, z up, metres, reached through the vehicle's GNSS pose
  (which carries the GNSS noise); CAD's world is left-handed, so the camera-to-world rotation may
  have determinant -1.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

# COCO class ids as YOLOv5 gives them, the ones CAD uses.
CLASS_NAMES = {0: "person", 2: "car", 3: "motorcycle", 5: "bus", 7: "truck"}

FEATURE_DIM = 900  # HOG: 48x48 crop, 8x8 cells, 2x2 blocks, 9 orientations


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

    def __len__(self) -> int:
        return int(self.pos.shape[0])

    @property
    def bev(self) -> np.ndarray:
        """[n, 2] camera-frame bird's-eye positions (x right, z forward)."""
        return self.pos[:, [0, 2]]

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
