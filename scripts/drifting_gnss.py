"""CAD with GNSS errors that drift over a run instead of being drawn afresh each frame.

In CAD each frame's GNSS error is drawn anew (the true correction's lag-1 autocorrelation
between consecutive frames is about 0 on runs 069-083), so nothing can be carried over frames;
a real receiver's error drifts. This writes a copy of the pair set with each pair's recorded
relative error removed (a rigid x-y fit of its true pairs, as the report's GNSS-noise study)
and a fresh error per vehicle that follows a Gauss-Markov process over the run's frames
(``perturb.markov_gnss_normals``): N(0, SIGMA) per axis and N(0, YAW) degrees, as the paper's
receiver, correlation time TAU frames. Usage:
python scripts/drifting_gnss.py DATA OUT [--tau 100] [--sigma 1.2] [--yaw 0.2] [--seed 0]
python scripts/drifting_gnss.py DATA --autocorrelation [--runs 069-083]: per run, the lag-1
autocorrelation (consecutive frames) of each pair's true correction, the mean b - a of its true
pairs' world positions.
"""

from __future__ import annotations

import argparse

import numpy as np

from coid.data import perturb
from coid.data.npz import PairSet, load, save, to_arrays


def autocorrelation(ps) -> None:
    rows: dict[str, list] = {}
    for p in ps.pairs():
        gt = p.ground_truth()
        if len(gt) and str(p.frame).isdigit():
            d = (p.b.world_xy[gt[:, 1]] - p.a.world_xy[gt[:, 0]]).mean(0)
            rows.setdefault(p.run, []).append((int(p.frame), d))
    for run, v in sorted(rows.items()):
        v.sort(key=lambda x: x[0])
        f, d = np.array([x[0] for x in v]), np.array([x[1] for x in v], np.float64)
        ok = np.diff(f) == 1
        if ok.sum() < 5:
            print(f"{run}: fewer than 5 consecutive frames")
            continue
        c = [np.corrcoef(d[:-1][ok, k], d[1:][ok, k])[0, 1] for k in (0, 1)]
        print(f"{run}: {ok.sum()} consecutive frames, lag-1 autocorrelation x {c[0]:+.2f} "
              f"y {c[1]:+.2f}, std x {d[:, 0].std():.2f} y {d[:, 1].std():.2f} m")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("data")
    ap.add_argument("out", nargs="?")
    ap.add_argument("--autocorrelation", action="store_true")
    ap.add_argument("--runs")
    ap.add_argument("--tau", type=float, default=100.0, help="frames (10 FPS: 100 = 10 s)")
    ap.add_argument("--sigma", type=float, default=1.2)
    ap.add_argument("--yaw", type=float, default=0.2)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    ps = load(args.data)
    if args.autocorrelation:
        return autocorrelation(ps.select(args.runs) if args.runs else ps)
    if args.out is None:
        ap.error("give OUT, or --autocorrelation")
    arrays = to_arrays(ps)
    pairs = list(ps.pairs())
    runs = np.array([p.run for p in pairs])
    frames = np.array([float(p.frame) for p in pairs])
    ref, _ = perturb.gnss_reference(arrays)
    centres = perturb.camera_poses(ref)[1]
    z = perturb.markov_gnss_normals(ref, runs, frames, args.tau, args.seed)
    out = perturb.add_gnss_noise(ref, args.sigma, args.yaw, z, centres)
    PairSet(out, args.out, feature_dim=None)
    save(args.out, out)
    print(f"wrote {args.out}: {len(pairs)} pairs, GNSS error drifting with tau {args.tau:g} "
          f"frames, sigma {args.sigma:g} m, yaw {args.yaw:g} deg")


if __name__ == "__main__":
    main()
