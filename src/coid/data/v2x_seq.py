"""Import V2X-Seq's sequential perception set (V2X-Seq-SPD) into coid's pair format; refuse
DAIR-V2X-C.

What the format says (AIR-THU/DAIR-V2X-Seq, dataset/v2x-seq-spd/README.md and its example):
- ``cooperative/data_info.json``: a list of ``{vehicle_frame, infrastructure_frame,
  vehicle_sequence, infrastructure_sequence, system_error_offset: {delta_x, delta_y}}``.
- ``cooperative/label/<vehicle_frame>.json``: the cooperative objects, each with ``veh_track_id``
  and ``inf_track_id`` ("-1" where one side has none).
- ``vehicle-side/label/lidar/<frame>.json`` and ``infrastructure-side/label/virtuallidar/
  <frame>.json``: each side's objects, ``{type, track_id, 3d_dimensions: {h, w, l},
  3d_location: {x, y, z}, rotation}`` in that side's LiDAR frame.
- Calibration: ``vehicle-side/calib/lidar_to_novatel/<frame>.json`` (``transform: {rotation,
  translation}``) and ``vehicle-side/calib/novatel_to_world/<frame>.json`` (``{rotation,
  translation}``) chain the vehicle's LiDAR to the world;
  ``infrastructure-side/calib/virtuallidar_to_world/<frame>.json`` places the infrastructure's
  virtual LiDAR. Translations are 3x1 column lists.
- ``system_error_offset`` is added to the infrastructure's LiDAR-to-world translation, x and y
  (DAIR-V2X's dev-kit, ``trans_lidar_i2v``).

Undocumented, and what coid does: ``3d_location`` is the box centre and ``rotation`` its yaw about
the LiDAR's z axis, counter-clockwise (the frames are right-handed: x forward, y left, z up);
the poses are the measured ones, so ``gnss_pose`` and ``clean_pose`` are the same unless
``gnss_noise`` adds an error; objects with no track id (traffic cones) stay, with ids of their
own. Each cooperative frame is one pair: a the vehicle, b the infrastructure; a run is a vehicle
sequence. Ground truth: a vehicle object and an infrastructure object are one where a cooperative
object names both their track ids.

DAIR-V2X-C (cooperative/data_info.json with ``cooperative_label_path`` and no sequences) has fused
labels in the world frame only, with no link to either side's objects: it is refused.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from coid.data.types import DataError
from coid.data.v2x_frames import AgentView, coco_of, pair_arrays, yaw_noise_pose

DAIR_C_REFUSAL = ("DAIR-V2X-C holds only fused cooperative labels, with no link between the "
                  "vehicle's and the infrastructure's objects, so it has no ground truth for "
                  "correspondences; use V2X-Seq-SPD, whose labels carry veh_track_id and "
                  "inf_track_id")
OWN_ID0 = {"veh": 10**9, "inf": 2 * 10**9}  # ids of objects no cooperative object links


def _json(path: Path):
    if not path.exists():
        raise DataError(f"{path}: missing")
    try:
        return json.loads(path.read_text())
    except (ValueError, UnicodeDecodeError) as e:
        raise DataError(f"{path}: not JSON ({e})") from None


def _rt(body, path: Path) -> np.ndarray:
    """[4, 4] of a ``{rotation: 3x3, translation: 3x1}`` calibration."""
    try:
        T = np.eye(4)
        T[:3, :3] = np.asarray(body["rotation"], np.float64).reshape(3, 3)
        T[:3, 3] = np.asarray(body["translation"], np.float64).reshape(3)
    except (KeyError, TypeError, ValueError) as e:
        raise DataError(f"{path}: not a rotation/translation calibration ({e})") from None
    if not np.isfinite(T).all():
        raise DataError(f"{path}: calibration holds NaN or infinite values")
    return T


def _side(path: Path, links: dict, own: str, pose, clean, agent) -> AgentView:
    rows = _json(path)
    if not isinstance(rows, list):
        raise DataError(f"{path}: expected a list of labelled objects")
    centre, size, yaw, label, ids = [], [], [], [], []
    for i, o in enumerate(rows):
        try:
            loc, dim = o["3d_location"], o["3d_dimensions"]
            centre.append([float(loc["x"]), float(loc["y"]), float(loc["z"])])
            size.append([float(dim["l"]), float(dim["w"]), float(dim["h"])])
            yaw.append(float(o["rotation"]))
        except (KeyError, TypeError, ValueError) as e:
            raise DataError(f"{path}: object {i} lacks a 3D box ({type(e).__name__}: {e})") \
                from None
        label.append(coco_of(o.get("type", "")))
        track = str(o.get("track_id", "-1"))
        ids.append(links.get(track, OWN_ID0[own] + i) if track != "-1" else OWN_ID0[own] + i)
    centre = np.asarray(centre, np.float64).reshape(-1, 3)
    if not np.isfinite(centre).all():
        raise DataError(f"{path}: boxes hold NaN or infinite values")
    return AgentView(centre, np.asarray(size, np.float64).reshape(-1, 3),
                     np.asarray(yaw, np.float64), np.asarray(label, np.int16),
                     np.asarray(ids, np.int64), pose, clean, agent)


def import_v2x_seq(root, gnss_noise=(0.0, 0.0), seed: int = 0, progress=None) -> dict:
    """coid's pair arrays of every cooperative frame of a V2X-Seq-SPD folder."""
    root = Path(root)
    info_path = root / "cooperative" / "data_info.json"
    if not info_path.exists():
        raise DataError(f"{root}: not V2X-Seq-SPD (no cooperative/data_info.json)")
    info = _json(info_path)
    if not isinstance(info, list) or not info or not all(isinstance(e, dict) for e in info):
        raise DataError(f"{info_path}: expected a non-empty list of frame pairs")
    if "vehicle_sequence" not in info[0] and ("cooperative_label_path" in info[0]
                                              or "vehicle_pointcloud_path" in info[0]):
        raise DataError(f"{root}: {DAIR_C_REFUSAL}")
    veh, inf = root / "vehicle-side", root / "infrastructure-side"
    pairs = []
    for k, e in enumerate(progress(info) if progress else info):
        try:
            vf, jf, run = str(e["vehicle_frame"]), str(e["infrastructure_frame"]), \
                str(e["vehicle_sequence"])
        except KeyError as err:
            raise DataError(f"{info_path}: entry {k} lacks {err}") from None
        offset = e.get("system_error_offset") or {}
        coop = _json(root / "cooperative" / "label" / f"{vf}.json")
        if coop and not all("veh_track_id" in o and "inf_track_id" in o for o in coop):
            raise DataError(f"{root}: {DAIR_C_REFUSAL}")
        veh_links, inf_links = {}, {}
        for c, o in enumerate(coop):
            vt, it = str(o["veh_track_id"]), str(o["inf_track_id"])
            if vt != "-1" and it != "-1":
                veh_links[vt] = inf_links[it] = c + 1
        l2n = _json(veh / "calib" / "lidar_to_novatel" / f"{vf}.json")
        if not isinstance(l2n, dict) or "transform" not in l2n:
            raise DataError(f"{veh}/calib/lidar_to_novatel/{vf}.json: no 'transform'")
        n2w_path = veh / "calib" / "novatel_to_world" / f"{vf}.json"
        v_clean = _rt(_json(n2w_path), n2w_path) @ _rt(l2n["transform"], n2w_path)
        i_path = inf / "calib" / "virtuallidar_to_world" / f"{jf}.json"
        i_clean = _rt(_json(i_path), i_path)
        i_clean[0, 3] += float(offset.get("delta_x", 0.0))
        i_clean[1, 3] += float(offset.get("delta_y", 0.0))
        rng = np.random.default_rng([seed, k])
        noisy = [yaw_noise_pose(T, rng, *gnss_noise) if any(gnss_noise) else T.copy()
                 for T in (v_clean, i_clean)]
        a = _side(veh / "label" / "lidar" / f"{vf}.json", veh_links, "veh", noisy[0], v_clean,
                  "veh")
        b = _side(inf / "label" / "virtuallidar" / f"{jf}.json", inf_links, "inf", noisy[1],
                  i_clean, "inf")
        pairs.append((run, vf, a, b))
    return pair_arrays(pairs, f"v2x-seq-spd:{root.name}")
