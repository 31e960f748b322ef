"""ONNX Runtime's CPU time for one pair of exported DMGM graphs, alternated in one process on the
same pairs, so that load on shared cores falls on every graph alike (one intra-op thread):

    PYTHONPATH=src python scripts/onnx_speed.py A.onnx B.onnx
        [--data ../shared/data/cad/cad-val.npz] [--pairs 50] [--rounds 8]

Write the graphs with ``coid export-onnx dmgm OUT.onnx`` in each checkout. It prints each
graph's nodes (all, and those that are not constants), its median and quartile ms a pair, and
the largest difference of Y from the first graph's.
"""

from __future__ import annotations

import argparse
import collections
import time

import numpy as np


def feeds(data: str | None, count: int, names: set[str]) -> list[dict]:
    """The inputs of ``count`` pairs (CAD's first, or synthetic 9-object pairs)."""
    from coid.bench import load_pairs
    from coid.matchers import onnx_runtime as R
    from coid.matchers.registry import get_matcher
    from coid.models.common import pair_item

    cfg = get_matcher("dmgm").cfg
    out = []
    for p in load_pairs(data, count):
        it = pair_item(p, cfg)
        n, m = len(it.x_a), len(it.x_b)
        f = {"x_a": R.float32(it.x_a), "x_b": R.float32(it.x_b),
             "adj_a": R.dense_attributes(it.ei_a, it.ea_a, n),
             "adj_b": R.dense_attributes(it.ei_b, it.ea_b, m),
             "p_a": R.positions(it.p_a, n), "p_b": R.positions(it.p_b, m)}
        out.append({k: v for k, v in f.items() if k in names})
    return out


def main() -> None:
    import onnx
    import onnxruntime as ort

    from coid.bench import cpu_text
    from coid.matchers.onnx_runtime import session_options

    ap = argparse.ArgumentParser()
    ap.add_argument("graphs", nargs="+")
    ap.add_argument("--data")
    ap.add_argument("--pairs", type=int, default=50)
    ap.add_argument("--rounds", type=int, default=8)
    args = ap.parse_args()
    sessions = [ort.InferenceSession(g, session_options(1), providers=["CPUExecutionProvider"])
                for g in args.graphs]
    pairs = feeds(args.data, args.pairs, {i.name for i in sessions[0].get_inputs()})
    first = [sessions[0].run(None, f)[0] for f in pairs]
    ms = collections.defaultdict(list)
    for r in range(args.rounds):
        order = range(len(sessions)) if r % 2 else reversed(range(len(sessions)))
        for k in order:
            t = time.process_time()
            for f in pairs:
                sessions[k].run(None, f)
            ms[k].append(1000 * (time.process_time() - t) / len(pairs))
    print(f"{cpu_text()}; {len(pairs)} pairs, one thread, process CPU time, {args.rounds} rounds")
    for k, g in enumerate(args.graphs):
        ops = [n.op_type for n in onnx.load(g, load_external_data=False).graph.node]
        dy = max(float(np.abs(s.run(None, f)[0] - y).max())
                 for s, f, y in zip([sessions[k]] * len(pairs), pairs, first))
        q1, med, q3 = np.percentile(ms[k], [25, 50, 75])
        print(f"{g}: {len(ops)} nodes ({len(ops) - ops.count('Constant')} not constants), "
              f"{med:.2f} ms a pair (quartiles {q1:.2f}-{q3:.2f}), max |Y - first's| {dy:.1e}")


if __name__ == "__main__":
    main()
