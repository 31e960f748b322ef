"""CPU time of coid-nognss's pose re-ranking: ms of CPU per pair (``time.process_time``, one
thread) with the default (8 hypotheses, re-ranked) against ``hypotheses`` 1, on the first 256
pairs of runs 069-083, twice each, with the CPU's avx512f / amx_tile flags:

    OMP_NUM_THREADS=1 python scripts/nognss_rerank_cost.py ../shared/data/cad/cad-val.npz [--track]

(``--track``: coid-nognss-track too, as shipped and as in round three, in frame order;
``--hypotheses K``: coid-nognss at K hypotheses too, and with ``--track`` the track too.
``--rankers``: instead, µs of one pair's ranking by each of the shipped rankers, linear, MLP
and their blend, on 8 hypotheses' random cues, 20,000 calls each.)
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from coid.data.npz import load
from coid.matchers.registry import get_matcher


def ranker_costs(calls: int = 20000) -> None:
    """µs per call of each shipped ranker's ``scores`` on one pair's cues (8 hypotheses)."""
    import numpy as np

    m = get_matcher("coid-nognss")
    rng = np.random.default_rng(0)
    for kind in ("linear", "mlp", "blend"):
        rank = m.with_options(ranker=kind).ranker_of(m.scorer)
        cues = {c: rng.random(8) for c in rank.names}
        rank.scores(cues)
        t = time.process_time()
        for _ in range(calls):
            rank.scores(cues)
        print(f"{kind:6} ranker: {1e6 * (time.process_time() - t) / calls:.1f} µs CPU a pair")


def main():
    flags = Path("/proc/cpuinfo").read_text().split() if Path("/proc/cpuinfo").is_file() else []
    print("cpu flags:", " ".join(f for f in ("avx512f", "amx_tile") if f in flags) or "neither")
    if "--rankers" in sys.argv:
        ranker_costs()
        return 0
    pairs = list(load(sys.argv[1]).select("069-083").pairs())[:256]
    rows = [("coid-nognss", "hypotheses 1", {"hypotheses": 1}), ("coid-nognss", "default", {})]
    if "--track" in sys.argv:  # the track's default (every frame re-ranked) against round three's
        rows += [("coid-nognss-track", "round three", {"ranker": "linear", "track_rerank": False,
                                                        "pose_prior_weight": 2.0}),
                 ("coid-nognss-track", "default", {})]
    if "--hypotheses" in sys.argv:  # more hypotheses ranked (issue 15j)
        k = int(sys.argv[sys.argv.index("--hypotheses") + 1])
        rows += [(m, f"hypotheses {k}", {"hypotheses": k}) for m in ("coid-nognss",
                 *(("coid-nognss-track",) if "--track" in sys.argv else ()))]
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
