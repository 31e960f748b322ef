"""DMGM inference speed: the padded path (``DMGM.infer``, what the matcher runs) against the
flat-batch ``DMGM.forward`` (training's path, the matcher's before) and the matmul floor
(``coid.bench.matmul_floor``), all timed in this run, in wall and process CPU seconds.

CPU seconds are the figure to read on shared cores: other jobs inflate wall time, not this
process's CPU time (one torch thread).

    PYTHONPATH=src python scripts/dmgm_speed.py [--method dmgm] [--pairs 256] [--repeat 5]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch


def timed(fn, repeat: int) -> tuple[float, float]:
    """Median (wall, CPU) seconds of ``fn`` over ``repeat`` calls after one warm-up."""
    fn()
    wall, cpu = [], []
    for _ in range(repeat):
        w, c = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - w)
        cpu.append(time.process_time() - c)
    return float(np.median(wall)), float(np.median(cpu))


def main() -> None:
    from coid.bench import cpu_text, matmul_floor, network_batches, synthetic_pairs
    from coid.matchers.registry import get_matcher
    from coid.models.common import collate, pair_item

    ap = argparse.ArgumentParser()
    ap.add_argument("--method", default="dmgm")
    ap.add_argument("--pairs", type=int, default=256)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    torch.set_num_threads(1)
    m = get_matcher(args.method)
    pairs = synthetic_pairs(args.pairs)
    one = pairs[0]

    def forward_path(ps):  # the matcher's inference before the padded path
        with torch.inference_mode():
            b = collate([pair_item(p, m.cfg) for p in ps])
            return m.model(b)["Y"]

    bf16, int8 = m.with_options(precision="bf16"), m.with_options(precision="int8")
    rows = [("floor (matmuls only)", pairs, None),
            ("forward, batched", lambda: forward_path(pairs), None),
            ("infer, batched", lambda: m.prepare_many(pairs), None),
            ("infer bf16, batched", lambda: bf16.prepare_many(pairs), None),
            ("infer int8, batched", lambda: int8.prepare_many(pairs), None),
            ("floor, one pair", [one], 1),
            ("forward, one pair", lambda: forward_path([one]), 1),
            ("infer, one pair", lambda: m.prepare(one), 1),
            ("infer, one pair, with decision", lambda: m.decide(m.prepare(one), m.threshold), 1),
            ("infer bf16, one pair, with decision", lambda: m.decide(bf16.prepare(one),
                                                                     m.threshold), 1),
            ("infer int8, one pair, with decision", lambda: m.decide(int8.prepare(one),
                                                                     m.threshold), 1)]
    print(f"{args.method}, {cpu_text()}, 1 torch thread, synthetic 9-object pairs")
    floor = {}  # pairs per call -> the floor's pairs/s (CPU)
    for name, fn, n in rows:
        k = n or len(pairs)
        if name.startswith("floor"):
            # matmul_floor runs its products 6 times (a warm-up and 5) and returns wall seconds
            c = time.process_time()
            wall = matmul_floor(m.model, network_batches(m, fn))  # the matcher's batches
            cpu = (time.process_time() - c) / 6
            floor[k] = k / cpu
        else:
            wall, cpu = timed(fn, args.repeat if n is None else 10 * args.repeat)
        ratio = f"  {k / cpu / floor[k]:.2f} x floor (CPU time)"
        print(f"{name:<32} wall {1000 * wall / k:7.2f} ms/pair  CPU {1000 * cpu / k:7.2f} ms/pair"
              f"  {k / cpu:7.1f} pairs/s (CPU){ratio}")


if __name__ == "__main__":
    main()
