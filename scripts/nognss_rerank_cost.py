"""CPU time of coid-nognss's pose re-ranking: ms of CPU per pair (``time.process_time``, one
thread) with the default (8 hypotheses, re-ranked) against ``hypotheses`` 1, on the first 256
pairs of runs 069-083, twice each, with the CPU's avx512f / amx_tile flags:

    OMP_NUM_THREADS=1 python scripts/nognss_rerank_cost.py ../shared/data/cad/cad-val.npz [--track]

(``--track``: coid-nognss-track too, as shipped and as in round three, in frame order.)
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from coid.data.npz import load
from coid.matchers.registry import get_matcher


def main():
    pairs = list(load(sys.argv[1]).select("069-083").pairs())[:256]
    flags = Path("/proc/cpuinfo").read_text().split() if Path("/proc/cpuinfo").is_file() else []
    print("cpu flags:", " ".join(f for f in ("avx512f", "amx_tile") if f in flags) or "neither")
    rows = [("coid-nognss", "hypotheses 1", {"hypotheses": 1}), ("coid-nognss", "default", {})]
    if "--track" in sys.argv:  # the track's default (every frame re-ranked) against round three's
        rows += [("coid-nognss-track", "round three", {"ranker": "linear", "track_rerank": False,
                                                        "pose_prior_weight": 2.0}),
                 ("coid-nognss-track", "default", {})]
    for rep in range(2):
        for method, label, opts in rows:
            m = get_matcher(method).with_options(**opts)
            t = time.process_time()
            for p in pairs:
                m.prepare(p)
            ms = 1000 * (time.process_time() - t) / len(pairs)
            print(f"round {rep}: {method} {label:12} {ms:.2f} ms CPU per pair", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
