"""Box cues: size and relative-yaw gates where both sides have 3D boxes; nothing changes
without them."""

import sys
from pathlib import Path

import numpy as np
import pytest
from test_boxes import sensor_pose

import coid
from coid.data.types import Pair
from coid.matchers.base import OptionError
from coid.matchers.boxcues import BoxCues
from coid.matchers.registry import get_matcher

sys.path.insert(0, str(Path(__file__).resolve().parent / "scripts"))
from boxless_outputs import METHODS, outputs  # noqa: E402

FIXTURE = np.load(Path(__file__).resolve().parent / "fixtures" / "boxless_outputs.npz")
OPTS = {"box_cues": "auto", "box_yaw_tol_deg": 30.0, "box_size_tol": 0.5}


@pytest.mark.parametrize("name", METHODS)
def test_pairs_without_boxes_get_the_answers_they_got_before_the_cues(name):
    got = outputs(name)
    for k, g in enumerate(got):
        w = FIXTURE[f"{name}/{k}"]
        if k % 2:
            np.testing.assert_array_equal(g, w)  # the matches
        else:
            np.testing.assert_allclose(g, w, rtol=1e-12, atol=1e-12)  # the scores


def view(world_boxes, frame, yaw_deg, t, keep):
    """observe_boxes of world boxes [n, 5] (x, y, length, width, world yaw) from a sensor."""
    g = sensor_pose(frame, yaw_deg, t)
    wb = world_boxes[keep]
    p = (np.column_stack([wb[:, :2], np.full(len(wb), 0.8)]) - g[:3, 3]) @ g[:3, :3]
    d = np.column_stack([np.cos(wb[:, 4]), np.sin(wb[:, 4]), np.zeros(len(wb))]) @ g[:3, :3]
    yaw = np.arctan2(d[:, 1], d[:, 0]) if frame == "lidar" else np.arctan2(-d[:, 2], d[:, 0])
    boxes = np.column_stack([p, wb[:, 2:4], np.full(len(wb), 1.6), yaw])
    return coid.observe_boxes(boxes, frame, g, labels=[2] * len(wb), object_ids=keep)


def test_yaw_is_compared_modulo_a_half_turn_and_size_per_dimension():
    car, truck = (4.5, 1.8), (8.5, 2.5)
    world = np.array([[20, 0, *car, 0.0], [30, 5, *truck, 0.0], [25, -6, 0.5, 0.4, 0.0]])
    a = view(world, "lidar", 0.0, (0, 0), [0, 1, 2])
    b_world = world.copy()
    b_world[:, 4] = [np.pi, np.pi / 2, np.pi / 2]  # the car flipped, the truck and person turned
    b = view(b_world, "camera", 0.0, (0, 0), [0, 1, 2])
    cues = BoxCues(Pair(a, b), OPTS, world=False)
    assert cues.size_ok.tolist() == [[True, False, False], [False, True, False],
                                     [False, False, True]]
    assert cues.gate().diagonal().tolist() == [True, False, True]  # the person has no heading
    world_cues = BoxCues(Pair(a, b), OPTS, world=True)
    np.testing.assert_array_equal(world_cues.gate(), cues.gate())


def square_scene():
    """Four boxes on a square's corners: positions alone fit four rotations equally; the
    headings (two along x, two across) fit one, modulo a half turn."""
    along, across = (4.5, 1.8, 0.0), (4.5, 1.8, np.pi / 2)
    world = np.array([[20, -5, *along], [30, -5, *along], [30, 5, *across], [20, 5, *across],
                      [45, 12, *along]])
    a = view(world, "lidar", 0.0, (0, 0), [0, 1, 2, 3])
    b = view(world, "camera", 70.0, (10.0, -25.0), [0, 1, 2, 3, 4])
    return Pair(a, b)


@pytest.mark.parametrize("method", ["geometric-nognss", "coid-nognss"])
def test_the_cues_settle_a_pose_that_positions_leave_open(method):
    pair = square_scene()
    truth = {tuple(p) for p in pair.ground_truth().tolist()}
    got = coid.match(pair.a, pair.b, method)
    assert {(m["a"], m["b"]) for m in got["matches"]} == truth
    off = coid.match(pair.a, pair.b, method, box_cues="off")["matches"]
    assert {(m["a"], m["b"]) for m in off} != truth  # here: a quarter turn off
    off = get_matcher(method).with_options(box_cues="off")
    stripped = Pair(*(type(o)(o.features, o.pos, o.pos_world, label=o.label, frame=o.frame,
                                object_id=o.object_id, gnss_pose=o.gnss_pose)
                      for o in (pair.a, pair.b)))
    res_off, res_stripped = (off.match(p, off.threshold_for(p)) for p in (pair, stripped))
    np.testing.assert_array_equal(res_off.scores, res_stripped.scores)


@pytest.mark.parametrize("method", ["gnss", "gnss-consensus", "coid"])
def test_with_gnss_the_headings_are_compared_in_the_world(method):
    """b's turned car sits nearer a's car than b's aligned one: the heading decides."""
    world = np.array([[20, 0, 4.5, 1.8, 0.0], [20.6, 0.4, 4.5, 1.8, 0.0],
                      [19.7, -0.2, 4.5, 1.8, np.pi / 2]])
    a = view(world, "lidar", 10.0, (0, 0), [0])
    b = view(world, "camera", -60.0, (5, 30), [2, 1])  # b's second box is a's car, aligned
    assert [(m["a"], m["b"]) for m in coid.match(a, b, method)["matches"]] == [(0, 1)]
    off = coid.match(a, b, method, box_cues="off")["matches"]
    assert [(m["a"], m["b"]) for m in off] == [(0, 0)]  # positions alone take the nearer


def test_box_cue_options_are_checked():
    with pytest.raises(OptionError, match="box_cues"):
        get_matcher("coid").with_options(box_cues="on")
    assert get_matcher("geometric-nognss").with_options(box_cues="off").options["box_cues"] == "off"
