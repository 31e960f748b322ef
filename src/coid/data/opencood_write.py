"""Write pairs in OpenCOOD's (OPV2V's) on-disk form, the layout ``coid import-opencood`` reads.

One scenario folder per run, one ``<cav_id>/`` folder per agent, one ``<timestamp>.yaml`` per
frame (5 digits). Poses are CARLA's (``[x, y, z, roll, yaw, pitch]``, degrees, left-handed world:
coid's right-handed world mirrored in y, see ``v2x_frames``). ``lidar_pose`` is the sensor's true
pose turned to the LiDAR axes; ``true_ego_pos`` is the same pose on the ground (z = 0) and
``predicted_ego_pos`` carries the observation's GNSS error, so that the importer's
``T(predicted) T(true)^-1 T(lidar)`` is the measured sensor pose again. Each detected object goes
under ``vehicles`` (persons too) with an ``obj_type`` class name, as V2V4Real has one, at its
detected position (``location``, ``center`` zero) with its box (``extent`` the half size,
``angle`` [roll, yaw, pitch]); an observation without boxes gets the class's typical size and
yaw 0, and the file says so (``coid_boxes: typical``). Floats are Python floats (float64 repr).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from coid.data.types import DataError, Pair
from coid.data.v2x_frames import TYPE_OF_COCO, apply, carla_pose, lidar_pose_of, mirrored

# length, width, height (m) of a class where the observation has no box
TYPICAL_SIZE = {0: (0.6, 0.6, 1.8), 2: (4.5, 1.9, 1.6), 3: (2.1, 0.8, 1.6), 5: (11.0, 2.5, 3.1),
                7: (7.5, 2.5, 3.6), -1: (4.5, 1.9, 1.6)}


def _floats(v) -> list[float]:
    return [float(x) for x in np.asarray(v, np.float64).ravel()]


def _box_axes(obs, i: int) -> np.ndarray:
    """The length axis of box i in the observation's sensor frame."""
    yaw = float(obs.box_yaw[i])
    if getattr(obs, "frame", "camera") == "lidar":
        return np.array([np.cos(yaw), np.sin(yaw), 0.0])
    return np.array([np.cos(yaw), 0.0, -np.sin(yaw)])  # camera: about +y (down)


def _sensor_to_lidar(obs, T: np.ndarray) -> np.ndarray:
    """A sensor-to-world pose of ``obs``'s frame as a right-handed LiDAR-to-world pose."""
    return T.copy() if getattr(obs, "frame", "camera") == "lidar" else lidar_pose_of(T)


def frame_body(obs) -> dict:
    """The yaml body of one observation (needs its clean pose, GNSS pose and object ids)."""
    if obs.clean_pose is None or obs.gnss_pose is None or obs.object_id is None:
        raise DataError("writing OpenCOOD needs each observation's clean pose, GNSS pose and "
                        "object ids (simulated data)")
    clean = _sensor_to_lidar(obs, np.asarray(obs.clean_pose, np.float64))
    noisy = _sensor_to_lidar(obs, np.asarray(obs.gnss_pose, np.float64))
    lidar = mirrored(clean)  # CARLA's
    ego = lidar.copy()
    ego[2, 3] = 0.0
    predicted = mirrored(noisy @ np.linalg.inv(clean)) @ ego
    world = apply(np.asarray(obs.clean_pose, np.float64), np.asarray(obs.pos, np.float64))
    boxes = getattr(obs, "box_size", None) is not None and getattr(obs, "box_yaw", None) is not None
    labels = obs.labels_or_zeros() if obs.label is not None else np.full(len(obs), -1)
    vehicles = {}
    for i in range(len(obs)):
        label = int(labels[i])
        if boxes:
            size = np.asarray(obs.box_size[i], np.float64)
            axis = np.asarray(obs.clean_pose, np.float64)[:3, :3] @ _box_axes(obs, i)
            yaw = -np.degrees(np.arctan2(axis[1], axis[0]))  # mirrored: CARLA's yaw
        else:
            size, yaw = np.array(TYPICAL_SIZE.get(label, TYPICAL_SIZE[-1])), 0.0
        loc = world[i] * (1.0, -1.0, 1.0)
        vehicles[int(obs.object_id[i])] = {
            "location": _floats(loc), "center": [0.0, 0.0, 0.0], "extent": _floats(size / 2),
            "angle": [0.0, float(yaw), 0.0], "obj_type": TYPE_OF_COCO.get(label, "Unknown")}
    body = {"lidar_pose": carla_pose(lidar), "true_ego_pos": carla_pose(ego),
            "predicted_ego_pos": carla_pose(predicted), "ego_speed": 0.0, "vehicles": vehicles}
    if not boxes:
        body["coid_boxes"] = "typical"
    return body


def write_opencood(pairs: list[Pair], root: str | Path) -> dict:
    """Write ``pairs`` under ``root/<run>/<cav_id>/<frame>.yaml``; returns counts. An agent is
    ``meta['cav']`` where the observation names one (the simulator's vehicle), else one new
    agent per side of each pair; agents are numbered 1, 2, ... per run in order of appearance,
    so that side a of a pair (the first to appear) keeps the smaller id."""
    import yaml

    root = Path(root)
    agents: dict[str, dict[str, int]] = {}
    written = 0
    for k, pair in enumerate(pairs):
        if not str(pair.frame).isdigit():
            raise DataError(f"pair {pair.pair_id}: frame {pair.frame!r} is not a timestamp")
        ts = f"{int(pair.frame):05d}"
        ids = agents.setdefault(pair.run, {})
        for side, obs in (("a", pair.a), ("b", pair.b)):
            key = str(obs.meta.get("cav", f"{k}{side}"))
            cav = ids.setdefault(key, len(ids) + 1)
            folder = root / pair.run / str(cav)
            folder.mkdir(parents=True, exist_ok=True)
            path = folder / f"{ts}.yaml"
            tmp = path.with_name(path.name + ".partial")
            tmp.write_text(yaml.safe_dump(frame_body(obs), sort_keys=False))
            tmp.replace(path)
            written += 1
    return {"scenarios": len(agents), "agents": sum(len(v) for v in agents.values()),
            "frame_files": written}



