"""The training pairs of an epoch, in order, built batch by batch.

A pair file's pairs are read once and kept (their network inputs too, where nothing is augmented);
a shard directory (``ShardedPairSet``) streams: its pairs are read and built per batch, shard by
shard, so an epoch holds one shard in memory, not the set. Each epoch's order depends on (seed,
epoch) only, so a resumed run sees the same batches: the kept pairs in a permutation (the one a
plain run has always used), the shards in a shuffled order, each shard's pairs shuffled, and the
kept pairs spread at random through the shard stream so that every batch mixes both.
"""

from __future__ import annotations

import numpy as np

from coid.data.shards import ShardedPairSet
from coid.models.common import pair_item
from coid.train.augment import active, augment


class TrainPairs:
    """The training pairs of ``sets`` (PairSets, views of their runs); ``max_pairs`` > 0 keeps
    only the first pairs of each set."""

    def __init__(self, sets: list, model_cfg, cfg: dict):
        self.model_cfg, self.cfg = model_cfg, cfg
        self.seed, self.aug = int(cfg["seed"]), active(cfg)
        self.kept, self.streams = [], []  # kept: Pairs; streams: (set, [global indices per shard])
        for ps in sets:
            index = ps.index[:cfg["max_pairs"]] if cfg["max_pairs"] else ps.index
            if isinstance(ps, ShardedPairSet):
                shard = np.searchsorted(ps.pair_offsets, index, side="right") - 1
                self.streams.append((ps, [index[shard == j] for j in np.unique(shard)]))
            else:
                self.kept.extend(ps.pair(int(k)) for k in index)
        self.items = None if self.aug else [pair_item(p, model_cfg) for p in self.kept]

    def __len__(self) -> int:
        return len(self.kept) + sum(len(g) for _, groups in self.streams for g in groups)

    def order(self, epoch: int) -> list[tuple[int, int]]:
        """The epoch's pairs as (source, index): source 0 a kept pair, s > 0 the global pair
        index of stream s - 1."""
        rng = np.random.default_rng([self.seed, epoch])
        kept = [(0, int(k)) for k in rng.permutation(len(self.kept))]
        if not self.streams:
            return kept
        streamed = []
        for s, (_, groups) in enumerate(self.streams, start=1):
            for j in rng.permutation(len(groups)):
                streamed.extend((s, int(k)) for k in rng.permutation(groups[j]))
        n = len(kept) + len(streamed)
        at = np.zeros(n, bool)
        at[rng.choice(n, len(kept), replace=False)] = True
        ik, is_ = iter(kept), iter(streamed)
        return [next(ik) if a else next(is_) for a in at]

    def batch(self, keys: list[tuple[int, int]], epoch: int) -> list:
        """The network inputs of the pairs ``keys`` in epoch ``epoch``."""
        out = []
        for src, k in keys:
            if src == 0 and not self.aug:
                out.append(self.items[k])
                continue
            pair = self.kept[k] if src == 0 else self.streams[src - 1][0].pair(k)
            if self.aug:  # drawn afresh per epoch, the same on resume
                pair = augment(pair, self.cfg, np.random.default_rng([self.seed, epoch, src, k]))
            out.append(pair_item(pair, self.model_cfg))
        return out
