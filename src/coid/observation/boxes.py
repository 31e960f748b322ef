"""Any 3D detector's boxes -> ``Observation``: ``coid.observe_boxes``.

A box row is ``x, y, z, l, w, h, yaw``: the centre in the sensor's frame (metres), the full sizes
(length along the heading, width, height) and the yaw about the frame's vertical axis (radians;
``camera``: about +y, KITTI's ``rotation_y``; ``lidar``: about +z, OpenCOOD's). The object's
position is the box centre. There is no appearance: the matchers take their geometry-only
variants (``coid`` its ``coid-noapp`` weights).
"""

from __future__ import annotations

import numpy as np

from coid.data.types import CLASS_NAMES, FRAMES, DataError, Observation

# Class names of the 3D-detection datasets, mapped to the COCO ids coid knows.
LABEL_NAMES = {**{v: k for k, v in CLASS_NAMES.items()}, "pedestrian": 0, "vehicle": 2,
               "van": 2, "motorbike": 3, "unknown": -1}


def _labels(labels, n: int) -> np.ndarray:
    labels = list(labels.reshape(-1) if isinstance(labels, np.ndarray) else labels)
    if len(labels) != n:
        raise DataError(f"observe_boxes: {len(labels)} labels for {n} boxes")
    out = []
    for v in labels:
        if isinstance(v, (str, np.str_)):
            if v.lower() not in LABEL_NAMES:
                raise DataError(f"observe_boxes: unknown class name {str(v)!r}; known: "
                                f"{', '.join(sorted(LABEL_NAMES))}, or a COCO id")
            out.append(LABEL_NAMES[v.lower()])
        elif isinstance(v, (bool, np.bool_)) or float(v) != int(v):
            raise DataError(f"observe_boxes: label {v!r} is neither a class name nor a COCO id")
        elif int(v) in CLASS_NAMES or int(v) == -1:
            out.append(int(v))
        else:
            raise DataError(f"observe_boxes: class id {v} is none of coid's COCO ids "
                            f"{sorted(CLASS_NAMES)} (or -1)")
    return np.array(out, np.int16)


def observe_boxes(boxes, frame: str, gnss_pose=None, labels=None, object_ids=None
                  ) -> Observation:
    """An Observation from n 3D boxes.

    Args:
        boxes: [n, 7] ``x, y, z, l, w, h, yaw`` in the sensor frame ``frame``.
        frame: ``camera`` (x right, y down, z forward) or ``lidar`` (x forward, y left, z up).
        gnss_pose: [4, 4] sensor-to-world transform as measured (world = R p + t), or None;
            it gives ``pos_world``.
        labels: [n] COCO class ids or class names (``car``, ``pedestrian``, ...), or None.
        object_ids: [n] ground-truth identities, or None.
    """
    if frame not in FRAMES:
        raise DataError(f"observe_boxes: frame {frame!r}, expected one of {', '.join(FRAMES)}")
    b = np.asarray(boxes, np.float64)
    if b.size == 0:
        b = b.reshape(0, 7)
    if b.ndim != 2 or b.shape[1] != 7:
        raise DataError(f"observe_boxes: boxes have shape {list(b.shape)}, expected [n, 7] "
                        "(x, y, z, l, w, h, yaw)")
    if not np.isfinite(b).all():
        raise DataError("observe_boxes: boxes hold NaN or infinite values")
    if (b[:, 3:6] < 0).any():
        raise DataError("observe_boxes: negative box sizes")
    n = len(b)
    opt = {}
    if gnss_pose is not None:
        pose = np.asarray(gnss_pose, np.float64)
        if pose.shape != (4, 4) or not np.isfinite(pose).all():
            raise DataError(f"observe_boxes: gnss_pose has shape {list(pose.shape)}, "
                            "expected a finite [4, 4] sensor-to-world matrix")
        opt["gnss_pose"] = pose
        opt["pos_world"] = (b[:, :3] @ pose[:3, :3].T + pose[:3, 3]).astype(np.float32)
    if labels is not None:
        opt["label"] = _labels(labels, n)
    if object_ids is not None:
        ids = np.asarray(object_ids).astype(np.int64).reshape(-1)
        if len(ids) != n or len(np.unique(ids)) < n:
            raise DataError("observe_boxes: object_ids must be n unique ids")
        opt["object_id"] = ids
    return Observation(features=np.zeros((n, 0), np.float32), pos=b[:, :3].astype(np.float32),
                       box_size=b[:, 3:6].astype(np.float32), box_yaw=b[:, 6].astype(np.float32),
                       frame=frame, meta={"source": "observe_boxes"}, **opt)
