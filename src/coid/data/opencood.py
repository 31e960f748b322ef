"""Import the OpenCOOD family (OPV2V, V2XSet, V2V4Real) into coid's pair format, with ground truth.

What the formats say, and where:
- Layout ``<split>/<scenario>/<cav_id>/<timestamp>.yaml`` (+ ``.pcd``, camera ``.png``), one
  folder per connected agent, named by an integer id; V2XSet's infrastructure agents have negative
  ids; timestamps are 5 digits in OPV2V (``00000.yaml``), 6 in V2V4Real (``000078``); files with
  ``additional`` or ``camera_gt`` in their name are not frames (OpenCOOD's and V2V4Real's
  ``basedataset.py``); ``data_protocol.yaml`` sits in the scenario folder
  (OpenCOOD, docs/md_files/data_intro.md).
- A frame holds ``lidar_pose``, ``true_ego_pos``, ``predicted_ego_pos`` (the ego pose without and
  with GPS noise, data_intro.md) and ``vehicles: {actor id: {location, center, extent, angle}}``.
- Poses are ``[x, y, z, roll, yaw, pitch]`` in degrees in CARLA's left-handed world
  (``x_to_world``, opencood/utils/transformation_utils.py). In ``project_world_objects``
  (opencood/utils/box_utils.py) an object's pose is ``location + center`` with ``angle`` as
  [roll, yaw, pitch], and ``create_bbx`` puts its corners at ``±extent``: ``extent`` is the half
  size (x length, y width, z height), so the full size is ``2 * extent``.
- V2V4Real writes numpy-tagged yaml (its issue #5, read by ``v2x_yaml``), a 4x4 ``lidar_pose``
  (LiDAR to world: 3x3 rotation and translation, its issue #19), objects already in the CAV's
  LiDAR frame, an ``obj_type`` class name and ``ass_id``: the id shared by the two CAVs' labels
  of one object, -1 where unlinked (``generate_object_center``,
  opencood/data_utils/post_processor/base_postprocessor.py).

Undocumented, and what coid does:
- V2V4Real's frames are real sensors and taken as right-handed (not mirrored); their ``angle``
  as degrees in the CAV frame with ``center`` added unrotated, as in OPV2V.
- OPV2V and V2XSet give no class: every object is a car (2) unless it has ``obj_type``.
- ``center`` defaults to zero and ``angle`` to no rotation where absent.
- Ground truth is the actor id two agents share at one timestamp (V2V4Real: ``ass_id``); an
  unlinked V2V4Real object gets an id of its own. The labels hold what the agent's LiDAR saw at
  least one point of, not what its camera saw, and never the CAVs themselves.

World positions go through ``predicted_ego_pos`` where a frame has it:
``T_lidar_noisy = T(predicted_ego) T(true_ego)^-1 T(lidar)`` (the LiDAR keeps its mount on the
car); otherwise through the true LiDAR pose plus ``gnss_noise`` (metres per axis, degrees of yaw,
drawn per agent and frame from ``seed``). Each unordered pair of agents at a timestamp is one
pair, the smaller id as ``a``; a run is a scenario. A timestamp is a scene: where one has more
than two agents, each agent's graph is stored once, with ``scene_id`` and ``agent_id`` (the
folder's id), so tracks and joint matching tell the agents apart.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from coid.data.types import DataError, yaw_of
from coid.data.v2x_frames import (
    AgentView,
    carla_matrix,
    coco_of,
    mirrored,
    scene_arrays,
    yaw_noise_pose,
)
from coid.data.v2x_yaml import load_yaml

FRAME_FILE = re.compile(r"^(\d{5,6})\.yaml$")
UNLINKED_ID0 = 2**40  # ids of unlinked V2V4Real objects count up from here


def _agent_folders(scenario: Path) -> list[Path]:
    out = [d for d in scenario.iterdir() if d.is_dir() and re.fullmatch(r"-?\d+", d.name)]
    return sorted(out, key=lambda d: int(d.name))


def scenarios(root: Path) -> list[Path]:
    """The scenario folders under ``root`` (a dataset, a split or one scenario), in name order."""
    root = Path(root)
    if not root.is_dir():
        raise DataError(f"{root}: no such directory")

    def is_scenario(d):
        return any(FRAME_FILE.match(f.name) for a in _agent_folders(d) for f in a.iterdir())

    found = []

    def walk(d: Path):  # directories only; a scenario's own folders are not searched
        if is_scenario(d):
            found.append(d)
            return
        for sub in sorted(p for p in d.iterdir() if p.is_dir()):
            walk(sub)

    walk(root)
    if not found:
        raise DataError(f"{root}: no OpenCOOD scenario (<scenario>/<cav_id>/<timestamp>.yaml) "
                        "found under it")
    return found


def _vector(body: dict, key: str, path: Path, n: int = 6) -> np.ndarray | None:
    if key not in body or body[key] is None:
        return None
    v = np.asarray(body[key], np.float64)
    if v.shape != (n,) or not np.isfinite(v).all():
        raise DataError(f"{path}: '{key}' must be {n} finite numbers, not {body[key]!r}")
    return v


def frame_view(path: Path, agent: str, rng: np.random.Generator, gnss_noise=(0.0, 0.0),
               unlinked: list | None = None) -> tuple[AgentView, bool]:
    """One agent's frame file as an ``AgentView`` (conventions in the module docstring), and
    whether it is in V2V4Real's form (real sensors: not mirrored)."""
    body = load_yaml(path)
    if "lidar_pose" not in body:
        raise DataError(f"{path}: no 'lidar_pose': not an OpenCOOD frame file")
    lp = np.asarray(body["lidar_pose"], np.float64)
    real = lp.shape == (4, 4)  # V2V4Real: a matrix, objects in the LiDAR frame
    if real:
        lidar = lp
    elif lp.shape == (6,):
        lidar = mirrored(carla_matrix(lp))
    else:
        raise DataError(f"{path}: 'lidar_pose' has shape {lp.shape}: expected 6 or 4x4")
    if not np.isfinite(lidar).all():
        raise DataError(f"{path}: 'lidar_pose' holds NaN or infinite values")
    true_ego, predicted = _vector(body, "true_ego_pos", path), _vector(body, "predicted_ego_pos",
                                                                        path)
    if predicted is not None:
        if true_ego is None:
            raise DataError(f"{path}: 'predicted_ego_pos' without 'true_ego_pos'")
        drift = carla_matrix(predicted) @ np.linalg.inv(carla_matrix(true_ego))
        pose = (drift if real else mirrored(drift)) @ lidar
    else:
        pose = yaw_noise_pose(lidar, rng, *gnss_noise) if any(gnss_noise) else lidar.copy()
    vehicles = body.get("vehicles") or {}
    if not isinstance(vehicles, dict):
        raise DataError(f"{path}: 'vehicles' must be a mapping of actor id to box")
    to_lidar = np.linalg.inv(lidar)
    rows = []
    for key, obj in vehicles.items():
        rows.append(_box(path, key, obj, real, to_lidar, unlinked))
    if rows:
        centre, size, yaw, label, ids = (np.array(c) for c in zip(*rows))
    else:
        centre, size, yaw, label, ids = (np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0),
                                         np.zeros(0, np.int16), np.zeros(0, np.int64))
    # coid's writer marks the boxes it had to make up (observations without boxes)
    measured = body.get("coid_boxes") != "typical"
    return AgentView(centre.reshape(-1, 3), size.reshape(-1, 3), yaw, label, ids, pose, lidar,
                     agent, measured), real


