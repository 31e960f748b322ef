"""Training the networks: ``train(config)``, resumable and deterministic.

A config is a dict (from YAML) of the ``TRAIN_DEFAULTS`` keys plus ``model:``, the fields of the
config of ``arch`` (dmgm: DmgmConfig, the default; gcn-gm, dgmc, bdgm: the networks of
``coid.matchers.registry``).
Each epoch ends with ``<out>/last.pt`` written atomically (weights, optimizer, RNG states, history,
config, code version), so a killed run restarted with the same command continues exactly where
the last complete epoch left it; within an epoch, a checkpoint every ``checkpoint_minutes``
also records the next batch, so a run of hour-long epochs loses minutes, not the epoch. Under
``torchrun`` (WORLD_SIZE > 1) each process takes its share of every batch and
DistributedDataParallel averages the gradients (gloo on CPU, nccl on GPUs).
"""

from __future__ import annotations

import copy
import os
import random
import time
from pathlib import Path

import numpy as np
import torch
import torch.distributed as dist
from tqdm import tqdm

from coid.data.cpu import cpu_flags
from coid.data.jsonio import dumps
from coid.data.npz import load
from coid.data.progress import disabled_by_env
from coid.data.types import DataError
from coid.eval.protocol import evaluate, fit_threshold
from coid.matchers.registry import arch_matcher_class, arch_of, check_arch, network_class
from coid.models.checkpoint import FORMAT, code_version, load_checkpoint, save_atomic
from coid.models.common import LOSSES, collate, pair_item
from coid.train.augment import AUG_DEFAULTS
from coid.train.stream import TrainPairs

TRAIN_DEFAULTS = {
    "arch": "dmgm",
    "data": "cad-val.npz",
    "train_runs": "069-083",
    "dev_runs": "084-087",
    # runs the shipped threshold is fit on (--export); empty: the training runs. Runs held out of
    # training give a threshold that is not fit to the network's over-confidence on its own data.
    "calibrate_runs": "",
    "epochs": 60,
    "batch_size": 500,
    "lr": 1e-3,
    "loss": "mse",
    "seed": 0,
    "out": "runs/dmgm",
    "threads": 2,
    "dev_every": 1,  # epochs between dev evaluations (monitoring only, never selection)
    "resume": True,
    "tensorboard": True,
    "progress": True,
    "max_pairs": 0,  # >0: only the first pairs of each split (smoke tests)
    # bf16 autocast of the forward pass: "auto" where the CPU has AMX (amx_bf16), "bf16", "off"
    "autocast": "off",
    # minutes between mid-epoch checkpoints (an epoch of 60k pairs is hours); 0: epoch ends only
    "checkpoint_minutes": 5.0,
    # augmentation drawn afresh per epoch (coid.train.augment); 0: none
    **AUG_DEFAULTS,
    # >0: stop after this many epochs without a better dev F1 (dev_runs disjoint from training,
    # dev_every 1) and keep the best epoch's weights as <out>/best.pt, the run's checkpoint
    "early_stop_patience": 0,
    # what it watches: dev_f1_fit, the dev F1 at the θ best on dev (θ is refit at export anyway),
    # or dev_f1, at the config's θ
    "early_stop_metric": "dev_f1_fit",
    # a pair file or shard directory (coid simulate's DIR/train) whose pairs all join training
    "extra_train_data": "",
}


def use_bf16(mode: str) -> bool:
    """Whether ``autocast`` mode runs the forward pass in bf16 on this CPU."""
    if mode not in ("auto", "bf16", "off"):
        raise DataError(f"autocast is auto, bf16 or off, got {mode!r}")
    return mode == "bf16" or (mode == "auto" and "amx_bf16" in cpu_flags())


def train_step(net, model, b, opt, loss_fn, bf16: bool) -> float:
    """One optimiser step on batch ``b``; the forward pass under bf16 autocast if asked."""
    with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
        out_b = net(b)
        loss = sum(loss_fn(out_b[k].float(), b) for k in model.loss_keys)
    opt.zero_grad(set_to_none=True)
    loss.backward()
    opt.step()
    return loss.item()


