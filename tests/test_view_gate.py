"""The other vehicle's expected view: bearings, and the same answer from the world frame (GNSS)
as from the cameras' own bird's-eye frames."""

import numpy as np

from coid.matchers.view_gate import bearing_deg, in_other_view, view_excess
from conftest import make_pair, rot2


def test_bearing_is_the_angle_off_the_optical_axis():
    got = bearing_deg(np.array([[0.0, 10.0], [10.0, 0.0], [-10.0, 10.0], [0.0, -5.0]]))
    assert np.allclose(got, [0.0, 90.0, 45.0, 180.0])


def test_an_object_the_pose_puts_outside_the_other_view_has_no_partner():
    a = np.array([[0.0, 10.0], [20.0, 5.0]])  # the second is 76 deg off the axis
    b = np.array([[0.2, 10.1], [-1.0, 30.0]])
    ok = in_other_view(None, a, b, np.eye(2), np.zeros(2), False, 120.0, 0.0)
    assert ok.tolist() == [[True, True], [False, False]]
    assert in_other_view(None, a, b, np.eye(2), np.zeros(2), False, 120.0, 20.0).all()
    ex = view_excess(None, a, b, np.eye(2), np.zeros(2), False, 120.0)
    assert ex.shape == (2, 2) and ex[1, 0] > 15 and ex[0, 0] == -30.0  # clipped inside


def test_world_frame_and_camera_frames_agree():
    yaw_b, t_b = 35.0, np.array([4.0, -7.0])
    pair = make_pair(n_common=6, n_only_a=4, n_only_b=4, offset=(1.5, -1.0), yaw_b=yaw_b,
                     t_b=tuple(t_b), noise=0.0)
    world = in_other_view(pair, pair.a.world_xy.astype(float), pair.b.world_xy.astype(float),
                          np.eye(2), np.array([1.5, -1.0]), True, 120.0, 0.0)
    r = rot2(yaw_b).T  # make_pair: b_bev = (a_bev - t_b) R(yaw_b)
    bev = in_other_view(pair, pair.a.bev.astype(float), pair.b.bev.astype(float), r,
                        -(r @ t_b), False, 120.0, 0.0)
    assert world.tolist() == bev.tolist()
    assert 0 < world.sum() < world.size  # the scene has objects on both sides of the edge
