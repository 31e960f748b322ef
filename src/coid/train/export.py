"""From a training checkpoint to a shipped one: fp16 weights, the threshold fit on training runs.

The threshold (DMGM's θ, the baselines' τ or u_max) is the argmax of pooled F1 (the protocol's
``calibrate``) on the config's ``calibrate_runs`` if set, else on the training runs; never on dev.
"""

from __future__ import annotations

import torch

from coid.data.npz import load
from coid.eval.protocol import calibrate
from coid.matchers.registry import arch_matcher_class, arch_of, build_network
from coid.models.checkpoint import FORMAT, load_checkpoint, save_atomic


def export(train_ckpt, dest, data=None, calib_runs: str | None = None, show: bool = True) -> dict:
    """Write the shipped checkpoint ``dest``; returns its metrics."""
    ck = load_checkpoint(train_ckpt)
    cfg = ck["train"]
    arch = arch_of(ck)
    model = build_network(arch, ck["model"], stored=True)
    model.load_state_dict(ck["state_dict"])
    # fit the threshold with the fp16-rounded weights, the ones that ship
    half = {k: v.half() if v.is_floating_point() else v for k, v in model.state_dict().items()}
    model.load_state_dict({k: v.float() if v.is_floating_point() else v for k, v in half.items()})
    ps = load(data or cfg["data"])
    runs = calib_runs or cfg.get("calibrate_runs") or cfg["train_runs"]
    matcher = arch_matcher_class(arch)(model=model)
    if not getattr(model.cfg, "gnss", True) and "gnss_prior" in matcher.options:
        matcher = matcher.with_options(gnss_prior=False)  # as dmgm-nognss decides
    fit = calibrate(matcher, ps.select(runs), show)
    key = model.cfg.threshold_key
    mcfg = dict(ck["model"], **{key: fit["threshold"]})
    metrics = {key: fit["threshold"], f"{key}_fit_runs": runs, f"{key}_fit_f1": fit["f1"],
               "epochs": ck["epoch"], "train_seconds": ck["seconds"], "last_epoch": ck["metrics"]}
    save_atomic({"format": FORMAT, "arch": arch, "model": mcfg, "train": cfg, "state_dict": half,
                 "metrics": metrics, "code_version": ck["code_version"]}, dest)
    return metrics


if __name__ == "__main__":  # python -m coid.train.export TRAIN_CKPT DEST
    import sys

    torch.set_num_threads(2)
    print(export(sys.argv[1], sys.argv[2]))