def merge_config(cfg: dict | None, where: str = "the training config") -> dict:
    """Defaults, overlaid with ``cfg``; unknown keys, and values of another type than the
    default's, are refused (DataError, one line)."""
    cfg = copy.deepcopy(cfg or {})
    model = cfg.pop("model", {}) or {}
    unknown = set(cfg) - set(TRAIN_DEFAULTS)
    if unknown:
        raise DataError(f"{where}: unknown training config keys {sorted(unknown)}; known: "
                        f"{', '.join(TRAIN_DEFAULTS)}, model")
    for key, value in cfg.items():
        want = type(TRAIN_DEFAULTS[key])
        ok = isinstance(value, want) and not (want is not bool and isinstance(value, bool))
        if want is float and isinstance(value, int) and not isinstance(value, bool):
            ok = True
        if not ok:
            raise DataError(f"{where}: '{key}' takes {want.__name__}, got {value!r}")
        least = 1 if key in ("batch_size", "dev_every") else 0
        if want in (int, float) and value < least:
            raise DataError(f"{where}: '{key}' must be >= {least}, got {value}")
    if cfg.get("aug_drop", 0.0) >= 1:
        raise DataError(f"{where}: 'aug_drop' is a probability below 1, got {cfg['aug_drop']}")
    if cfg.get("early_stop_patience", 0) and (not cfg.get("dev_runs", "084-087")
                                              or cfg.get("dev_every", 1) != 1):
        raise DataError(f"{where}: early_stop_patience needs dev_runs and dev_every 1")
    if cfg.get("early_stop_metric", "dev_f1_fit") not in ("dev_f1_fit", "dev_f1"):
        raise DataError(f"{where}: early_stop_metric is dev_f1_fit or dev_f1, got "
                        f"{cfg['early_stop_metric']!r}")
    if cfg.get("loss", "mse") not in LOSSES:
        raise DataError(f"{where}: loss {cfg['loss']!r} is one of {', '.join(LOSSES)}")
    if not isinstance(model, dict):
        raise DataError(f"{where}: 'model' is a mapping of the network's keys")
    out = {**TRAIN_DEFAULTS, **cfg}
    try:
        out["model"] = network_class(check_arch(out["arch"])).Config.from_dict(model).to_dict()
    except (ValueError, TypeError) as e:
        raise DataError(f"{where}: {e}") from None
    return out


def load_items(data, runs: str, model_cfg, max_pairs: int = 0):
    """(pairs, their network inputs) of the runs ``runs``."""
    ps = (load(data) if isinstance(data, (str, os.PathLike)) else data).select(runs)
    pairs = list(ps.pairs())
    if max_pairs:
        pairs = pairs[:max_pairs]
    return pairs, [pair_item(p, model_cfg) for p in pairs]


@torch.no_grad()
def dev_f1(model, arch: str, pairs: list, items: list, threshold: float,
           batch: int = 256, fit: bool = False) -> dict:
    """Pooled precision, recall, F1 on the dev pairs at a fixed threshold, decided by the arch's
    matcher through the evaluation engine; with ``fit``, also the F1 at the threshold best on
    these pairs (``f1_fit``, ``theta_fit``), which early stopping may watch."""
    was = model.training
    matcher = arch_matcher_class(arch)(model=model)  # puts the model in eval mode
    prepared = []
    for i in range(0, len(items), batch):
        prepared.extend(matcher.outputs(collate(items[i:i + batch])))
    s = evaluate(matcher, pairs, threshold=threshold, n_boot=0, breakdown=False, show=False,
                 prepared=prepared).summary
    out = {k: float(s[k]) for k in ("precision", "recall", "f1")}
    if fit:
        best = fit_threshold(matcher, pairs, prepared)
        out.update(f1_fit=best["f1"], theta_fit=best["threshold"])
    model.train(was)
    return out


