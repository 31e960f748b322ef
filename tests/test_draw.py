"""The pair drawing of ``coid view`` and the report (eval/draw.py, plots.qualitative): 3D boxes'
bird's-eye footprints, and a LiDAR's view all round (panorama, 360° field of view)."""

from pathlib import Path

import numpy as np
import pytest

import coid
from coid.data.types import Pair
from coid.eval.draw import camera_centres, footprints, pixels

CAM_TO_LIDAR = np.array([[0.0, 0, 1], [-1, 0, 0], [0, -1, 0]])  # camera axes in lidar ones


def sensor_pose(frame, yaw_deg, xy):
    """[4, 4] sensor-to-world of a level sensor 1.6 m up at ``xy``, heading ``yaw_deg``."""
    y = np.radians(yaw_deg)
    g = np.eye(4)
    g[:3, :3] = np.array([[np.cos(y), -np.sin(y), 0], [np.sin(y), np.cos(y), 0], [0, 0, 1]])
    if frame == "camera":
        g[:3, :3] = g[:3, :3] @ CAM_TO_LIDAR
    g[:3, 3] = [xy[0], xy[1], 1.6]
    return g


def boxed(frame, g, world_xy, size=(4.0, 2.0, 1.5)):
    """An observation in ``frame`` of boxes at world ``world_xy``, their length along world x."""
    world = np.column_stack([world_xy, np.full(len(world_xy), 0.8)])
    p = (world - g[:3, 3]) @ g[:3, :3]
    d = np.array([1.0, 0, 0]) @ g[:3, :3]  # world x in this sensor's axes
    yaw = np.arctan2(d[1], d[0]) if frame == "lidar" else np.arctan2(-d[2], d[0])
    boxes = np.column_stack([p, np.tile([*size, yaw], (len(p), 1))])
    return coid.observe_boxes(boxes, frame, g, labels=[2] * len(p))


def _corner_set(quad):
    return sorted(map(tuple, np.round(quad, 6).tolist()))


@pytest.mark.parametrize("frame", ["camera", "lidar"])
def test_a_box_footprint_lies_where_the_box_is_in_the_world(frame):
    g = sensor_pose(frame, 30.0, (-3.0, 2.0))
    obs = boxed(frame, g, np.array([[10.0, 5.0], [20.0, -4.0]]))
    quads = footprints(obs, world=True)
    assert quads.shape == (2, 4, 2)
    assert _corner_set(quads[0]) == _corner_set([[8, 4], [8, 6], [12, 4], [12, 6]])
    # in the sensor's own bird's-eye plane: the same rectangle, 4 x 2 m, about the box centre
    local = footprints(obs, world=False)[1]
    np.testing.assert_allclose(local.mean(0), obs.bev[1], atol=1e-5)
    sides = np.linalg.norm(np.diff(np.vstack([local, local[:1]]), axis=0), axis=1)
    np.testing.assert_allclose(sorted(sides), [2, 2, 4, 4], atol=1e-5)


def test_no_boxes_no_footprints():
    g = sensor_pose("lidar", 0.0, (0.0, 0.0))
    obs = boxed("lidar", g, np.array([[10.0, 5.0]]))
    obs.box_size = obs.box_yaw = None
    assert footprints(obs, world=False) is None
    obs = boxed("lidar", g, np.array([[10.0, 5.0]]))
    obs.gnss_pose = None
    assert footprints(obs, world=True) is None and footprints(obs, world=False) is not None


def test_a_lidar_view_is_a_panorama_that_keeps_every_object_on_the_canvas():
    g = sensor_pose("lidar", 0.0, (0.0, 0.0))
    ahead, left, behind = [10.0, 0.0], [0.0, 10.0], [-10.0, 0.01]
    obs = boxed("lidar", g, np.array([ahead, left, behind]))
    uv = pixels(obs, 1920, 1080)
    # left is a quarter round to the left; just left of straight behind, the left edge
    np.testing.assert_allclose(uv[:, 0], [960, 480, 0], atol=2)
    assert ((uv >= 0) & (uv <= [1920, 1080])).all()
    cam = boxed("camera", sensor_pose("camera", 0.0, (0.0, 0.0)), np.array([ahead]))
    np.testing.assert_allclose(pixels(cam, 1920, 1080)[0, 0], 960, atol=1e-3)  # as before


def test_bev_plot_draws_every_box_and_a_lidar_field_of_view_all_round():
    plt = pytest.importorskip("matplotlib.pyplot")
    from matplotlib.patches import Polygon, Wedge

    from coid.eval.plots import _bev

    ga, gb = sensor_pose("lidar", 0.0, (0.0, 0.0)), sensor_pose("camera", 90.0, (15.0, -20.0))
    objects = np.array([[10.0, 5.0], [20.0, -4.0], [12.0, -9.0]])
    pair = Pair(boxed("lidar", ga, objects[:2]), boxed("camera", gb, objects[1:]))
    centres = camera_centres(pair)
    np.testing.assert_allclose(centres[0][1], [1, 0], atol=1e-9)  # a lidar looks along its x
    np.testing.assert_allclose(centres[1][1], [0, 1], atol=1e-9)  # a camera along its z
    fig, ax = plt.subplots()
    _bev(ax, pair, [(1, 0)], {(1, 0)}, [], centres)
    assert sum(isinstance(p, Polygon) and not isinstance(p, Wedge) for p in ax.patches) == 4
    spans = sorted(w.theta2 - w.theta1 for w in ax.patches if isinstance(w, Wedge))
    assert spans == pytest.approx([120.0, 360.0])
    plt.close(fig)


def test_view_draws_an_imported_lidar_pair(tmp_path):
    pytest.importorskip("matplotlib")
    pytest.importorskip("yaml")
    from coid.cli import main

    fix = Path(__file__).parent / "fixtures" / "v2x" / "opv2v"
    data = tmp_path / "opv2v.npz"
    assert main(["import-opencood", str(fix), str(data)]) == 0
    out = tmp_path / "pair.png"
    assert main(["view", str(data), "--pair", "0", "--out", str(out)]) == 0
    assert out.stat().st_size > 0
