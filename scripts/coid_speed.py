"""coid's speed in process CPU seconds: batched pairs/s of each method (``prepare_many`` and
``decide``, as ``coid bench`` times them) and the milliseconds of ``coid match``'s path for one
pair (both observations' JSON parsed, checked, matched, the answer written), with its float
arrays as nested lists (``json``) and packed (``base64``, ``coid.data.packed``), with ``gnss``
timed in the same run and the JSON parse alone beside each.

CPU seconds are the figure to read on shared cores: other jobs inflate this process's wall time
(``coid bench``'s figure), much less its CPU time. One BLAS thread. To compare two checkouts,
run it under each one's ``src`` in turn:

    PYTHONPATH=src python scripts/coid_speed.py [--data ../shared/data/cad/cad-val.npz]
        [--method coid --method coid-nognss] [--pairs 256] [--repeat 7]
"""

from __future__ import annotations

import argparse
import json
import time


def cpu_seconds(fn, repeat: int) -> float:
    """Median process CPU seconds of ``fn`` over ``repeat`` calls after one warm-up."""
    from coid.bench import median_seconds

    return median_seconds(fn, repeat, time.process_time)


def main() -> None:
    from coid.api import match
    from coid.bench import cpu_text, load_pairs, set_threads, wire_texts
    from coid.data.jsonio import dumps
    from coid.matchers.registry import get_matcher

    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default="../shared/data/cad/cad-val.npz")
    ap.add_argument("--method", action="append")
    ap.add_argument("--pairs", type=int, default=256)
    ap.add_argument("--single-pairs", type=int, default=100)
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()
    set_threads(1)
    pairs = load_pairs(args.data, max(args.pairs, args.single_pairs))
    batch, few = pairs[:args.pairs], pairs[:args.single_pairs]
    wires = {w: wire_texts(few, w) for w in ("json", "base64")}

    def batched(m):
        return lambda: [m.decide(p, m.threshold) for p in m.prepare_many(batch)]

    gnss_fn = batched(get_matcher("gnss"))
    gnss = len(batch) / cpu_seconds(gnss_fn, 3 * args.repeat)
    parse = {w: cpu_seconds(lambda t=t: [(json.loads(a), json.loads(b)) for a, b in t],
                            args.repeat) for w, t in wires.items()}
    print(f"{cpu_text()}; {len(batch)} pairs batched, {len(few)} one by one; process CPU time")
    print(f"gnss: {gnss:.0f} pairs/s; JSON parse alone " + ", ".join(
        f"{w} {1000 * s / len(few):.3f} ms" for w, s in parse.items()) + " a pair")
    for method in args.method or ["coid", "coid-nognss"]:
        rate = len(batch) / cpu_seconds(batched(get_matcher(method)), args.repeat)
        path = {w: cpu_seconds(lambda method=method, t=t: [
            dumps(match(json.loads(a), json.loads(b), method)) for a, b in t], args.repeat)
            for w, t in wires.items()}
        print(f"{method}: {rate:.0f} pairs/s batched ({rate / gnss:.4f} x gnss); coid match's "
              "path " + ", ".join(f"{w} {1000 * s / len(few):.2f} ms" for w, s in path.items())
              + " a pair")
    print(f"gnss again, after: {len(batch) / cpu_seconds(gnss_fn, 3 * args.repeat):.0f} pairs/s")


if __name__ == "__main__":
    main()