def _box(path, key, obj, real, to_lidar, unlinked):
    if not isinstance(obj, dict) or "location" not in obj or "extent" not in obj:
        raise DataError(f"{path}: object {key!r} needs 'location' and 'extent'")
    try:
        loc = np.asarray(obj["location"], np.float64).reshape(3)
        centre = loc + np.asarray(obj.get("center") or (0, 0, 0), np.float64).reshape(3)
        extent = np.asarray(obj["extent"], np.float64).reshape(3)
        angle = np.asarray(obj.get("angle") or (0, 0, 0), np.float64).reshape(3)
    except (TypeError, ValueError) as e:
        raise DataError(f"{path}: object {key!r} has a malformed box ({e})") from None
    if not (np.isfinite(centre).all() and np.isfinite(extent).all() and np.isfinite(angle).all()):
        raise DataError(f"{path}: object {key!r} holds NaN or infinite values")
    box = carla_matrix([*centre, *angle])  # [roll, yaw, pitch], as OpenCOOD reads 'angle'
    in_lidar = box if real else to_lidar @ mirrored(box)
    label = coco_of(obj["obj_type"]) if "obj_type" in obj else 2
    try:
        ass = int(obj["ass_id"]) if real and obj.get("ass_id") is not None else None
        ident = ass if ass is not None else int(key)
    except (TypeError, ValueError):
        raise DataError(f"{path}: object {key!r}: actor ids and ass_id must be integers") \
            from None
    if ass == -1:
        unlinked.append(None)
        ident = UNLINKED_ID0 + len(unlinked)
    return in_lidar[:3, 3], 2 * np.abs(extent), yaw_of(in_lidar[:3, :3]), label, ident


