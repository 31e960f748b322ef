"""A LiDAR sees all round: the visibility cues (views.in_view, unexplained_in_view, the
pose cues, coid-nognss's visibility re-ranking, the view gate and the view_out feature) take a
360° field of view for a ``lidar`` observation, and the cameras' ``fov_deg`` for a ``camera``
one."""

import numpy as np

from coid.data.types import Observation, Pair
from coid.matchers.coid import DEFAULTS, CoidNoGnssMatcher
from coid.matchers.pose_cues import hypothesis_cues
from coid.matchers.views import in_view, unexplained_in_view, view_fovs


def _obs(bev, frame):
    """Objects at bird's-eye ``bev`` [n, 2] (u right, v forward), 1.5 m below the sensor."""
    bev = np.asarray(bev, np.float64)
    h = np.full(len(bev), -1.5)
    pos = (np.stack([bev[:, 0], -h, bev[:, 1]], 1) if frame == "camera"
           else np.stack([bev[:, 1], -bev[:, 0], h], 1))
    return Observation(np.zeros((len(bev), 0), np.float32), pos.astype(np.float32),
                       label=np.full(len(bev), 2, np.int16), frame=frame)


# b faces a, 30 m ahead of it: a's point p is R (p - (0, 30)) in b's frame, R a half turn
FLIP = -np.eye(2)
T = -FLIP @ np.array([0.0, 30.0])
A = np.array([[0.0, 10.0], [4.0, 14.0], [-3.0, 18.0], [0.0, 35.0]])  # the last: 5 m behind b
B = A[:3] @ FLIP.T + T  # b detected the three, not the one behind it


def test_in_view_all_round_within_range():
    p = np.array([[0.0, 10.0], [0.0, -10.0], [40.0, 0.0]])
    assert in_view(p, 120.0, 30.0).tolist() == [True, False, False]
    assert in_view(p, 360.0, 30.0).tolist() == [True, True, False]


def test_a_lone_object_behind_a_lidar_counts_against_the_pose():
    allowed = np.ones((4, 3), bool)
    np.testing.assert_allclose(A[:3] @ FLIP.T + T, B)
    for frame, lone in (("camera", 0), ("lidar", 1)):
        pair = Pair(_obs(A, "camera"), _obs(B, frame))
        fovs = view_fovs(pair, 120.0)
        assert fovs == (120.0, 360.0 if frame == "lidar" else 120.0)
        assert unexplained_in_view(A, B, allowed, FLIP, T, 1.0, fovs, 30.0) == lone
        cues = hypothesis_cues(pair, A, B, allowed, [(FLIP, T, 3)], DEFAULTS)
        assert cues["lone_in_view"][0] == lone, frame
        # a's camera lies in b's view whichever b's sensor; b's lies in a's
        assert cues["veh_in_view"][0] == 2


def test_the_visibility_re_ranking_reads_each_sensor_s_field_of_view(monkeypatch):
    import coid.matchers.coid as coid_matcher

    seen = []

    def spy(a, b, allowed, r, t, inlier, fov_deg, max_range):
        seen.append(fov_deg)
        return unexplained_in_view(a, b, allowed, r, t, inlier, fov_deg, max_range)

    monkeypatch.setattr(coid_matcher, "unexplained_in_view", spy)
    m = CoidNoGnssMatcher(hypotheses=4, rerank="visibility")
    for frame, want in (("camera", (120.0, 120.0)), ("lidar", (120.0, 360.0))):
        seen.clear()
        pair = Pair(_obs(A, "camera"), _obs(B, frame))
        poses, _ = m.ranked_poses(A, B, np.ones((4, 3), bool), None, None, pair)
        assert len(poses) > 1 and seen and all(tuple(f) == want for f in seen), (frame, seen)
        # the true pose still leads: its one unexplained object weighs less than its support
        np.testing.assert_allclose(poses[0][0], FLIP, atol=1e-6)


def test_the_view_gate_and_view_out_read_each_sensor_s_field_of_view():
    # three objects 5-10 m behind b (a sees them ahead, beyond b): outside a camera b's view,
    # inside a LiDAR b's
    behind = np.array([[0.0, 35.0], [3.0, 38.0], [-2.0, 40.0]])
    b_pts = behind @ FLIP.T + T
    fovs = {"camera": 0, "lidar": 3}
    for frame, kept in fovs.items():
        oa, ob = _obs(behind, "camera"), _obs(b_pts, frame)
        oa.object_id = ob.object_id = np.arange(3)
        pair = Pair(oa, ob)
        plain = CoidNoGnssMatcher(pose="truth")
        gated = CoidNoGnssMatcher(pose="truth", view_gate=True)
        p, p_gated = plain.prepare(pair)[0], gated.prepare(pair)[0]
        assert (np.diag(p_gated) > 0).sum() == kept and (np.diag(p) > 0).all(), frame
        view = plain.features(pair, behind, b_pts, FLIP, T, 3, None, None, ("view_out",))
        assert (view[..., 0].diagonal() <= 0).all() == (frame == "lidar"), frame
