"""Write tests/fixtures/reference_outputs.npz: every shipped network's Y on 30 synthetic pairs.

Ten pairs each of 3, 9 and 20 objects on side a (side b one fewer, as many, or one more), for
each network checkpoint installed (``models/coid_models/``). ``tests/test_reference_outputs.py``
checks that the current code gives these outputs within 1e-4, so that a speed-up that changes
the numbers is caught. Rerun it when the shipped weights change:

    PYTHONPATH=src python scripts/write_reference_outputs.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from coid.data.types import Observation, Pair

SIZES = (3, 9, 20)
PAIRS_PER_SIZE = 10
FIXTURE = Path(__file__).resolve().parents[1] / "tests" / "fixtures" / "reference_outputs.npz"


def reference_pair(n: int, k: int, seed: int) -> Pair:
    """Side a: n objects; side b: n - 1, n or n + 1 (k mod 3), at least 3. About two thirds
    of a's objects are seen by b too, shifted, reordered and slightly perturbed."""
    rng = np.random.default_rng(seed)
    m = max(3, n + k % 3 - 1)
    common = min(n, m, max(2, (2 * n) // 3))
    total = n + m - common
    pos = np.stack([rng.uniform(-20, 20, total), rng.uniform(1, 2, total),
                    rng.uniform(5, 50, total)], 1)
    feat = rng.random((total, 900))
    ia = np.arange(n)
    ib = rng.permutation(np.r_[np.arange(common), n + np.arange(m - common)])

    def obs(idx, shift, noise):
        p = pos[idx] + shift + noise * rng.normal(size=(len(idx), 3))
        f = np.clip(feat[idx] + noise * 0.05 * rng.normal(size=(len(idx), 900)), 0, None)
        return Observation(features=f.astype(np.float16), pos=p.astype(np.float32),
                           pos_world=(p + [50.0, 0.0, 20.0]).astype(np.float32),
                           label=np.full(len(idx), 2, np.int16), object_id=ia.max() + 1 + idx)

    return Pair(obs(ia, 0.0, 0.0), obs(ib, np.array([1.0, 0.0, -2.0]), 0.1), seed, "000",
                f"{seed:06d}")


def reference_pairs() -> list[Pair]:
    """The 30 pairs, in SIZES order."""
    return [reference_pair(n, k, 1000 * n + k) for n in SIZES for k in range(PAIRS_PER_SIZE)]


def network_outputs(name: str, pairs: list[Pair], **options) -> list[np.ndarray]:
    """The network's [n, m] Y of each pair, before any decision and without the authors'
    orientation swap (BDGM: Ȳ, then its [n] row uncertainty)."""
    from coid.matchers.network import NetworkMatcher
    from coid.matchers.registry import get_matcher

    out = []
    for prep in NetworkMatcher.prepare_many(get_matcher(name, **options), pairs):
        out.extend(prep if isinstance(prep, tuple) else (prep,))
    return out


def installed_networks() -> list[str]:
    from coid.matchers.registry import METHODS, shipped_weights

    return [n for n, m in METHODS.items() if m.network and shipped_weights(n).exists()]


def main() -> None:
    pairs = reference_pairs()
    arrays = {}
    for name in installed_networks():
        for k, a in enumerate(network_outputs(name, pairs)):
            arrays[f"{name}/{k}"] = a
    np.savez_compressed(FIXTURE, **arrays)
    print(f"wrote {FIXTURE}: {len(arrays)} arrays of {installed_networks()}")


if __name__ == "__main__":
    main()