def points_in_boxes(points: np.ndarray, view: AgentView) -> np.ndarray:
    """[n] how many of ``points`` [k, 3] (the view's LiDAR frame) lie inside each box."""
    counts = np.zeros(len(view), np.int64)
    for i in range(len(view)):
        c, s = np.cos(view.yaw[i]), np.sin(view.yaw[i])
        d = points - view.centre[i]
        local = np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], d[:, 2]], 1)
        counts[i] = int((np.abs(local) <= view.size[i] / 2).all(1).sum())
    return counts


def read_pcd(path: Path, mirror: bool) -> np.ndarray:
    """[k, 3] x, y, z of a ``.pcd`` (pypcd4, the 'v2x' extra), mirrored into coid's right-handed
    LiDAR frame for CARLA's data."""
    try:
        from pypcd4 import PointCloud
    except ImportError as e:
        from coid.data.extras import install_hint

        raise DataError(f"--min-points needs the 'v2x' extra (no module {e.name!r}): "
                        f"{install_hint('v2x')}") from None
    if not path.exists():
        raise DataError(f"{path}: missing (--min-points reads each frame's point cloud)")
    try:
        xyz = PointCloud.from_path(path).numpy(("x", "y", "z")).astype(np.float64)
    except Exception as e:  # pypcd4 raises many types on a foreign file
        raise DataError(f"{path}: not a readable .pcd ({type(e).__name__}: {e})") from None
    if mirror:
        xyz[:, 1] = -xyz[:, 1]
    return xyz


def import_opencood(root, gnss_noise=(0.0, 0.0), min_points: int | None = None, seed: int = 0,
                    progress=None) -> dict:
    """coid's arrays of every timestamp under ``root`` with two agents or more: every unordered
    agent pair; where a timestamp has more than two, each agent's graph once with ``scene_id``
    and ``agent_id`` (its folder's id), as ``v2x_frames.scene_arrays`` lays them out."""
    scenes, unlinked = [], []
    found = scenarios(Path(root))
    names = [s.name for s in found]
    for si, scen in enumerate(progress(found) if progress else found):
        run = scen.name if names.count(scen.name) == 1 else f"{scen.parent.name}.{scen.name}"
        by_time: dict[str, list[tuple[str, Path]]] = {}
        agents = _agent_folders(scen)
        for agent in agents:
            for f in sorted(agent.iterdir()):
                m = FRAME_FILE.match(f.name)
                if m:
                    by_time.setdefault(m.group(1), []).append((agent.name, f))
        for ts in sorted(by_time, key=int):
            views = []
            for ai, (agent, f) in enumerate(by_time[ts]):
                rng = np.random.default_rng([seed, si, ai, int(ts)])
                v, real = frame_view(f, agent, rng, gnss_noise, unlinked)
                if min_points:
                    pcd = read_pcd(f.with_suffix(".pcd"), mirror=not real)
                    keep = points_in_boxes(pcd, v) >= min_points
                    v = AgentView(v.centre[keep], v.size[keep], v.yaw[keep], v.label[keep],
                                  v.ids[keep], v.pose, v.clean_pose, v.agent, v.measured_boxes)
                views.append(v)
            if len(views) >= 2:
                scenes.append((run, ts, views, [int(v.agent) for v in views]))
    if not scenes:
        raise DataError(f"{root}: no timestamp has two agents: no pair to write")
    for _, _, views, _ in scenes:
        for v in views:
            if len(np.unique(v.ids)) != len(v.ids):
                raise DataError(f"{root}: agent {v.agent} repeats an object id in one frame")
    return scene_arrays(scenes, f"opencood:{Path(root).name}")
