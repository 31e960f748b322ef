"""Relative heading, encounter kind and viewpoint change of a pair, from poses or from a fit."""

import numpy as np
import pytest

from coid.data.encounter import encounter, relative_heading_deg, viewpoint_change_deg
from coid.data.npz import PairSet, from_pairs
from coid.data.stats import describe
from coid.data.types import Observation, Pair


def camera_to_world(x, y, yaw_deg, height=2.0):
    """Camera x right, y down, z forward; the camera looks along yaw on the map."""
    c, s = np.cos(np.radians(yaw_deg)), np.sin(np.radians(yaw_deg))
    pose = np.eye(4)
    pose[:3, :3] = np.array([[s, 0, c], [-c, 0, s], [0, -1, 0]])
    pose[:3, 3] = (x, y, height)
    return pose


def view(pose, world, ids, with_pose=True):
    r, t = pose[:3, :3], pose[:3, 3]
    pos = (world - t) @ r  # world -> camera
    return Observation(np.ones((len(world), 900), np.float32), pos, world.copy(),
                       object_id=np.asarray(ids), gnss_pose=pose if with_pose else None)


WORLD = np.array([[20.0, 0.0, 0.5], [25.0, 4.0, 0.8], [18.0, -6.0, 0.3], [30.0, 1.0, 1.0]])


@pytest.mark.parametrize("with_pose", [True, False])
@pytest.mark.parametrize("yaw_b,kind", [(0.0, "same arm"), (10.0, "same arm"), (90.0, "crossing"),
                                        (-120.0, "crossing"), (180.0, "opposite")])
def test_relative_heading_and_kind(yaw_b, kind, with_pose):
    a = view(camera_to_world(0, 0, 0), WORLD, [1, 2, 3, 4], with_pose)
    b = view(camera_to_world(40, 3, yaw_b), WORLD, [1, 2, 3, 4], with_pose)
    pair = Pair(a, b)
    assert relative_heading_deg(pair) == pytest.approx(abs(yaw_b), abs=1e-6)
    assert encounter(pair) == kind


def test_viewpoint_change_at_each_object():
    world = np.array([[10.0, 0.0, 0.0], [0.0, 10.0, 0.0], [5.0, 5.0, 0.0]])
    a = view(camera_to_world(0, 0, 45), world, [7, 8, 9])
    b = view(camera_to_world(20, 0, 135), world[::-1].copy(), [9, 8, 7])
    # ground truth pairs a's object i with b's; the angle is taken at a's world position
    got = dict(zip(a.object_id[Pair(a, b).ground_truth()[:, 0]].tolist(),
                   viewpoint_change_deg(Pair(a, b))))
    assert got[7] == pytest.approx(180.0)  # between the two cameras
    assert got[8] == pytest.approx(np.degrees(np.arctan2(20, 10)), abs=1e-6)
    assert got[9] == pytest.approx(np.degrees(np.arccos(-1 / np.sqrt(5))), abs=1e-6)


def test_no_pose_no_world_is_unknown():
    a = Observation(np.ones((3, 900), np.float32), np.ones((3, 3)))
    assert encounter(Pair(a, a)) == "unknown" and len(viewpoint_change_deg(Pair(a, a))) == 0


def test_info_counts_encounters():
    same = Pair(view(camera_to_world(0, 0, 0), WORLD, [1, 2, 3, 4]),
                view(camera_to_world(-5, 3, 0), WORLD, [1, 2, 3, 4]), 0, "000", "0")
    cross = Pair(view(camera_to_world(0, 0, 0), WORLD, [1, 2, 3, 4]),
                 view(camera_to_world(20, -30, 90), WORLD, [1, 2, 3, 4]), 1, "001", "0")
    info = describe(PairSet(from_pairs([same, cross, cross])))
    assert {k: v["pairs"] for k, v in info["encounters"].items()} == {"same arm": 1,
                                                                       "crossing": 2}
    assert info["encounters"]["crossing"]["covisible_per_pair_mean"] == 4
    assert 0 < info["viewpoint_change_deg"]["share_below_30"] < 1


def test_evaluate_breaks_down_by_encounter():
    from coid.eval.protocol import evaluate
    from coid.matchers.registry import get_matcher

    same = Pair(view(camera_to_world(0, 0, 0), WORLD, [1, 2, 3, 4]),
                view(camera_to_world(-5, 3, 0), WORLD[:3], [1, 2, 3]), 0, "000", "0")
    cross = Pair(view(camera_to_world(0, 0, 0), WORLD, [1, 2, 3, 4]),
                 view(camera_to_world(20, -30, 90), WORLD, [1, 2, 3, 4]), 1, "001", "0")
    summary = evaluate(get_matcher("gnss"), PairSet(from_pairs([same, cross])),
                       threshold=1.0, n_boot=0, show=False).summary
    got = summary["by_encounter"]
    assert {k: v["n_truth"] for k, v in got.items()} == {"same arm": 3, "crossing": 4}
    assert got["same arm"]["f1"] == 1.0 and got["crossing"]["f1"] == 1.0
