"""Write tests/fixtures/checkpoint_outputs.npz: every shipped network's Y on tiny pairs.

Run once before a change to the networks' code; ``tests/test_checkpoints.py`` then checks
that every shipped checkpoint still gives these outputs (a checkpoint that lacks a newer config
key must load with the value it was trained with).

    PYTHONPATH=src python tests/scripts/checkpoint_outputs.py
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(HERE))

from tiny_pairs import tiny_pair  # noqa: E402

from coid.matchers.network import NetworkMatcher  # noqa: E402
from coid.matchers.registry import METHODS, get_matcher  # noqa: E402

PAIRS = [tiny_pair(seed, extra_a=seed % 3, extra_b=1 + seed % 2) for seed in range(3)]


def outputs(name: str) -> list[np.ndarray]:
    """[n, m] Y of each tiny pair (BDGM's mean Y; its uncertainty follows as an [n] array), the
    network's outputs before any matcher's decision step."""
    out = []
    for prep in NetworkMatcher.prepare_many(get_matcher(name), PAIRS):
        out.extend(prep if isinstance(prep, tuple) else (prep,))
    return out


def main() -> None:
    arrays = {}
    for name, m in METHODS.items():
        if m.network:
            for k, a in enumerate(outputs(name)):
                arrays[f"{name}/{k}"] = a
    path = HERE / "fixtures" / "checkpoint_outputs.npz"
    np.savez_compressed(path, **arrays)
    print(f"wrote {path}: {len(arrays)} arrays")


if __name__ == "__main__":
    main()
