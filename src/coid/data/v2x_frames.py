"""Frames and poses shared by the V2X importers and the OpenCOOD writer, and the pair arrays they
build.

- CARLA's world (OPV2V, V2XSet) is left-handed: x forward, y right, z up. OpenCOOD turns a pose
  ``[x, y, z, roll, yaw, pitch]`` (metres, degrees) into a 4x4 with ``x_to_world``
  (DerrickXuNu/OpenCOOD, opencood/utils/transformation_utils.py); ``carla_matrix`` builds the same
  matrix. coid mirrors CARLA's y axis (``FLIP``) so that every world and sensor frame it stores is
  right-handed: a matrix ``T`` of CARLA's becomes ``FLIP @ T @ FLIP``, a yaw changes sign.
- A LiDAR frame, once right-handed, is x forward, y left, z up: the observations' ``lidar``
  frame, in which the importers store positions, boxes and poses. A camera-frame observation
  (x right, y down, z forward) relates to it by ``p_camera = LIDAR_TO_CAMERA @ p_lidar``, a
  proper rotation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

FLIP = np.diag([1.0, -1.0, 1.0, 1.0])
LIDAR_TO_CAMERA = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])

# COCO ids of the class names the formats use (lower case); anything else is -1, no class
COCO_OF_TYPE = {"car": 2, "van": 2, "suv": 2, "truck": 7, "bus": 5, "motorcycle": 3,
                "motorcyclist": 3, "cyclist": 3, "bicycle": 3, "tricyclist": 3,
                "pedestrian": 0, "person": 0, "barrowlist": 0}
TYPE_OF_COCO = {0: "Pedestrian", 2: "Car", 3: "Motorcycle", 5: "Bus", 7: "Truck"}


def coco_of(name) -> int:
    return COCO_OF_TYPE.get(str(name).strip().lower(), -1)


def carla_matrix(pose) -> np.ndarray:
    """[4, 4] of a CARLA pose ``[x, y, z, roll, yaw, pitch]`` (degrees), as OpenCOOD's
    ``x_to_world`` composes it."""
    x, y, z, roll, yaw, pitch = (float(v) for v in pose)
    cy, sy = np.cos(np.radians(yaw)), np.sin(np.radians(yaw))
    cr, sr = np.cos(np.radians(roll)), np.sin(np.radians(roll))
    cp, sp = np.cos(np.radians(pitch)), np.sin(np.radians(pitch))
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    T[:3, :3] = [[cp * cy, cy * sp * sr - sy * cr, -cy * sp * cr - sy * sr],
                 [sy * cp, sy * sp * sr + cy * cr, -sy * sp * cr + cy * sr],
                 [sp, -cp * sr, cp * cr]]
    return T


def carla_pose(T: np.ndarray) -> list[float]:
    """The pose ``[x, y, z, roll, yaw, pitch]`` (degrees) whose ``carla_matrix`` is ``T``."""
    R = T[:3, :3]
    pitch = np.degrees(np.arcsin(np.clip(R[2, 0], -1.0, 1.0)))
    yaw = np.degrees(np.arctan2(R[1, 0], R[0, 0]))
    roll = np.degrees(np.arctan2(-R[2, 1], R[2, 2]))
    return [float(T[0, 3]), float(T[1, 3]), float(T[2, 3]), float(roll), float(yaw), float(pitch)]


def mirrored(T: np.ndarray) -> np.ndarray:
    """A transform between CARLA's left-handed frames as one between their right-handed mirrors
    (and back: it is its own inverse)."""
    return FLIP @ T @ FLIP


def apply(T: np.ndarray, p: np.ndarray) -> np.ndarray:
    return p @ T[:3, :3].T + T[:3, 3]


def lidar_pose_of(camera_to_world: np.ndarray) -> np.ndarray:
    """The LiDAR-axes pose (x forward, y left, z up) of a camera-to-world pose."""
    T = np.array(camera_to_world, np.float64, copy=True)
    T[:3, :3] = T[:3, :3] @ LIDAR_TO_CAMERA
    return T


def yaw_noise_pose(T: np.ndarray, rng: np.random.Generator, sigma_xy: float,
                   sigma_yaw_deg: float) -> np.ndarray:
    """``T`` with GNSS-like noise: N(0, sigma_xy) on world x and y, N(0, sigma_yaw) about the
    vertical through the sensor (the simulator's model)."""
    dx, dy = rng.normal(0, sigma_xy, 2)
    a = np.radians(rng.normal(0, sigma_yaw_deg))
    rz = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    out = np.array(T, np.float64, copy=True)
    out[:3, :3] = rz @ T[:3, :3]
    out[:3, 3] = T[:3, 3] + (dx, dy, 0.0)
    return out


@dataclass
class AgentView:
    """One agent's labelled boxes at one moment, in its right-handed LiDAR frame.

    Attributes:
        centre: [n, 3] box centres (x forward, y left, z up), metres.
        size: [n, 3] full length, width, height, metres.
        yaw: [n] headings in the LiDAR frame, rad.
        label: [n] COCO ids (-1: none).
        ids: [n] identities, shared across agents where the format links them.
        pose: [4, 4] LiDAR-to-world as measured (GNSS).
        clean_pose: [4, 4] the true LiDAR-to-world.
        agent: the agent's id in the format (its folder name).
        measured_boxes: False where the sizes and yaws are placeholders (a file coid wrote from
            observations without boxes): then no graph of the pair set gets boxes.
    """

    centre: np.ndarray
    size: np.ndarray
    yaw: np.ndarray
    label: np.ndarray
    ids: np.ndarray
    pose: np.ndarray
    clean_pose: np.ndarray
    agent: str
    measured_boxes: bool = True

    def __len__(self) -> int:
        return len(self.centre)


def pair_arrays(pairs: list[tuple[str, str, AgentView, AgentView]], source: str) -> dict:
    """coid's pair arrays (``npz.py``'s layout) of (run, frame, a, b) tuples."""
    views = [v for _, _, a, b in pairs for v in (a, b)]
    names = [f"{run}/{v.agent}_{frame}" for run, frame, a, b in pairs for v in (a, b)]
    return _arrays(views, names, [run for run, *_ in pairs], source)


def scene_arrays(scenes: list[tuple[str, str, list[AgentView], list[int]]], source: str) -> dict:
    """coid's arrays of (run, frame, views, agent ids) scenes, the views in agent-id order.

    Where every run is one pair of agents throughout, the two-graph pairs of ``pair_arrays``;
    otherwise (a scene of more agents, or a run whose pair changes) npz's scene layout, as
    ``coid simulate --agents N`` writes it: each view stored once, with ``scene_id`` and
    ``agent_id``, and every unordered agent pair of a scene, the lower id as a, so that a track
    (run and agent pair) follows one pair of agents. Scenes of one agent are dropped."""
    scenes = [s for s in scenes if len(s[2]) >= 2]
    pairs_of_run = {(run, tuple(ids)) for run, _, _, ids in scenes}
    if len(pairs_of_run) == len({run for run, *_ in pairs_of_run}) and \
            all(len(views) == 2 for _, _, views, _ in scenes):
        return pair_arrays([(run, frame, *views) for run, frame, views, _ in scenes], source)
    views = [v for _, _, vs, _ in scenes for v in vs]
    names = [f"{run}/{v.agent}_{frame}" for run, frame, vs, _ in scenes for v in vs]
    runs = [run for run, _, vs, _ in scenes for _ in range(len(vs) * (len(vs) - 1) // 2)]
    out = _arrays(views, names, runs, source)
    out["scene_id"] = np.repeat(np.arange(len(scenes), dtype=np.int64),
                                [len(vs) for _, _, vs, _ in scenes])
    out["agent_id"] = np.concatenate([ids for *_, ids in scenes]).astype(np.int64)
    return out


def _arrays(views: list[AgentView], names: list[str], pair_run: list[str], source: str) -> dict:
    sizes = [len(v) for v in views]

    def cat(f, width, dtype):
        rows = [f(v) for v in views]
        return np.concatenate(rows).astype(dtype) if rows else np.zeros((0, width), dtype)

    out = {"graph_ptr": np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64),
           "pos": cat(lambda v: v.centre, 3, np.float32),
           "frame": np.array(["lidar"] * len(views)),
           "pos_world": cat(lambda v: apply(v.pose, v.centre), 3, np.float32),
           "pos_world_clean": cat(lambda v: apply(v.clean_pose, v.centre), 3, np.float32),
           "label": np.concatenate([v.label for v in views]).astype(np.int16),
           "actor_id": np.concatenate([v.ids for v in views]).astype(np.int64),
           "gnss_pose": np.stack([v.pose for v in views]).astype(np.float64),
           "clean_pose": np.stack([v.clean_pose for v in views]).astype(np.float64),
           # run/agent_frame: Pair.frame is what follows the last "/" and its first "_"
           "graph_name": np.array(names),
           "pair_id": np.arange(len(pair_run), dtype=np.int64),
           "pair_run": np.array(pair_run),
           "source": np.array(source)}
    if all(v.measured_boxes for v in views):
        out["box_size"] = cat(lambda v: v.size, 3, np.float32)
        out["box_yaw"] = np.concatenate([v.yaw for v in views]).astype(np.float32)
    return out
