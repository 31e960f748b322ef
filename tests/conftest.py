"""Shared fixtures: hand-built pairs with a known answer, and the CAD data where present."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from coid.data.types import Observation, Pair

CAD_DIR = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "cad"
CAD_VAL = CAD_DIR / "cad-val.npz"


def need_cad():
    if not CAD_VAL.exists():
        pytest.skip("the CAD validation data is not present at ../shared/data/cad/ "
                    "(the authors' release is not part of this repository)")
    return CAD_VAL


def rot2(deg: float) -> np.ndarray:
    a = np.radians(deg)
    return np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])


def make_pair(n_common=6, n_only_a=3, n_only_b=2, offset=(1.5, -1.0), yaw_b=35.0,
              t_b=(4.0, -7.0), noise=0.05, seed=0, labels=None) -> Pair:
    """A pair whose truth is known: a sees objects 0..n_common-1 (same ids as b) and its own.

    World positions of b are a's shifted by ``offset`` (a rigid GNSS error); b's camera frame is
    a's rotated by ``yaw_b`` and shifted by ``t_b`` in the bird's-eye plane.
    """
    rng = np.random.default_rng(seed)
    common = rng.uniform([-25, 5], [25, 50], (n_common, 2))
    only_a = rng.uniform([-25, 5], [25, 50], (n_only_a, 2))
    only_b = rng.uniform([-25, 5], [25, 50], (n_only_b, 2))
    ids_common = np.arange(n_common)
    a_xy = np.concatenate([common, only_a])
    b_true = np.concatenate([common, only_b])
    perm = rng.permutation(len(b_true))
    b_true = b_true[perm]
    ids_a = np.concatenate([ids_common, 100 + np.arange(n_only_a)])
    ids_b = np.concatenate([ids_common, 200 + np.arange(n_only_b)])[perm]

    def obs(xy, ids, world_shift, cam_r, cam_t):
        n = len(xy)
        bev = (xy - cam_t) @ cam_r  # world -> this camera's bird's-eye frame
        pos = np.stack([bev[:, 0], np.full(n, 1.5), bev[:, 1]], 1)
        world = np.stack([xy[:, 0] + world_shift[0], xy[:, 1] + world_shift[1], np.ones(n)], 1)
        world[:, :2] += rng.normal(0, noise, (n, 2))
        lab = np.full(n, 2, np.int16) if labels is None else labels(ids)
        feats = np.abs(rng.normal(0, 1, (n, 900))).astype(np.float16)
        return Observation(features=feats, pos=pos.astype(np.float32),
                           pos_world=world.astype(np.float32), label=lab, object_id=ids)

    a = obs(a_xy, ids_a, (0.0, 0.0), np.eye(2), np.zeros(2))
    b = obs(b_true, ids_b, offset, rot2(yaw_b), np.array(t_b))
    return Pair(a, b, pair_id=seed, run=f"{seed:03d}", frame="0000")


@pytest.fixture
def pair():
    return make_pair()


@pytest.fixture(scope="module")
def tiny_npz(tmp_path_factory):
    """A 6-pair file of two runs (001: 4 pairs, 002: 2) of tiny pairs, for training tests."""
    from tiny_pairs import tiny_pair

    from coid.data.npz import from_pairs, save

    pairs = [tiny_pair(s, run="001") for s in range(4)] + [tiny_pair(10 + s, run="002")
                                                            for s in range(2)]
    path = tmp_path_factory.mktemp("data") / "tiny.npz"
    save(path, from_pairs(pairs))
    return path
