"""Write tests/fixtures/matcher_outputs.npz: the learning-free and coid matchers' answers on
fixed pairs (CAD-like synthetic ones and crowds of 3-40 objects).

Written once before the scaling work on ``registration.py``; ``tests/test_scale.py`` checks that
every matcher still gives these answers bit for bit (the exact hypotheses are enumerated where
their count is under the limit, and CAD-sized pairs are far under it).

    PYTHONPATH=src python tests/scripts/matcher_outputs.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from coid.matchers.registry import get_matcher
from coid.sim.crowd import crowd_pair
from coid.sim.synthetic import generate_pairs

METHODS = ("gnss", "hog", "gnss-consensus", "geometric-nognss", "coid", "coid-nognss")
OUT = Path(__file__).resolve().parents[1] / "fixtures" / "matcher_outputs.npz"


def fixed_pairs():
    return (generate_pairs(8, seed=3)
            + [crowd_pair(n, seed=k) for k, n in enumerate((3, 9, 20, 40))])


def answers(method: str, pairs) -> dict[str, np.ndarray]:
    """Per pair k: the prepared [n, m] cost or probability, the matches at the default
    threshold, and the pose (yaw, tx, ty, n_matches; zeros where the method has none)."""
    m = get_matcher(method)
    out = {}
    for k, pair in enumerate(pairs):
        prepared = m.prepare(pair)
        found = m.decide(prepared, m.threshold_for(pair))
        pose = prepared[1].get("relative_pose", {})
        out[f"{method}/{k}/score"] = np.asarray(prepared[0], np.float64)
        out[f"{method}/{k}/pairs"] = found.pairs
        out[f"{method}/{k}/pose"] = np.array([pose.get("yaw_deg", 0.0), *pose.get("t", (0, 0)),
                                              pose.get("n_matches", 0)], np.float64)
    return out


if __name__ == "__main__":
    pairs = fixed_pairs()
    arrays = {}
    for method in METHODS:
        arrays.update(answers(method, pairs))
    np.savez_compressed(OUT, **arrays)
    print(f"wrote {OUT} ({len(arrays)} arrays)")
