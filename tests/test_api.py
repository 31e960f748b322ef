"""coid.match and `coid match`: the integrator's call, its JSON and its refusals."""

from __future__ import annotations

import json

import pytest
from tiny_pairs import tiny_pair

import coid
from coid.cli import main
from coid.data.types import DataError


def as_json(obs, world=True) -> dict:
    d = {"features": obs.features.astype(float).tolist(), "pos": obs.pos.tolist(),
         "label": obs.label.tolist()}
    if world:
        d["pos_world"] = obs.pos_world.tolist()
    return d


def test_match_returns_matches_and_non_covisible():
    p = tiny_pair(1)
    out = coid.match(as_json(p.a), as_json(p.b))
    assert out["method"] == "gnss-consensus"
    got = {(m["a"], m["b"]) for m in out["matches"]}
    assert {tuple(r) for r in p.ground_truth()} <= got  # one-side objects may lie close by
    assert all(0 <= m["confidence"] <= 1 for m in out["matches"])
    assert set(out["non_covisible_b"]) == set(range(len(p.b))) - {j for _, j in got}


def test_without_world_positions():
    p = tiny_pair(2)
    out = coid.match(as_json(p.a, False), as_json(p.b, False))
    assert out["method"] == "geometric-nognss"
    with pytest.raises(DataError, match="world positions"):
        coid.match(as_json(p.a, False), as_json(p.b, False), method="gnss")


@pytest.mark.parametrize("bad, msg", [
    ({"pos": [[1, 2]]}, "expected \\[n, 3\\]"),
    ({"features": [[0.0] * 900], "pos": [[1, 2, 3], [4, 5, 6]]}, "rows"),
    ({"pos": [[1, 2, float("nan")]]}, "NaN"),
    ({"position": [[1, 2, 3]]}, "unknown keys"),
    ([1, 2], "JSON object"),
])
def test_malformed_observations_are_rejected(bad, msg):
    with pytest.raises(DataError, match=msg):
        coid.observation_from_dict(bad)


def test_match_command(tmp_path, capsys):
    p = tiny_pair(3)
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    a.write_text(json.dumps(as_json(p.a)))
    b.write_text(json.dumps(as_json(p.b)))
    assert main(["match", str(a), str(b), "--method", "gnss"]) == 0
    out = json.loads(capsys.readouterr().out)
    got = {(m["a"], m["b"]) for m in out["matches"]}
    assert {tuple(int(v) for v in r) for r in p.ground_truth()} <= got
    b.write_text("{not json")
    assert main(["match", str(a), str(b)]) == 2
    assert "not JSON" in capsys.readouterr().err


def test_relative_pose_is_returned_and_a_prior_pose_is_taken():
    from conftest import make_pair

    pair = make_pair(seed=2, yaw_b=30.0, t_b=(3.0, 4.0))
    a, b = as_json(pair.a), as_json(pair.b)
    out = coid.match(a, b, method="coid-nognss")
    pose = out["relative_pose"]
    assert ((pose["yaw_deg"] + 30) + 180) % 360 - 180 == pytest.approx(0, abs=2)
    again = coid.match(a, b, method="coid-nognss", prior_pose=pose)
    assert again["relative_pose"]["yaw_deg"] == pytest.approx(pose["yaw_deg"], abs=0.5)
    with pytest.raises(DataError, match="prior_pose"):
        coid.match(a, b, method="gnss", prior_pose=pose)
