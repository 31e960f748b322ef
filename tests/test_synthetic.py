"""The synthetic pair generator: determinism, CAD-like statistics, consistent geometry, format."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from coid.data import npz
from coid.data.types import CLASS_NAMES, FEATURE_DIM
from coid.eval.protocol import evaluate
from coid.matchers.registry import get_matcher
from coid.sim.synthetic import SyntheticConfig, generate_pairs, hog_normalise, write_dataset

N_PAIRS, N_RUNS = 300, 12


@pytest.fixture(scope="module")
def pairs():
    return generate_pairs(N_PAIRS, seed=0, n_runs=N_RUNS)


def observations(pairs):
    return [o for p in pairs for o in (p.a, p.b)]


def test_deterministic_given_seed():
    a, b = npz.from_pairs(generate_pairs(20, seed=3)), npz.from_pairs(generate_pairs(20, seed=3))
    assert a.keys() == b.keys()
    for name in a:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    c = npz.from_pairs(generate_pairs(20, seed=4))
    assert a["x"].shape != c["x"].shape or not np.array_equal(a["x"], c["x"])


def test_runs_frames_and_ids(pairs):
    assert len(pairs) == N_PAIRS
    assert len({p.pair_id for p in pairs}) == N_PAIRS
    runs = sorted({p.run for p in pairs})
    assert len(runs) >= N_RUNS and all(len(r) == 3 and r.isdigit() for r in runs)
    for run in runs:
        frames = [p.frame for p in pairs if p.run == run]
        assert all(len(f) == 4 and f.isdigit() for f in frames)
        assert frames == sorted(set(frames))  # consecutive frames, each once
        labels: dict[int, int] = {}
        for p in pairs:
            if p.run != run:
                continue
            for o in (p.a, p.b):
                for i, lab in zip(o.object_id.tolist(), o.label.tolist(), strict=True):
                    assert labels.setdefault(i, lab) == lab  # an id is one object in its run
    for p in pairs:
        for o in (p.a, p.b):
            assert len(np.unique(o.object_id)) == len(o)


def test_statistics_in_cad_ranges(pairs):
    cfg = SyntheticConfig()
    sizes = np.array([len(o) for o in observations(pairs)])
    cov = np.array([len(p.ground_truth()) for p in pairs])
    assert sizes.min() >= 5 and sizes.max() <= 18 and 8.0 <= sizes.mean() <= 11.0
    assert cov.min() >= 3 and cov.max() <= 12 and 4.5 <= cov.mean() <= 7.0
    labels = np.concatenate([o.label for o in observations(pairs)])
    assert set(np.unique(labels).tolist()) <= set(CLASS_NAMES)
    share = {c: np.mean(labels == c) for c in CLASS_NAMES}
    assert share[2] > 0.6 and 0.03 < share[0] < 0.25
    pos = np.concatenate([o.pos for o in observations(pairs)])
    assert (pos[:, 2] > 0).all() and np.linalg.norm(pos, axis=1).max() < cfg.max_range + 5
    half_fov = np.degrees(np.arctan2(np.abs(pos[:, 0]), pos[:, 2])).max()
    assert half_fov < cfg.fov_deg / 2 + 3
    pix = np.concatenate([o.pix for o in observations(pairs)])
    assert (pix >= 0).all() and (pix[:, 0] < 1920).all() and (pix[:, 1] < 1080).all()


def test_world_positions_follow_the_poses(pairs):
    offsets, yaws, clean_err, world_err = [], [], [], []
    for o in observations(pairs[::3]):
        for pose, world in ((o.clean_pose, o.pos_world_clean), (o.gnss_pose, o.pos_world)):
            r = pose[:3, :3]
            np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-9)
            np.testing.assert_allclose(o.pos @ r.T + pose[:3, 3], world, atol=2e-3)
        offsets.append(o.gnss_pose[:2, 3] - o.clean_pose[:2, 3])
        fc, fg = o.clean_pose[:2, 2], o.gnss_pose[:2, 2]
        yaws.append(np.degrees(np.arctan2(fc[0] * fg[1] - fc[1] * fg[0], fc @ fg)))
        # the pinhole projection of the camera-frame position is the pixel, up to its noise
        f = 960 / np.tan(np.radians(60))
        proj = np.array([960.0, 540.0]) + f * o.pos[:, :2] / o.pos[:, 2:]
        inside = (proj[:, 0] > 20) & (proj[:, 0] < 1900)
        assert np.abs(proj - o.pix)[inside].max() < 15
    for p in pairs:
        gt = p.ground_truth()
        clean_err += np.linalg.norm(p.a.pos_world_clean[gt[:, 0], :2]
                                    - p.b.pos_world_clean[gt[:, 1], :2], axis=1).tolist()
        world_err += np.linalg.norm(p.a.pos_world[gt[:, 0], :2]
                                    - p.b.pos_world[gt[:, 1], :2], axis=1).tolist()
    offsets = np.array(offsets)
    # GNSS error: about 1.2 m per axis and 0.2 deg of yaw (few independent draws: loose bounds)
    assert 0.5 < offsets.std() < 2.0 and np.abs(offsets).max() < 8
    assert np.abs(yaws).max() < 1.5
    # the same object: close through the clean poses (depth noise only), farther through GNSS
    assert np.median(clean_err) < 1.2 < np.median(world_err) < 4.0


def test_features_are_hog_like(pairs):
    for o in observations(pairs)[:50]:
        assert o.features.dtype == np.float16 and o.features.shape[1] == FEATURE_DIM
        x = o.features.astype(np.float32)
        assert (x >= 0).all()
        np.testing.assert_allclose(np.linalg.norm(x, axis=1), 5.0, atol=0.01)
        np.testing.assert_allclose(np.linalg.norm(x.reshape(len(x), 25, 36), axis=2), 1.0,
                                   atol=0.01)
    rows = hog_normalise(np.random.default_rng(0).normal(size=(4, FEATURE_DIM)))
    np.testing.assert_allclose(np.linalg.norm(rows, axis=1), 5.0)


def test_ground_truth_shared(pairs):
    for p in pairs[:50]:
        gt = p.ground_truth()
        np.testing.assert_array_equal(p.a.object_id[gt[:, 0]], p.b.object_id[gt[:, 1]])
        np.testing.assert_array_equal(p.a.label[gt[:, 0]], p.b.label[gt[:, 1]])
        assert len(np.intersect1d(p.a.object_id, p.b.object_id)) == len(gt)


def test_round_trip_through_npz(pairs, tmp_path):
    arrays = npz.from_pairs(pairs[:40])
    npz.save(tmp_path / "syn.npz", arrays)
    back = npz.load(tmp_path / "syn.npz")
    assert len(back) == 40 and back.runs() == sorted({p.run for p in pairs[:40]})
    for p, q in zip(pairs[:40], back.pairs(), strict=True):
        assert (p.pair_id, p.run, p.frame) == (q.pair_id, q.run, q.frame)
        for o, r in ((p.a, q.a), (p.b, q.b)):
            np.testing.assert_array_equal(o.features, r.features)
            np.testing.assert_array_equal(o.object_id, r.object_id)
            np.testing.assert_allclose(o.pos_world, r.pos_world)
            np.testing.assert_allclose(o.gnss_pose, r.gnss_pose)
    write_dataset(tmp_path / "w.npz", 10, seed=1)
    assert len(npz.load(tmp_path / "w.npz")) == 10


def test_config_overrides_and_errors():
    short = generate_pairs(10, seed=0, max_range=45.0)
    assert max(np.linalg.norm(o.pos, axis=1).max() for o in observations(short)) < 50
    with pytest.raises(TypeError):
        generate_pairs(5, not_a_field=1)
    with pytest.raises(ValueError):
        generate_pairs(5, n_runs=6)
    assert generate_pairs(0) == []


def test_learning_free_matchers_rank_as_on_cad(pairs):
    """Geometry beats appearance; GNSS errors are nearly rigid per pair, so consensus helps."""
    data = npz.PairSet(npz.from_pairs(pairs[::3]), "synthetic")  # every run, a third the time
    runs = data.runs()
    calib, report = data.select(",".join(runs[::2])), data.select(",".join(runs[1::2]))
    f1 = {name: evaluate(get_matcher(name), report, calib, n_boot=0, show=False).summary["f1"]
          for name in ("gnss", "gnss-consensus", "geometric-nognss", "hog")}
    assert f1["hog"] < min(f1["gnss"], f1["gnss-consensus"], f1["geometric-nognss"])
    assert f1["gnss-consensus"] > f1["gnss"]
    assert f1["gnss"] > 0.7 and f1["hog"] > 0.2


def test_imports_numpy_only():
    code = ("import sys, coid.sim.synthetic; "
            "sys.exit(any(m in sys.modules for m in ('scipy', 'torch')))")
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1] / "src")}
    assert subprocess.run([sys.executable, "-c", code], env=env).returncode == 0
