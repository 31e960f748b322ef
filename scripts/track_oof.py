"""Out of fold on CAD's training runs: coid-track's filter noises against coid.

Two folds of whole runs of 069-083 (those of scripts/coid-noapp-oof.sh). For each fold, every
(process_sigma, measurement_sigma) of the grid has its p_min fit on the other fold; the pair of
noises with the best F1 there is chosen, and it, with its p_min, is scored on this fold. coid is
scored the same way (p_min fit on the other fold). The shipped scorer weights are used for both
(they were fit on all of 069-083: a caveat both share). Pose success at (2 m, 2 deg) is printed
beside F1. Usage: python scripts/track_oof.py [DATA] [--check] [--json] (--check instead: the
choice made on all of 069-083, scored once on 084-087, the shipped defaults' check). About 5
minutes on one idle core.
"""

from __future__ import annotations

import itertools
import json
import sys

from coid.data.npz import load
from coid.eval.protocol import evaluate
from coid.matchers.registry import get_matcher

FOLDS = {"A": "069,071,073,076,078,080,082", "B": "070,072,075,077,079,081,083"}
PROCESS = (0.05, 0.2, 1.0)
MEASUREMENT = (1.0, 2.0, 4.0, 8.0)


def score(matcher, data, calib):
    s = evaluate(matcher, data, calib, n_boot=0, breakdown=False, show=False).summary
    return {"f1": s["f1"], "p_min": s["threshold"], "calibration_f1": s["calibration_f1"],
            "success_2m_2deg": s["pose"]["success"]["2m_2deg"]}


def choose(path, report_runs, calib_runs):
    data, calib = load(path).select(report_runs), load(path).select(calib_runs)
    base = score(get_matcher("coid"), data, calib)
    tried = []
    for q, r in itertools.product(PROCESS, MEASUREMENT):
        m = get_matcher("coid-track", process_sigma=q, measurement_sigma=r)
        tried.append({"process_sigma": q, "measurement_sigma": r, **score(m, data, calib)})
    best = max(tried, key=lambda x: x["calibration_f1"])  # chosen on the calibration fold only
    return {"coid": base, "coid-track": best, "grid": tried}


def main(argv):
    path = next((a for a in argv if not a.startswith("--")), "../shared/data/cad/cad-val.npz")
    out = {}
    for k, runs in ({} if "--check" in argv else FOLDS).items():
        other = FOLDS["B" if k == "A" else "A"]
        out[k] = choose(path, runs, other)
        c, t = out[k]["coid"], out[k]["coid-track"]
        print(f"fold {k} ({runs}): coid F1 {c['f1']:.4f} (success 2m/2deg "
              f"{c['success_2m_2deg']:.3f}); coid-track F1 {t['f1']:.4f} (success "
              f"{t['success_2m_2deg']:.3f}), chosen process_sigma {t['process_sigma']}, "
              f"measurement_sigma {t['measurement_sigma']}, p_min {t['p_min']:.3g}", flush=True)
    for m in ("coid", "coid-track"):
        f = [out[k][m]["f1"] for k in out]
        if f:
            print(f"{m:10} mean out-of-fold F1 {sum(f) / 2:.4f}")
    if "--check" in argv:  # once per finished change: the choice on 069-083, scored on 084-087
        out["check"] = choose(path, "084-087", "069-083")
        c, t = out["check"]["coid"], out["check"]["coid-track"]
        print(f"check 084-087: coid F1 {c['f1']:.4f} (success 2m/2deg "
              f"{c['success_2m_2deg']:.3f}), coid-track F1 {t['f1']:.4f} (success "
              f"{t['success_2m_2deg']:.3f}); chosen on 069-083: process_sigma "
              f"{t['process_sigma']}, measurement_sigma {t['measurement_sigma']}, p_min "
              f"{t['p_min']:.3g}")
    json.dump(out, sys.stdout if "--json" in argv else open("/dev/null", "w"), indent=1)


if __name__ == "__main__":
    main(sys.argv[1:])
