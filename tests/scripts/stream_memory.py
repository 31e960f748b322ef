"""Peak traced memory of one step, in a fresh process (run by tests/test_streaming.py):

    stream_memory.py write DIR      100 hard links of one synthetic 21 MB shard, and a manifest
    stream_memory.py shard FILE     peak of loading one shard, every array read
    stream_memory.py info DIR       peak of coid info's figures over the whole directory
"""

import json
import os
import sys
import tracemalloc

import numpy as np

from coid.data import npz
from coid.data.stats import describe

PAIRS, OBJECTS = 20, 150  # per shard, per graph: x alone is 40 * 150 * 900 * 4 B = 21.6 MB


def write(directory: str, n_shards: int = 100):
    rng = np.random.default_rng(0)
    n_graphs = 2 * PAIRS
    pos = np.stack([rng.uniform(-20, 20, (n_graphs, OBJECTS)), rng.uniform(0, 2, (n_graphs,
                   OBJECTS)), rng.uniform(3, 60, (n_graphs, OBJECTS))], -1)
    yaw = rng.uniform(-np.pi, np.pi, n_graphs)
    c, s = np.cos(yaw), np.sin(yaw)
    rot = np.zeros((n_graphs, 3, 3))
    rot[:, 0, 0], rot[:, 0, 2], rot[:, 2, 0], rot[:, 2, 2], rot[:, 1, 1] = c, s, -s, c, 1.0
    world = np.einsum("gij,gnj->gni", rot, pos) + rng.uniform(-50, 50, (n_graphs, 1, 3))
    ids = np.concatenate([np.arange(OBJECTS) + 50 * (g % 2) for g in range(n_graphs)])
    arrays = {"graph_ptr": np.arange(0, n_graphs * OBJECTS + 1, OBJECTS, dtype=np.int64),
              "x": rng.random((n_graphs * OBJECTS, 900), dtype=np.float32),
              "pos": pos.reshape(-1, 3).astype(np.float32),
              "pos_world": world.reshape(-1, 3).astype(np.float32),
              "label": rng.choice([0, 2, 7], n_graphs * OBJECTS).astype(np.int16),
              "actor_id": ids.astype(np.int64), "pair_id": np.arange(PAIRS, dtype=np.int64),
              "pair_run": np.array(["001"] * PAIRS)}
    os.makedirs(directory, exist_ok=True)
    first = os.path.join(directory, "0000.npz")
    npz.save(first, arrays, compress=False)
    names = [f"{i:04d}.npz" for i in range(n_shards)]
    for name in names[1:]:  # one file on disk, 100 shards to read
        os.link(first, os.path.join(directory, name))
    npz.write_manifest(directory, names)


def peak(step) -> int:
    tracemalloc.start()
    step()
    _, top = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return top


if __name__ == "__main__":
    what, where = sys.argv[1], sys.argv[2]
    if what == "write":
        write(where)
    elif what == "shard":
        print(json.dumps({"peak": peak(lambda: [npz.load(where).array(k) for k in
                                                 npz.load(where).shapes])}))
    else:
        print(json.dumps({"peak": peak(lambda: describe(npz.load(where)))}))
