"""End to end: SUMO traffic -> rendering -> shards; same seed same data; a kill resumes cleanly."""

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("open3d")
pytest.importorskip("libsumo")

import coid  # noqa: E402
from coid.data import npz  # noqa: E402
from coid.sim.generate import SimConfig, generate, plan  # noqa: E402

SMALL = dict(scenarios=["tee", "cross"], pairs=6, pairs_per_run=2, seed=4, warmup_s=20.0,
             sensor={"width": 320, "height": 180})

SCRIPT = """
import sys
from coid.sim.generate import SimConfig, generate
generate(SimConfig(**{cfg!r}), sys.argv[1], workers=1, progress=False)
"""


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim-ref")
    res = generate(SimConfig(**SMALL), out, workers=1, progress=False)
    assert res["complete"] and res["pairs_written"] == 6
    return out


def test_format_splits_and_frames(reference):
    ps = npz.load(reference)
    assert len(ps) == 6 and len(set(ps.array("pair_id").tolist())) == 6
    assert len(ps.runs()) == 3
    splits = {s.split for s in plan(SimConfig(**SMALL))}
    for split in splits:  # each split loads on its own, by whole runs
        assert len(npz.load(reference / split)) > 0
    for p in ps.pairs():
        for o in (p.a, p.b):
            assert len(o) >= 5 and o.features.shape[1] == 900
            # world positions are the camera positions through the stored (noisy) pose
            R, t = o.gnss_pose[:3, :3], o.gnss_pose[:3, 3]
            np.testing.assert_allclose(o.pos @ R.T + t, o.pos_world, atol=1e-3)
            Rc, tc = o.clean_pose[:3, :3], o.clean_pose[:3, 3]
            np.testing.assert_allclose(o.pos @ Rc.T + tc, o.pos_world_clean, atol=1e-3)
            assert set(np.unique(o.label)) <= {0, 2, 3, 5, 7}
        assert len(p.ground_truth()) >= 3


def test_two_agents_write_the_shards_of_before(reference, tmp_path):
    # the agents setting must not reach two-agent data: the same bytes, the same config.json
    generate(SimConfig(**SMALL, agents=2), tmp_path, workers=1, progress=False)
    shards = sorted(reference.rglob("*.npz"))
    assert shards and all((tmp_path / f.relative_to(reference)).read_bytes() == f.read_bytes()
                          for f in shards)
    assert (tmp_path / "config.json").read_bytes() == (reference / "config.json").read_bytes()
    assert not npz.load(reference).multi_agent


def test_three_agents_one_intersection(tmp_path):
    cfg = SimConfig(scenarios=["cross"], pairs=2, pairs_per_run=2, seed=4, warmup_s=20.0,
                    sensor={"width": 320, "height": 180}, agents=3, min_objects=4,
                    min_covisible=2)
    res = generate(cfg, tmp_path, workers=1, progress=False)
    assert res["scenes_written"] == 2 and res["pairs_written"] == 6
    assert res["rejected_frames_per_kept_scene"] >= 0
    ps = npz.load(tmp_path)
    assert ps.multi_agent and len(ps) == 6
    for _, _, obs, agents in ps.scenes():  # the keep rule
        assert agents.tolist() == [0, 1, 2]
        ids = [set(o.object_id.tolist()) for o in obs]
        assert min(map(len, ids)) >= 4
        for i, s in enumerate(ids):
            assert max(len(s & t) for j, t in enumerate(ids) if j != i) >= 2
        assert len({o.meta["name"] for o in obs}) == 1  # one frame


def test_boxes_follow_the_objects_heading_with_the_detector_noise(reference):
    """Each detection's box, turned into the world through the true pose, points the same way in
    both views up to the yaw noise (5 deg a side); sizes are those of the object's kind."""
    def world_yaw(o):
        r = o.clean_pose[:3, :3]
        d = np.cos(o.heading)[:, None] * r[:, 0] + np.sin(o.heading)[:, None] * r[:, 2]
        return np.arctan2(d[:, 1], d[:, 0])

    diffs = []
    for p in npz.load(reference).pairs():
        assert p.a.has_boxes and p.b.has_boxes and p.a.frame == "camera"
        assert (p.a.box_size > 0).all() and (p.a.box_size[:, 0] < 16).all()
        gt = p.ground_truth()
        diffs.append(np.angle(np.exp(1j * (world_yaw(p.a)[gt[:, 0]] - world_yaw(p.b)[gt[:, 1]]))))
        cars = (p.a.label == 2) & (p.a.box_size[:, 0] > 3)
        assert np.all(np.abs(np.log(p.a.box_size[cars, 1] / 1.8)) < 0.6)
    diffs = np.degrees(np.concatenate(diffs))
    assert np.abs(diffs).max() < 35 and 2 < diffs.std() < 12


def _arrays(directory):
    return npz.to_arrays(npz.load(directory))


def test_killed_generation_resumes_without_duplicates(reference, tmp_path):
    env = dict(os.environ, PYTHONPATH=str(Path(coid.__file__).parents[1]))
    proc = subprocess.Popen([sys.executable, "-c", SCRIPT.format(cfg=SMALL), str(tmp_path)],
                            env=env)
    shards = [tmp_path / s.relpath for s in plan(SimConfig(**SMALL))]
    t0 = time.time()
    while not shards[0].exists() and time.time() - t0 < 240 and proc.poll() is None:
        time.sleep(0.05)
    proc.kill()  # SIGKILL: no clean-up runs
    proc.wait()
    assert shards[0].exists(), "the first shard never appeared"
    # what a kill can leave: a half-written temporary file, and (from some other mishap) a
    # corrupt file under a final name; neither may survive the resume
    shards[1].parent.mkdir(parents=True, exist_ok=True)
    Path(str(shards[1]) + ".partial").write_bytes(b"PK\x03\x04 half a zip")
    if not shards[2].exists():
        shards[2].parent.mkdir(parents=True, exist_ok=True)
        shards[2].write_bytes(b"not a zip")
    first = shards[0].stat().st_mtime_ns
    res = generate(SimConfig(**SMALL), tmp_path, workers=1, progress=False)
    assert res["complete"]
    assert shards[0].stat().st_mtime_ns == first  # a finished shard is kept, not redone
    assert not list(tmp_path.rglob("*.partial"))
    got, ref = _arrays(tmp_path), _arrays(reference)
    ids = got["pair_id"]
    assert len(ids) == 6 and len(np.unique(ids)) == 6  # no duplicates
    assert set(got) == set(ref)
    for name in ref:  # the same seed gives the same data, killed or not
        if ref[name].dtype.kind in "fc":
            np.testing.assert_allclose(got[name], ref[name], atol=1e-4, err_msg=name)
        else:
            np.testing.assert_array_equal(got[name], ref[name], err_msg=name)
    # a finished dataset: running again writes nothing
    again = generate(SimConfig(**SMALL), tmp_path, workers=1, progress=False)
    assert again["shards_written"] == 0 and again["complete"]


def test_other_settings_refused(reference):
    with pytest.raises(ValueError, match="other settings"):
        generate(SimConfig(**dict(SMALL, seed=99)), reference, workers=1, progress=False)
