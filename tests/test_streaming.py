"""Shard directories stream: the same pairs and `coid info` figures as the whole set loaded at
once, at the memory of about one shard."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
from tiny_pairs import tiny_pair

from coid.data import npz
from coid.data.shards import ShardedPairSet
from coid.data.stats import describe, render

SCRIPT = Path(__file__).parent / "scripts" / "stream_memory.py"


def _shards(tmp_path) -> Path:
    d = tmp_path / "set"
    d.mkdir()
    names = []
    for j, runs in enumerate((["001", "001", "002"], ["002", "003"], ["004"] * 4)):
        pairs = [tiny_pair(10 * j + i, n_common=3 + i, run=r) for i, r in enumerate(runs)]
        arrays = npz.from_pairs(pairs)
        arrays["pix"] = np.full((len(arrays["pos"]), 2), j, np.float32)
        npz.save(d / f"{j:04d}.npz", arrays)
        names.append(f"{j:04d}.npz")
    npz.write_manifest(d, names)
    return d


def test_streamed_set_equals_the_concatenation(tmp_path):
    d = _shards(tmp_path)
    streamed = npz.load(d)
    whole = npz.concat([npz.load(d / f"{j:04d}.npz") for j in range(3)], str(d))
    assert isinstance(streamed, ShardedPairSet) and streamed.shapes == whole.shapes
    assert render(describe(streamed)) == render(describe(whole))
    assert describe(streamed) == describe(whole)  # medians included
    for a, b in ((streamed, whole), (streamed.select("002-003"), whole.select("002-003"))):
        assert len(a) == len(b) and a.runs() == b.runs()
        for p, q in zip(a.pairs(), b.pairs()):
            assert (p.pair_id, p.run, p.frame, p.a.meta) == (q.pair_id, q.run, q.frame, q.a.meta)
            for side in ("a", "b"):
                for k in ("features", "pos", "pos_world", "label", "object_id", "pix"):
                    u, v = getattr(getattr(p, side), k), getattr(getattr(q, side), k)
                    assert (u is None) == (v is None)
                    if u is not None:
                        assert u.dtype == v.dtype and np.array_equal(u, v), k
        ta, tb = npz.to_arrays(a), npz.to_arrays(b)
        assert set(ta) == set(tb) and all(np.array_equal(ta[k], tb[k]) for k in ta)


def _peak(*args) -> int:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(Path(__file__).parents[1] / "src"), os.environ.get("PYTHONPATH", "")]))
    r = subprocess.run([sys.executable, str(SCRIPT), *args], env=env, capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(r.stdout)["peak"] if r.stdout.strip() else 0


def test_info_over_100_shards_takes_about_one_shards_memory(tmp_path):
    d = tmp_path / "big"
    try:
        _peak("write", str(d))  # 100 links to one 21.6 MB shard: 22 MB on disk
        one = _peak("shard", str(d / "0000.npz"))
        streamed = _peak("info", str(d))
        assert one > 20e6
        assert streamed <= 2 * one, f"coid info over 100 shards: {streamed / one:.2f} x one shard"
    finally:
        shutil.rmtree(d, ignore_errors=True)
