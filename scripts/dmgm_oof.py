"""DMGM recipes compared by out-of-fold F1 over folds of whole runs of 069-083 (reduced scale).

Per fold: train on the other folds' runs; the fold's runs split into two halves by whole runs,
θ fit on one half and F1 counted on the other, both ways; the fold's counts pool both halves.
Dev runs 084-087 are never read. Training resumes from ``OUT/<recipe>/<fold>/last.pt`` and a
finished fold's figures are kept, so a killed run restarted with the same command goes on.

    python scripts/dmgm_oof.py src/coid/configs/dmgm.yaml --epochs 8 --out runs/oof
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

# fold -> (its two halves, by whole runs); ~1,050 pairs per fold
FOLDS = {"A": ("069,071,077", "072,078,080"), "B": ("070,075,081,083", "073,076,079,082")}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("config", help="a training config (its model: block is the recipe)")
    p.add_argument("--set", action="append", default=[], help="key=value into the config")
    p.add_argument("--epochs", type=int, default=8)
    p.add_argument("--method", default="dmgm", help="the matcher that decides (default dmgm)")
    p.add_argument("--out", required=True)
    p.add_argument("--name", help="recipe name (default: the config's file name)")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--early-stop", type=int, default=0, metavar="PATIENCE",
                   help="early stopping: two of the fold's training runs become its dev runs")
    args = p.parse_args()

    import torch

    from coid.data.npz import load
    from coid.eval.protocol import evaluate
    from coid.matchers.registry import get_matcher
    from coid.train.cli import load_config
    from coid.train.loop import train

    torch.set_num_threads(args.threads)
    name = args.name or Path(args.config).stem
    root = Path(args.out) / name
    data = None
    results = {}
    for fold, halves in FOLDS.items():
        done = root / fold / "oof.json"
        if done.exists():
            results[fold] = json.loads(done.read_text())
            continue
        others = ",".join(h for f, hs in FOLDS.items() if f != fold for h in hs)
        stop = ["dev_runs="]
        if args.early_stop:  # the roles stay disjoint: two training runs decide when to stop
            runs = others.split(",")
            others, held = ",".join(runs[:-2]), ",".join(runs[-2:])
            stop = [f"dev_runs={held}", f"early_stop_patience={args.early_stop}", "dev_every=1"]
        cfg = load_config(args.config, [*args.set, f"train_runs={others}", *stop,
                                        f"epochs={args.epochs}", f"out={root / fold}",
                                        f"threads={args.threads}", "tensorboard=false",
                                        "progress=false"])
        ckpt = train(cfg)["checkpoint"]  # best.pt under early stopping
        data = data or load(cfg["data"])
        m = get_matcher(args.method, checkpoint=ckpt)
        counts, thetas = [0, 0, 0], []
        for fit, report in (halves, halves[::-1]):
            s = evaluate(m, data.select(report), data.select(fit), n_boot=0, breakdown=False,
                         show=False).summary
            counts = [c + s[k] for c, k in zip(counts, ("n_correct", "n_retrieved", "n_truth"))]
            thetas.append(s["threshold"])
        c, n, g = counts
        prec, rec = c / max(n, 1), c / max(g, 1)
        results[fold] = {"f1": 2 * prec * rec / max(prec + rec, 1e-12), "precision": prec,
                         "recall": rec, "counts": counts, "thetas": thetas,
                         "train_runs": others, "epochs": args.epochs}
        done.write_text(json.dumps(results[fold]))
    mean = sum(r["f1"] for r in results.values()) / len(results)
    print(json.dumps({"recipe": name, "method": args.method, "mean_oof_f1": mean,
                      "folds": results}))


if __name__ == "__main__":
    main()
