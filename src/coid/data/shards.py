"""A shard directory read lazily: one shard in memory at a time, so that a set of a million pairs
is inspected (``coid info``) and iterated without loading it whole.

``ShardedPairSet`` is a ``PairSet`` whose pairs, arrays and figures are those of the shards
concatenated in the manifest's order (``npz.concat``, which loads everything, gives the same);
every shard must hold the same arrays (a manifest of mixed layouts is refused), and
``pair_run`` is added. Iterating ``pairs()`` opens each shard once, in turn; every pair owns
copies of its rows, so a pair kept (or the last one, still bound in a loop) keeps no shard
alive. ``array(name)`` of the whole set concatenates that one array over the shards, read one
shard at a time.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from coid.data.npz import GRAPH_ARRAYS, OBJECT_ARRAYS, PAIR_ARRAYS, PairSet, _npz_shapes, load
from coid.data.types import DataError, Observation, Pair

_ROW_ARRAYS = ("features", "pos", "pos_world", "pix", "label", "object_id", "pos_world_clean",
               "box_size", "box_yaw")


class ShardedPairSet(PairSet):
    """The pairs of ``files`` (shards of ``directory``, in order), read one shard at a time."""

    def __init__(self, directory: Path, files: list[Path], feature_dim):
        self.source = str(directory)
        self._files = list(files)
        self._feature_dim = feature_dim
        self._cache: dict[str, np.ndarray] = {}
        self._open: tuple[int, PairSet] | None = None
        shapes, n_pairs, pair_graphs = [], [], []
        for f in self._files:  # each shard's layout checked now, its big arrays left on disk
            ps = load(f, feature_dim)
            shapes.append(ps.shapes)
            n_pairs.append(ps.n_pairs_total)
            pair_graphs.append(ps.pair_graphs)
        for f, s in zip(self._files[1:], shapes[1:]):
            differ = set(s) ^ set(shapes[0])
            if differ:
                raise DataError(f"{directory / 'manifest.json'}: shard {f.name!r} and "
                                f"{self._files[0].name!r} hold different arrays "
                                f"({', '.join(sorted(differ))})")
        common = set(shapes[0]) | {"pair_run"}
        widths = {tuple(s["x"][1:]) for s in shapes}
        if len(widths) > 1:
            raise DataError(f"{directory}: its shards' features differ in width {sorted(widths)}")
        self._names = common
        self._has_ids = all("pair_id" in s for s in shapes)
        self.pair_offsets = np.concatenate([[0], np.cumsum(n_pairs)]).astype(np.int64)
        total = int(self.pair_offsets[-1])
        n_graphs = [s["graph_ptr"][0] - 1 for s in shapes]
        self.graph_offsets = np.concatenate([[0], np.cumsum(n_graphs)]).astype(np.int64)
        self.pair_graphs = np.concatenate([g + o for g, o in zip(pair_graphs, self.graph_offsets,
                                                                 strict=False)])

        def rows(name):
            return sum(s[name][0] for s in shapes)

        self.shapes = {"graph_ptr": (int(self.graph_offsets[-1]) + 1,), "pair_run": (total,)}
        for name in common - {"graph_ptr", "pair_run"}:
            first = shapes[0][name]
            if name in OBJECT_ARRAYS or name in GRAPH_ARRAYS or name in PAIR_ARRAYS:
                self.shapes[name] = (rows(name), *first[1:])
            else:
                self.shapes[name] = first  # a scalar: the first shard's, as concat keeps
        self.index = np.arange(total)

    # -- one shard at a time -----------------------------------------------------------------
    def shard(self, j: int) -> PairSet:
        """Shard ``j`` with only the arrays the whole set has; the last one opened is kept."""
        if self._open is None or self._open[0] != j:
            self._open = None  # let the last shard go before the next one is read
            arrays = np.load(self._files[j], allow_pickle=False)
            shapes = {k: v for k, v in _npz_shapes(self._files[j]).items() if k in self._names}
            self._open = (j, PairSet(arrays, self.source, self._feature_dim, shapes))
        return self._open[1]

    def _locate(self, k: int) -> tuple[int, int]:
        j = int(np.searchsorted(self.pair_offsets, k, side="right")) - 1
        return j, k - int(self.pair_offsets[j])

    def pair(self, k: int) -> Pair:
        j, local = self._locate(k)
        p = self.shard(j).pair(local)
        return Pair(_owned(p.a), _owned(p.b), p.pair_id if self._has_ids else k, p.run, p.frame)

    def observation(self, g: int) -> Observation:
        j = int(np.searchsorted(self.graph_offsets, g, side="right")) - 1
        return _owned(self.shard(j).observation(g - int(self.graph_offsets[j])))

    # -- arrays of the whole set -------------------------------------------------------------
    def array(self, name: str) -> np.ndarray:
        if name not in self._cache:
            if name not in self.shapes:
                self._fail(f"has no array '{name}'")
            self._cache[name] = self._concat(name)
        return self._cache[name]

    def _concat(self, name: str) -> np.ndarray:
        parts = []
        for f in self._files:
            ps = load(f, self._feature_dim)
            if name == "pair_run":
                parts.append(ps.pair_runs())
            elif name == "graph_ptr":
                parts.append(ps.array(name))
            elif np.ndim(ps.array(name)) == 0:
                return ps.array(name)
            else:
                parts.append(ps.array(name))
        if name == "graph_ptr":
            ptrs, off = [np.zeros(1, np.int64)], 0
            for ptr in parts:
                ptrs.append(ptr[1:] + off)
                off += ptr[-1]
            return np.concatenate(ptrs)
        return np.concatenate(parts)


def _owned(obs: Observation) -> Observation:
    """The observation with copies of its rows, not views into the shard's arrays."""
    return dataclasses.replace(obs, **{k: np.array(getattr(obs, k)) for k in _ROW_ARRAYS
                                       if getattr(obs, k) is not None})