def stored_out(out) -> str:
    """``out`` as a checkpoint's config records it: relative to the working directory where it
    lies below it, else its last part, so that no machine's absolute path ships in a file."""
    path, here = Path(out).resolve(), Path.cwd().resolve()
    return str(path.relative_to(here)) if path.is_relative_to(here) else path.name


def _rng_state() -> dict:
    st = np.random.get_state()
    return {"torch": torch.get_rng_state(), "numpy": [st[1].tolist(), int(st[2])],
            "python": [list(v) if isinstance(v, tuple) else v for v in random.getstate()]}


def _set_rng_state(s: dict) -> None:
    torch.set_rng_state(s["torch"])
    np.random.set_state(("MT19937", np.array(s["numpy"][0], np.uint32), s["numpy"][1]))
    version, inner, gauss = s["python"]
    random.setstate((version, tuple(inner), gauss))


def _seed(seed: int) -> None:
    torch.manual_seed(seed)
    np.random.seed(seed)
    random.seed(seed)


def _writer(cfg, rank):
    if not cfg["tensorboard"] or rank:
        return None
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:  # tensorboard is the optional 'train' extra
        return None
    return SummaryWriter(str(Path(cfg["out"]) / "tb"))


def train(config: dict | None = None, data=None, stop_after: int | None = None,
          stop_after_batches: int | None = None) -> dict:
    """Train; returns {"checkpoint": path, "history": [...], "seconds": ...}.

    ``data`` may be a PairSet that overrides ``config["data"]``; ``stop_after`` ends the run after
    that many epochs of this call, ``stop_after_batches`` after that many batches (to test
    resuming, as a kill would).
    """
    cfg = merge_config(config)
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    created = world > 1 and not dist.is_initialized()
    if created:
        dist.init_process_group("nccl" if torch.cuda.is_available() else "gloo")
    try:
        result = _train(cfg, world, rank, data, stop_after, stop_after_batches)
    except BaseException:
        if created:
            dist.destroy_process_group()
        raise
    if created:
        # the processes end together, and the group is torn down before exit: a process that
        # exits while its peer still evaluates can abort in the backend's teardown
        dist.barrier()
        dist.destroy_process_group()
    return result


