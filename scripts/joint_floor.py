"""The joint solver's floor (``coid.matchers.joint.FLOOR``), chosen on calibration runs only.

For each multi-agent set and method: the pairs of runs 0000-0004 (never the runs
``joint_agents.py`` reports, 0005-0014) are prepared once; for each floor, the best joint F1
over the method's threshold grid is printed, and the mean over the sets and methods at the end.

    python scripts/joint_floor.py /tmp/coid-joint/n3-g3 /tmp/coid-joint/n5-g3 \\
        [--methods coid,coid-nognss] [--floors 30,10,5,3,2,1,0.5] [--box-cues off]
"""

from __future__ import annotations

import argparse

import numpy as np

from coid.data import npz
from coid.eval.joint import fit_joint_threshold, group_scenes
from coid.eval.protocol import evaluate
from coid.matchers.registry import get_matcher

CALIB = "0000-0004"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("data", nargs="+", help="multi-agent sets (runs 0000-0004 are read)")
    ap.add_argument("--methods", default="coid,coid-nognss")
    ap.add_argument("--floors", default="30,10,5,3,2,1,0.5")
    ap.add_argument("--box-cues", choices=("auto", "off"), default="off",
                    help="the matchers' box_cues option (default off, as joint_agents.py)")
    args = ap.parse_args()
    floors = [float(v) for v in args.floors.split(",")]
    table = []
    for data in args.data:
        for method in args.methods.split(","):
            m = get_matcher(method).with_options(box_cues=args.box_cues)
            ev = evaluate(m, npz.load(data).select(CALIB), threshold=m.threshold, show=False,
                          keep=True, n_boot=0, breakdown=False)
            scenes = group_scenes(ev)
            row = [fit_joint_threshold(m, scenes, -f)[1] for f in floors]
            table.append(row)
            print(f"{data} {method}: " + "  ".join(f"-{f:g}: {v:.4f}" for f, v in
                                                    zip(floors, row, strict=True)), flush=True)
    mean = np.mean(table, axis=0)
    print("mean: " + "  ".join(f"-{f:g}: {v:.4f}" for f, v in zip(floors, mean, strict=True)))


if __name__ == "__main__":
    main()
