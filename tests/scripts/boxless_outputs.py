"""Write tests/fixtures/boxless_outputs.npz: the box-cue methods' answers on pairs without boxes.

Written with the code before the box cues existed; ``tests/test_boxcues.py`` checks that pairs
without boxes still get exactly these scores and matches.

    PYTHONPATH=src python tests/scripts/boxless_outputs.py
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(HERE))

from coid.matchers.registry import get_matcher  # noqa: E402
from conftest import make_pair  # noqa: E402

METHODS = ("gnss", "gnss-consensus", "geometric-nognss", "coid", "coid-nognss")
PAIRS = [make_pair(seed=s, yaw_b=35.0 + 40 * s, n_only_a=2 + s % 3) for s in range(4)]


def outputs(name: str) -> list[np.ndarray]:
    """Each pair's score matrix and matched pairs at the method's default threshold."""
    m = get_matcher(name)
    out = []
    for pair in PAIRS:
        res = m.match(pair, m.threshold_for(pair))
        out += [np.asarray(res.scores, np.float64), np.asarray(res.pairs, np.int64)]
    return out


def main() -> None:
    arrays = {f"{name}/{k}": a for name in METHODS for k, a in enumerate(outputs(name))}
    np.savez_compressed(HERE / "fixtures" / "boxless_outputs.npz", **arrays)


if __name__ == "__main__":
    main()