def _train(cfg: dict, world: int, rank: int, data, stop_after, stop_after_batches) -> dict:
    if cfg["threads"]:
        torch.set_num_threads(int(cfg["threads"]))
    arch = cfg["arch"]
    mcfg = network_class(arch).Config.from_dict(cfg["model"])
    src = data if data is not None else cfg["data"]
    ps = load(src) if isinstance(src, (str, os.PathLike)) else src
    sets = [ps.select(cfg["train_runs"])]
    if cfg["extra_train_data"]:
        sets.append(load(cfg["extra_train_data"]))
    train_pairs = TrainPairs(sets, mcfg, cfg)
    dev_pairs, dev_items = (load_items(src, cfg["dev_runs"], mcfg, cfg["max_pairs"])
                            if cfg["dev_runs"] else ([], []))

    _seed(cfg["seed"])
    model = network_class(arch)(mcfg)
    opt = torch.optim.Adam(model.parameters(), lr=cfg["lr"])
    out = Path(cfg["out"])
    ck_path, best_path = out / "last.pt", out / "best.pt"
    patience = int(cfg["early_stop_patience"])
    start, history, spent, start_batch, start_losses = 0, [], 0.0, 0, []
    if cfg["resume"] and ck_path.exists():
        ck = load_checkpoint(ck_path)
        stored = network_class(arch_of(ck)).Config.from_checkpoint(ck["model"]).to_dict()
        if stored != cfg["model"] or arch_of(ck) != arch:
            raise ValueError(f"{ck_path} was trained with another model config; use a new 'out'")
        model.load_state_dict(ck["state_dict"])
        opt.load_state_dict(ck["optimizer"])
        _set_rng_state(ck["rng"])
        start, history, spent = ck["epoch"], ck["history"], ck["seconds"]
        start_batch, start_losses = ck.get("batch", 0), ck.get("losses", [])  # mid-epoch
    net = torch.nn.parallel.DistributedDataParallel(model) if world > 1 else model
    loss_fn = LOSSES[cfg["loss"]]
    bf16 = use_bf16(cfg["autocast"])
    writer = _writer(cfg, rank)
    bs = int(cfg["batch_size"])
    bar = tqdm(range(start, cfg["epochs"]), initial=start, total=cfg["epochs"], desc="train",
               disable=not cfg["progress"] or rank > 0 or disabled_by_env(), dynamic_ncols=True)
    done, batches, saved = 0, 0, time.perf_counter()
    every = 60.0 * float(cfg["checkpoint_minutes"])

    def state(epoch: int, seconds: float, row: dict, **partial) -> dict:
        return {"format": FORMAT, "arch": arch, "model": cfg["model"],
                "train": {**cfg, "out": stored_out(cfg["out"])},
                "state_dict": model.state_dict(), "optimizer": opt.state_dict(),
                "epoch": epoch, "rng": _rng_state(), "history": history, "seconds": seconds,
                "metrics": row, "code_version": code_version(), **partial}

    def result() -> dict:
        best = patience and best_path.exists()
        return {"checkpoint": str(best_path if best else ck_path), "history": history,
                "seconds": spent}

    for epoch in bar:
        if patience and _stale(history, cfg["early_stop_metric"]) >= patience:
            break  # stopped early (this run, or the one it resumes)
        t0 = time.perf_counter()
        model.train()
        # the order depends on (seed, epoch) only, so a resumed run sees the same batches
        perm = train_pairs.order(epoch)
        first, losses = (start_batch, list(start_losses)) if epoch == start else (0, [])
        for i in range(first, len(perm), bs):
            if len(perm[i:i + bs]) < world:  # every process must take the same steps
                continue
            idx = list(range(i, min(i + bs, len(perm))))[rank::world]
            b = collate(train_pairs.batch([perm[k] for k in idx], epoch))
            losses.append(train_step(net, model, b, opt, loss_fn, bf16))
            batches += 1
            now = time.perf_counter()
            if rank == 0 and every > 0 and now - saved >= every and i + bs < len(perm):
                save_atomic(state(epoch, spent + now - t0, history[-1] if history else {},
                                  batch=i + bs, losses=losses), ck_path)
                saved = now
            if stop_after_batches is not None and batches >= stop_after_batches:
                bar.close()
                return result()
        row = {"epoch": epoch + 1, "loss": float(np.mean(losses)) if losses else float("nan")}
        if dev_items and rank == 0 and ((epoch + 1) % cfg["dev_every"] == 0
                                        or epoch + 1 == cfg["epochs"]):
            thr = getattr(mcfg, mcfg.threshold_key)
            dev = dev_f1(model, arch, dev_pairs, dev_items, thr,
                         fit=bool(patience) and cfg["early_stop_metric"] == "dev_f1_fit")
            row.update({f"dev_{k}": v for k, v in dev.items()})
        spent += time.perf_counter() - t0
        row["seconds"] = spent
        history.append(row)
        if rank == 0:
            save_atomic(state(epoch + 1, spent, row), ck_path)
            if patience and _stale(history, cfg["early_stop_metric"]) == 0:
                save_atomic(state(epoch + 1, spent, row), best_path)
            saved = time.perf_counter()
            with open(out / "history.jsonl", "a") as f:
                f.write(dumps(row) + "\n")
            if writer:
                for k, v in row.items():
                    if k != "epoch":
                        writer.add_scalar(k, v, epoch + 1)
                writer.flush()
        bar.set_postfix(loss=f"{row['loss']:.4f}",
                        dev_f1=f"{history[-1].get('dev_f1', float('nan')):.3f}")
        done += 1
        if stop_after is not None and done >= stop_after:
            break
    bar.close()
    if writer:
        writer.close()
    return result()


def _stale(history: list, metric: str) -> int:
    """Epochs since the best ``metric`` (the first best where tied); 0 where the last is best."""
    f1 = [r.get(metric, float("-inf")) for r in history]
    return len(f1) - 1 - int(np.argmax(f1)) if f1 else 0
