"""``coid train CONFIG.yaml [--set key=value ...] [--export PATH]`` and ``coid fit-coid``: the
logic behind the two commands.

``--set`` takes dotted keys into the config (``--set model.steps=0 --set epochs=30``); values are
read as YAML scalars, so ``true``, ``1e-3`` and ``069-083`` mean what they look like.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from coid.data.jsonio import dumps
from coid.data.types import DataError


def apply_sets(cfg: dict, sets: list[str]) -> dict:
    import yaml  # the 'train' extra; imported only when training

    for item in sets or []:
        key, sep, value = item.partition("=")
        if not sep or not key or "" in key.split("."):
            raise DataError(f"--set {item!r}: expected key=value (dotted for model keys: "
                            "model.steps=0)")
        node = cfg
        *parents, leaf = key.split(".")
        for p in parents:
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                raise DataError(f"--set {item!r}: '{p}' is not a section of the config")
        try:
            parsed = yaml.safe_load(value)
        except yaml.YAMLError as e:
            raise DataError(f"--set {item!r}: the value is not a YAML scalar "
                            f"({str(e).splitlines()[0]})") from None
        if isinstance(parsed, str):  # YAML 1.1 reads 1e-4 (no dot) as a string
            try:
                parsed = float(parsed)
            except ValueError:
                pass
        # run specs such as 069-083 must stay strings
        node[leaf] = value if leaf.endswith("runs") else parsed
    return cfg


def load_config(path: str | None, sets: list[str] | None = None) -> dict:
    import yaml

    from coid.train.loop import merge_config

    cfg = {}
    if path:
        try:
            with open(path) as f:
                cfg = yaml.safe_load(f) or {}
        except OSError as e:
            raise DataError(f"{path}: cannot be read ({e.strerror})") from None
        except yaml.YAMLError as e:
            raise DataError(f"{path}: not YAML ({' '.join(str(e).split())})") from None
        if not isinstance(cfg, dict):
            raise DataError(f"{path}: a training config is a mapping of keys, got "
                            f"{type(cfg).__name__}")
        for key in ("data", "extra_train_data"):
            if cfg.get(key) and isinstance(cfg[key], str) and not Path(cfg[key]).is_absolute():
                # the config's data paths are relative to the config, wherever it is run from
                cfg[key] = os.path.normpath(Path(path).parent / cfg[key])
    return merge_config(apply_sets(cfg, sets), where=path or "the training config")


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("train", help="train DMGM or a baseline (the config's arch: dmgm, "
                              "gcn-gm, dgmc, bdgm) from a YAML config")
    p.add_argument("config", help="YAML config (see src/coid/configs/*.yaml)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config key (dotted for model keys: model.steps=0)")
    p.add_argument("--export", metavar="PATH",
                   help="after training, write a shipped checkpoint (fp16, threshold fit on the "
                   "training runs)")
    p.set_defaults(func=run)

    p = subparsers.add_parser("fit-coid", help="fit the coid matcher's learned parts on "
                              "training runs")
    p.add_argument("data")
    p.add_argument("--runs", help="training runs, e.g. 069-083")
    p.add_argument("--out", required=True, help="the weights file to write (.npz)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--drop-feature", action="append", metavar="NAME",
                   help="an ablation: the MLPs ignore this candidate feature (repeatable; names "
                   "in coid.matchers.scorer.FEATURES, e.g. s_app, hog_cos)")
    p.add_argument("--add-feature", action="append", metavar="NAME",
                   choices=("view_out",),  # coid.matchers.scorer.OPTIONAL
                   help="an optional candidate feature the MLPs also read (repeatable): "
                   "view_out, degrees outside the other vehicle's view")
    p.add_argument("--spread-data", metavar="DATA",
                   help="simulated pairs with the sensors' clean poses (coid simulate): the pose "
                   "spreads are calibrated on them, per axis, to hold 68 %% of the errors "
                   "against the clean poses (default: on the training runs against the pose "
                   "fit on their true pairs, never below 1)")
    p.add_argument("--rank-data", action="append", metavar="DATA",
                   help="simulated pairs (coid simulate) the no-GNSS pose re-rankings also "
                   "learn from besides the training runs, for encounters those lack "
                   "(repeatable)")
    p.set_defaults(func=run_fit_coid)
    return p


def run_fit_coid(args) -> int:
    from coid.data.npz import load
    from coid.train.coid_fit import fit

    drop = tuple(args.drop_feature or ())
    spread = load(args.spread_data) if args.spread_data else None
    rank = tuple(load(d) for d in args.rank_data or ())
    print(dumps(fit(load(args.data).select(args.runs), args.out, seed=args.seed, drop=drop,
                    add=tuple(args.add_feature or ()), spread=spread, rank=rank), indent=1))
    return 0


def run(args) -> int:
    from coid.train.loop import train

    cfg = load_config(args.config, args.set)
    if cfg["epochs"] == 0:
        raise DataError("epochs 0: nothing to train, and no checkpoint would be written")
    result = train(cfg)
    if not Path(result["checkpoint"]).is_file():
        raise DataError(f"no checkpoint was written at {result['checkpoint']}")
    print(dumps({"checkpoint": result["checkpoint"], "seconds": result["seconds"],
                 "last": result["history"][-1] if result["history"] else None}))
    if getattr(args, "export", None):
        from coid.train.export import export

        print(dumps(export(result["checkpoint"], args.export, show=False)))
    return 0


def main(argv=None) -> int:  # the torchrun entry: python -m coid.train.cli CONFIG.yaml ...
    parser = argparse.ArgumentParser(prog="coid")
    sub = parser.add_subparsers(required=True)
    add_parser(sub)
    args = parser.parse_args(["train", *(argv if argv is not None else __import__("sys").argv[1:])])
    return args.func(args)


if __name__ == "__main__":
    raise SystemExit(main())
