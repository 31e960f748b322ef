"""The training recipe's keys: augmentation, early stopping, simulated pairs, streamed shards."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("torch_geometric")

from test_train import config  # noqa: E402
from tiny_pairs import TINY_MODEL, tiny_pair  # noqa: E402

from coid.data.npz import from_pairs, load, save, write_manifest  # noqa: E402
from coid.data.types import DataError  # noqa: E402
from coid.matchers.registry import network_class  # noqa: E402
from coid.models.checkpoint import load_checkpoint  # noqa: E402
from coid.train.augment import AUG_DEFAULTS, augment  # noqa: E402
from coid.train.loop import merge_config, train  # noqa: E402
from coid.train.stream import TrainPairs  # noqa: E402

AUG = {"aug_rotate_deg": 30.0, "aug_gnss_xy_m": 1.2, "aug_gnss_yaw_deg": 0.2, "aug_drop": 0.3}


def shard_dir(path, pairs, per_shard):
    path.mkdir()
    names = []
    for j in range(0, len(pairs), per_shard):
        names.append(f"s{j:03d}.npz")
        save(path / names[-1], from_pairs(pairs[j:j + per_shard]))
    write_manifest(path, names)
    return path


def dists(x):
    return np.linalg.norm(x[:, None] - x[None], axis=-1)


def test_augmentation_keeps_the_problem_intact():
    pair = tiny_pair(3, n_common=8, extra_a=3, extra_b=3)
    pair.a.gnss_pose = np.eye(4)
    pair.a.gnss_pose[:3, 3] = [50.0, 0.0, 20.0]
    rot = augment(pair, {**AUG_DEFAULTS, "aug_rotate_deg": 40.0}, np.random.default_rng(1))
    for new, old in ((rot.a, pair.a), (rot.b, pair.b)):
        assert not np.allclose(new.pos, old.pos)
        np.testing.assert_allclose(new.pos[:, 1], old.pos[:, 1])  # about the vertical axis y
        np.testing.assert_allclose(dists(new.pos), dists(old.pos), atol=1e-4)
        np.testing.assert_array_equal(new.pos_world, old.pos_world)
    gnss = augment(pair, {**AUG_DEFAULTS, "aug_gnss_xy_m": 1.2, "aug_gnss_yaw_deg": 5.0},
                   np.random.default_rng(2))
    for new, old in ((gnss.a, pair.a), (gnss.b, pair.b)):
        np.testing.assert_array_equal(new.pos, old.pos)
        np.testing.assert_allclose(dists(new.pos_world), dists(old.pos_world), atol=1e-3)
        np.testing.assert_allclose(new.pos_world[:, 2], old.pos_world[:, 2], atol=1e-4)
        assert not np.allclose(new.pos_world, old.pos_world)
    # the GNSS pose moves with the positions: world = pose @ (pose^-1 @ world) still holds
    before = np.linalg.inv(pair.a.gnss_pose)[:3] @ np.c_[pair.a.pos_world, np.ones(11)].T
    after = np.linalg.inv(gnss.a.gnss_pose)[:3] @ np.c_[gnss.a.pos_world, np.ones(11)].T
    np.testing.assert_allclose(before, after, atol=1e-3)
    dropped = augment(pair, {**AUG_DEFAULTS, "aug_drop": 0.5}, np.random.default_rng(3))
    assert len(dropped.a) < len(pair.a) and len(dropped.b) < len(pair.b)
    y = dropped.gt_matrix()  # the ground truth follows the detections kept
    ia = [list(pair.a.object_id).index(i) for i in dropped.a.object_id]
    ib = [list(pair.b.object_id).index(i) for i in dropped.b.object_id]
    np.testing.assert_array_equal(y, pair.gt_matrix()[np.ix_(ia, ib)])
    np.testing.assert_array_equal(dropped.a.features, pair.a.features[ia])
    every = augment(pair, {**AUG_DEFAULTS, "aug_drop": 0.999}, np.random.default_rng(4))
    assert len(every.a) >= 1 and len(every.b) >= 1


def test_augmentation_is_redrawn_per_epoch_and_resumes_exactly(tiny_npz, tmp_path):
    cfg = merge_config(config(tiny_npz, tmp_path / "x", **AUG))
    mcfg = network_class("dmgm").Config.from_dict(cfg["model"])
    tp = TrainPairs([load(tiny_npz).select("001")], mcfg, cfg)
    keys = tp.order(0)
    e0, again, e1 = tp.batch(keys, 0), tp.batch(keys, 0), tp.batch(keys, 1)
    assert all(torch.equal(a.x_a, b.x_a) and torch.equal(a.ea_a, b.ea_a)
               for a, b in zip(e0, again))
    assert any(a.x_a.shape != b.x_a.shape or not torch.equal(a.ea_a, b.ea_a)
               for a, b in zip(e0, e1))
    over = {**AUG, "batch_size": 1, "epochs": 2, "checkpoint_minutes": 1e-9}
    full = _assert_resume_is_exact(tiny_npz, tmp_path, over, stop_after=3)
    plain = train(config(tiny_npz, tmp_path / "plain", batch_size=1, epochs=2))
    assert [r["loss"] for r in plain["history"]] != [r["loss"] for r in full["history"]]


def test_the_recipe_keys_are_checked(tiny_npz, tmp_path):
    with pytest.raises(DataError, match="aug_drop"):
        merge_config(config(tiny_npz, tmp_path, aug_drop=1.0))
    with pytest.raises(DataError, match="early_stop_patience needs dev_runs"):
        merge_config(config(tiny_npz, tmp_path, early_stop_patience=2, dev_runs=""))
    with pytest.raises(DataError, match="early_stop_patience needs dev_runs"):
        merge_config(config(tiny_npz, tmp_path, early_stop_patience=2, dev_every=2))
    with pytest.raises(DataError, match="early_stop_metric"):
        merge_config(config(tiny_npz, tmp_path, early_stop_metric="loss"))


def test_early_stopping_keeps_the_best_epoch(tiny_npz, tmp_path):
    # lr 0: the dev F1 never improves on epoch 1, so training stops after 1 + patience epochs
    run = train(config(tiny_npz, tmp_path / "flat", epochs=20, lr=0.0, early_stop_patience=2))
    assert len(run["history"]) == 3 and run["checkpoint"].endswith("best.pt")
    assert load_checkpoint(run["checkpoint"])["epoch"] == 1
    # with learning: best.pt holds the first epoch of the best dev F1, the run ends at most
    # patience epochs after it, and a resumed run that had stopped trains no further
    for metric in ("dev_f1", "dev_f1_fit"):
        out = tmp_path / metric
        over = {"epochs": 12, "early_stop_patience": 3, "lr": 3e-2, "early_stop_metric": metric}
        run = train(config(tiny_npz, out, **over))
        f1 = [r[metric] for r in run["history"]]
        assert all("dev_theta_fit" in r for r in run["history"]) == (metric != "dev_f1")
        assert all(r["dev_f1_fit"] >= r["dev_f1"] for r in run["history"] if "dev_f1_fit" in r)
        best = int(np.argmax(f1))
        assert load_checkpoint(run["checkpoint"])["epoch"] == best + 1
        assert len(f1) == 12 or len(f1) == best + 1 + 3
        again = train(config(tiny_npz, out, **over))
        assert len(again["history"]) == len(f1)
        best_w = load_checkpoint(out / "best.pt")["state_dict"]
        assert all(torch.equal(best_w[k], v) for k, v in
                   load_checkpoint(again["checkpoint"])["state_dict"].items())


def test_simulated_pairs_join_the_training_split_only(tiny_npz, tmp_path):
    sim = shard_dir(tmp_path / "sim", [tiny_pair(40 + s, run="900") for s in range(5)], 2)
    cfg = merge_config(config(tiny_npz, tmp_path / "x", extra_train_data=str(sim)))
    mcfg = network_class("dmgm").Config.from_dict(cfg["model"])
    tp = TrainPairs([load(tiny_npz).select("001"), load(sim)], mcfg, cfg)
    assert len(tp) == 4 + 5
    keys = tp.order(0)
    assert sorted(k for s, k in keys if s == 0) == [0, 1, 2, 3]
    assert sorted(k for s, k in keys if s == 1) == [0, 1, 2, 3, 4]
    run = train(config(tiny_npz, tmp_path / "with", extra_train_data=str(sim)))
    base = train(config(tiny_npz, tmp_path / "without"))
    assert [r["loss"] for r in run["history"]] != [r["loss"] for r in base["history"]]
    assert "dev_f1" in run["history"][-1]  # the dev split is still run 002 alone


def test_a_shard_directory_streams_shard_by_shard(tmp_path, monkeypatch):
    pairs = [tiny_pair(s, run="001") for s in range(7)] + [tiny_pair(20, run="002")]
    d = shard_dir(tmp_path / "shards", pairs, 2)
    cfg = merge_config(config(d, tmp_path / "x"))
    mcfg = network_class("dmgm").Config.from_dict(cfg["model"])
    tp = TrainPairs([load(d).select("001")], mcfg, cfg)
    assert tp.kept == [] and len(tp) == 7  # nothing read or built up front
    orders = [tp.order(e) for e in (0, 0, 1)]
    assert orders[0] == orders[1] and orders[0] != orders[2]
    for order in orders:
        ks = [k for _, k in order]
        assert sorted(ks) == list(range(7))
        shards = [k // 2 for k in ks]  # each shard's pairs come together, shards shuffled
        assert [s for i, s in enumerate(shards) if i == 0 or s != shards[i - 1]] \
            == list(dict.fromkeys(shards))
    built = []
    import coid.train.stream as stream

    real = stream.pair_item
    monkeypatch.setattr(stream, "pair_item", lambda p, c: built.append(p.pair_id) or real(p, c))
    items = tp.batch(orders[0][:2], 0)
    assert len(items) == 2 and len(built) == 2  # built per batch, not per set
    over = {"batch_size": 1, "epochs": 2, "checkpoint_minutes": 1e-9, "dev_runs": "002"}
    _assert_resume_is_exact(d, tmp_path, over, stop_after=4)


def test_defaults_leave_training_unchanged(tiny_npz):
    cfg = merge_config(config(tiny_npz, "unused"))
    assert all(cfg[k] == 0 for k in (*AUG_DEFAULTS, "early_stop_patience"))
    assert cfg["extra_train_data"] == ""
    mcfg = network_class("dmgm").Config.from_dict(cfg["model"])
    tp = TrainPairs([load(tiny_npz).select("001")], mcfg, cfg)
    assert tp.order(5) == [(0, int(k)) for k in
                           np.random.default_rng([cfg["seed"], 5]).permutation(4)]
    assert tp.items is not None and len(tp.items) == 4
    assert TINY_MODEL["hidden"] == cfg["model"]["hidden"]


def _assert_resume_is_exact(data, tmp_path, over: dict, stop_after: int) -> dict:
    """Training cut after ``stop_after`` batches and resumed ends with the uncut run's weights;
    the uncut run's result."""
    full = train(config(data, tmp_path / "full", **over))
    train(config(data, tmp_path / "cut", **over), stop_after_batches=stop_after)
    resumed = train(config(data, tmp_path / "cut", **over))
    a = load_checkpoint(full["checkpoint"])["state_dict"]
    b = load_checkpoint(resumed["checkpoint"])["state_dict"]
    assert all(torch.equal(a[k], b[k]) for k in a)
    return full
