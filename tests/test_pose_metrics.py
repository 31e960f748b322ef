"""RRE, RTE and success rates on hand-built pairs whose pose error is known, the summary's keys,
and ``pose-errors --by``'s groups."""

from __future__ import annotations

import json

import numpy as np
import pytest

from coid.cli import main
from coid.data.npz import from_pairs, save
from coid.eval import pose
from coid.eval.protocol import evaluate
from coid.eval.tables import to_json
from coid.matchers.registry import get_matcher
from conftest import make_pair, rot2


def bev_truth(yaw_b, t_b):
    """make_pair's true bird's-eye pose a -> b: b = (a - t_b) R(yaw_b)."""
    r = rot2(-yaw_b)
    return r, -(r @ np.asarray(t_b, float))


def as_pose(r, t, frame="bird's-eye a -> b"):
    return {"frame": frame, "yaw_deg": float(np.degrees(np.arctan2(r[1, 0], r[0, 0]))),
            "t": [float(t[0]), float(t[1])]}


def test_rre_and_rte_of_a_known_bird_eye_error():
    pair = make_pair(noise=0.0, yaw_b=35.0, t_b=(4.0, -7.0))
    r, t = bev_truth(35.0, (4.0, -7.0))
    exact = pose.pose_error(pair, as_pose(r, t))
    assert exact.rre_deg == pytest.approx(0, abs=1e-3) and exact.rte_m == pytest.approx(0, abs=1e-3)
    # 1.5 deg more yaw and a's camera (the origin) put 1.2 m off: RTE is |t_est - t_true|
    off = pose.pose_error(pair, as_pose(rot2(1.5) @ r, t + [1.2, 0.0]))
    assert off.rre_deg == pytest.approx(1.5, abs=1e-3)
    assert off.rte_m == pytest.approx(1.2, abs=1e-3)
    assert off.object_m.shape == (6,) and off.object_m.max() > 1.2  # the lever arm adds


def test_world_correction_rte_is_measured_at_a_camera_not_the_map_origin():
    pair = make_pair(noise=0.0, offset=(1.5, -1.0))
    for o in (pair.a, pair.b):  # far from the map's origin, as real world frames are
        o.pos_world[:, :2] += 5000.0
    w = "world x-y correction"
    good = pose.pose_error(pair, as_pose(np.eye(2), [1.5, -1.0], w))
    assert good.rre_deg == pytest.approx(0, abs=1e-6) and good.rte_m == pytest.approx(0, abs=1e-3)
    # a 2 deg yaw about a's camera (at 5000, 5000 here), written about the map's origin
    r = rot2(2.0)
    cam = np.array([5000.0, 5000.0])
    t = cam - r @ cam + [1.5, -1.0]
    turned = pose.pose_error(pair, as_pose(r, t, w))
    assert turned.rre_deg == pytest.approx(2.0, abs=1e-6)
    assert turned.rte_m == pytest.approx(0.0, abs=0.05)


def test_success_rates_joint_and_per_bound():
    e = [pose.PoseError(0.5, 0.5, np.zeros(3)), pose.PoseError(1.5, 0.5, np.zeros(3)),
         pose.PoseError(0.5, 2.5, np.zeros(3)), pose.PoseError(np.inf, np.inf, np.zeros(3)),
         None]
    s = pose.summary(e, n_no_pose=1, frame="bird's-eye a -> b")
    assert s["n_pairs"] == 4 and s["n_undefined"] == 1 and s["n_no_pose"] == 1
    assert s["success"]["1m_1deg"] == 0.25
    assert s["success"]["2m_2deg"] == 0.5
    assert s["success"]["3m_3deg"] == 0.75
    assert s["success"]["1m"] == 0.5 and s["success"]["3m"] == 0.75
    assert s["success"]["1deg"] == 0.5 and s["success"]["2deg"] == 0.75
    assert s["rre_deg_median"] == 1.0 and s["rte_m_median"] == 1.5  # the no-pose pair is inf


def test_truth_needs_two_correspondences_and_a_missing_pose_fails():
    pair = make_pair(n_common=1)
    assert pose.pose_error(pair, as_pose(np.eye(2), [0, 0])) is None
    assert pose.pose_error(pair, None) is None
    missing = pose.pose_error(make_pair(), None)
    assert missing.rte_m == np.inf and missing.rre_deg == np.inf


def test_evaluate_reports_pose_for_methods_that_return_one():
    pairs = [make_pair(seed=s, noise=0.05) for s in range(4)]
    s = evaluate(get_matcher("gnss-consensus"), pairs, threshold=3.0, n_boot=0,
                 show=False).summary
    p = json.loads(to_json(s))["pose"]
    assert {"rre_deg_median", "rte_m_median", "success", "n_pairs", "n_undefined",
            "n_no_pose", "frame"} <= set(p)
    assert set(p["success"]) == {"1m_1deg", "2m_2deg", "3m_3deg", "1m", "2m", "3m", "1deg",
                                 "2deg", "3deg"}
    assert p["n_pairs"] == 4 and p["frame"].startswith("world")
    assert p["rte_m_median"] < 0.2 and p["success"]["1m_1deg"] == 1.0
    plain = evaluate(get_matcher("gnss"), pairs, threshold=3.0, n_boot=0, show=False).summary
    assert "pose" not in plain


def test_pose_errors_by_groups(tmp_path, capsys):
    pairs = [make_pair(seed=s, n_common=3 + s % 3) for s in range(6)]
    for p in pairs:
        p.a.pos_world = p.b.pos_world = None
    path = tmp_path / "p.npz"
    save(path, from_pairs(pairs))
    assert main(["pose-errors", str(path), "--method", "geometric-nognss", "--by",
                 "covisible,class,range,run", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    cov = out["by"]["covisible"]
    assert set(cov) == {"3", "4", "5", "all"}
    assert [cov[k]["pairs"] for k in ("3", "4", "5", "all")] == [2, 2, 2, 6]
    assert out["by"]["class"]["car"]["objects"] == 2 * (3 + 4 + 5)
    assert sum(v["objects"] for k, v in out["by"]["range"].items() if k != "all") == 24
    assert len(out["by"]["run"]) == 7 and out["pose"]["n_pairs"] == 6
    with pytest.raises(SystemExit):
        main(["pose-errors", str(path), "--method", "geometric-nognss", "--by", "colour"])
