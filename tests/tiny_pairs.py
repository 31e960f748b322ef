"""Tiny synthetic pairs for the DMGM tests: no dependence on the shared data."""

from __future__ import annotations

import numpy as np

from coid.data.types import Observation, Pair


def tiny_pair(seed: int, n_common: int = 5, extra_a: int = 1, extra_b: int = 2,
              run: str = "001") -> Pair:
    """Two views of ``n_common`` shared objects plus some seen by one side only.

    Vehicle b sees the shared objects in another order, shifted and slightly perturbed.
    """
    rng = np.random.default_rng(seed)
    n_all = n_common + extra_a + extra_b
    pos = np.stack([rng.uniform(-15, 15, n_all), rng.uniform(1, 2, n_all),
                    rng.uniform(5, 40, n_all)], 1)
    feat = rng.random((n_all, 900)).astype(np.float32)
    ids = np.arange(100, 100 + n_all)
    ia = np.r_[np.arange(n_common), n_common + np.arange(extra_a)]
    ib = rng.permutation(np.r_[np.arange(n_common), n_common + extra_a + np.arange(extra_b)])

    def obs(idx, shift, noise):
        p = pos[idx] + shift + noise * rng.normal(size=(len(idx), 3))
        f = np.clip(feat[idx] + noise * 0.05 * rng.normal(size=(len(idx), 900)), 0, None)
        return Observation(features=f.astype(np.float16), pos=p.astype(np.float32),
                           pos_world=(p + [50.0, 0.0, 20.0]).astype(np.float32),
                           label=np.full(len(idx), 2, np.int16), object_id=ids[idx])

    return Pair(obs(ia, 0.0, 0.0), obs(ib, np.array([1.0, 0.0, -2.0]), 0.1), seed, run,
                f"{seed:06d}")


TINY_MODEL = {"hidden": 8, "heads": 2, "r": 8, "steps": 2, "dropout": 0.0, "phi_dropout": 0.0,
              "edge_attr": "dist_norm"}
