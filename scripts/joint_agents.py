"""Joint against pairwise matching on simulated multi-agent scenes: the model card's table.

For N = 3 and 5 agents and GNSS noise sigma = 1.2 m / 0.2 deg (CAD's) and 3 m / 3 deg, one set
of 15 runs (8 scenes each, every CAV at one intersection) is simulated (resumable; skipped where
complete), then ``coid evaluate --json`` runs each method on runs 0005-0014 with the thresholds
fit on runs 0000-0004 (the joint one by its own F1 there). Prints one Markdown row per set and
method: F1 with 95 % intervals over runs, cycle consistency, purity, completeness, and the time
per scene of joint relative to pairwise, timed in the same call, with the CPU's model and flags.

    python scripts/joint_agents.py --out /tmp/coid-joint [--agents 3,5] [--methods coid,...]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

NOISE = {"1.2": ("1.2", "0.2"), "3": ("3", "3")}
SIM = ["--pairs", "120", "--pairs-per-run", "8", "--seed", "16", "--width", "960",
       "--height", "540", "--no-progress"]
REPORT, CALIB = "0005-0014", "0000-0004"


def coid(*args: str) -> str:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, "-m", "coid", *args], check=True, text=True,
                          capture_output=True, env=env).stdout


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, help="folder of the simulated sets")
    ap.add_argument("--agents", default="3,5")
    ap.add_argument("--noise", default="1.2,3", help="of: " + ", ".join(NOISE))
    ap.add_argument("--methods", default="coid,coid-nognss")
    ap.add_argument("--box-cues", choices=("auto", "off"), default="off",
                    help="the matchers' box_cues option (default off: geometry as without boxes)")
    args = ap.parse_args()
    from coid.data.cpu import cpu_model_and_flags

    model, flags = cpu_model_and_flags()
    print(f"CPU: {model}; flags: {' '.join(sorted(f for f in flags if 'avx' in f or 'amx' in f))}")
    print(f"box cues: {args.box_cues}")
    print("\n| agents | GNSS sigma | method | pairwise F1 [95 %] | joint F1 [95 %] | "
          "joint - pairwise F1 [95 %, paired] | cycle consistency pairwise / joint | "
          "purity p / j | completeness p / j | time joint / pairwise |\n" + "|---" * 10 + "|")
    for n in args.agents.split(","):
        for noise in args.noise.split(","):
            xy, yaw = NOISE[noise]
            data = Path(args.out) / f"n{n}-g{noise}"
            coid("simulate", "--agents", n, "--gnss-xy", xy, "--gnss-yaw", yaw, "--out",
                 str(data), *SIM)
            for method in args.methods.split(","):
                s = json.loads(coid("evaluate", str(data), "--method", method, "--runs", REPORT,
                                    "--calibrate-runs", CALIB, "--option",
                                    f"box_cues={args.box_cues}", "--json", "--no-progress"))
                p, j = s["pairwise"], s["joint"]

                def f1(b):
                    ci = b.get("ci95") or {}
                    lo, hi = ci.get("f1", (float("nan"),) * 2)
                    return f"{b['f1']:.3f} [{lo:.3f}, {hi:.3f}]"

                g = s["f1_gain"]
                lo, hi = g.get("ci95", (float("nan"),) * 2)
                print(f"| {n} | {xy} m, {yaw} deg | {method} | {f1(p)} | {f1(j)} | "
                      f"{g['f1']:+.3f} [{lo:+.3f}, {hi:+.3f}] | "
                      f"{p['cycle_consistency']:.3f} / {j['cycle_consistency']:.3f} | "
                      f"{p['purity']:.3f} / {j['purity']:.3f} | "
                      f"{p['completeness']:.3f} / {j['completeness']:.3f} | "
                      f"{j['seconds_per_scene'] / p['seconds_per_scene']:.2f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
