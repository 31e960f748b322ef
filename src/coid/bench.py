"""``coid bench --method NAME [--json]``: single-pair latency and batched throughput on this CPU.

Pairs are CAD-sized synthetic ones (9 objects each, 900-d features) unless ``--data`` gives real
ones. The floor is the network's dense matrix products alone, at the same shapes, timed in the
same run: what the batched figure could reach if everything but the matmuls were free.
"""

from __future__ import annotations

import time

import numpy as np

from coid.data.jsonio import dumps
from coid.data.types import Observation, Pair
from coid.matchers.cli import method_help


def synthetic_pairs(n_pairs: int, n: int = 9, seed: int = 0) -> list[Pair]:
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n_pairs):
        obs = []
        for side in range(2):
            pos = np.stack([rng.uniform(-20, 20, n), rng.uniform(1, 2, n),
                            rng.uniform(5, 50, n)], 1).astype(np.float32)
            ids = np.arange(n) if side == 0 else rng.permutation(np.arange(n // 3, n + n // 3))
            obs.append(Observation(features=rng.random((n, 900)).astype(np.float16), pos=pos,
                                   pos_world=pos + 100, label=np.full(n, 2, np.int16),
                                   object_id=ids))
        out.append(Pair(obs[0], obs[1], k))
    return out


def _best(fn, repeat: int) -> float:
    """Median seconds of ``fn`` over ``repeat`` calls, after one warm-up."""
    fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def matmul_floor(model, pairs: list[Pair]) -> float:
    """Seconds for the dense matrix products of one forward pass over ``pairs``."""
    import torch

    cfg = model.cfg
    N = sum(len(p.a) + len(p.b) for p in pairs)
    B = len(pairs)
    n = max(len(p.a) for p in pairs)
    m = max(len(p.b) for p in pairs)
    c = cfg.hidden * cfg.heads
    x = torch.randn(N, cfg.in_dim)
    w1 = torch.randn(cfg.in_dim, 4 * c)  # q, k, v and the root weight of layer 1
    h1 = torch.randn(N, c)
    w2 = torch.randn(c, 3 * c + cfg.hidden)
    H, Hp = torch.randn(B, n, cfg.hidden), torch.randn(B, m, cfg.hidden)
    D = torch.randn(B * n * m, cfg.r)
    wphi = torch.randn(cfg.r, cfg.r)
    u = torch.randn(N, cfg.r)
    wpsi2 = torch.randn(cfg.r, 4 * cfg.r)

    def run():
        x @ w1
        h1 @ w2
        H @ Hp.transpose(1, 2)
        for _ in range(cfg.steps):
            D @ wphi
            for _ in range(cfg.psi2_layers):
                u @ wpsi2

    with torch.no_grad():
        return _best(run, 5)


def gnss_ratio(pairs: list[Pair], seconds: float) -> float | None:
    """The method's batched pairs/s over ``gnss``'s on the same pairs, timed now (None where
    the pairs have no world positions)."""
    from coid.matchers.registry import get_matcher

    if any(p.a.pos_world is None or p.b.pos_world is None for p in pairs):
        return None
    gnss = get_matcher("gnss")
    # gnss takes milliseconds a batch: more repeats keep its median steady on shared cores
    base = _best(lambda: [gnss.decide(p, gnss.threshold) for p in gnss.prepare_many(pairs)], 21)
    return base / seconds


def cpu_text() -> str:
    """The CPU model and its vector extensions, for reading a speed beside another's."""
    from coid.data.cpu import cpu_model_and_flags

    model, flags = cpu_model_and_flags()
    wanted = ("sse4_2", "avx", "avx2", "fma", "avx512f", "avx512_vnni", "amx_tile")
    return f"{model} [{' '.join(f for f in wanted if f in flags)}]"


def bench(method: str, n_batch: int = 256, repeat: int = 20, data=None, checkpoint=None,
          threads: int | None = None) -> dict:
    from coid.matchers.registry import get_matcher

    if threads:
        import torch

        torch.set_num_threads(threads)
    kwargs = {"checkpoint": checkpoint} if checkpoint else {}
    matcher = get_matcher(method, **kwargs)
    if data is not None:
        from coid.data.npz import load

        ps = load(data)
        pairs = [p for _, p in zip(range(n_batch), ps.pairs(), strict=False)]
    else:
        pairs = synthetic_pairs(n_batch)
    one = pairs[0]
    single = _best(lambda: matcher.decide(matcher.prepare(one), matcher.threshold), repeat)
    batched = _best(lambda: [matcher.decide(p, matcher.threshold)
                             for p in matcher.prepare_many(pairs)], 3)
    out = {"method": method, "single_pair_ms": 1000 * single,
           "batched_pairs_per_s": len(pairs) / batched, "floor_pairs_per_s": None,
           "batch": len(pairs), "gnss_ratio": gnss_ratio(pairs, batched), "cpu": cpu_text()}
    if hasattr(matcher, "model") and getattr(matcher, "arch", None) == "dmgm":
        # the floor models DMGM's products; the baselines report none
        out["floor_pairs_per_s"] = len(pairs) / matmul_floor(matcher.model, pairs)
        out.update(dmgm_variants(matcher, pairs, repeat))
    return out


def dmgm_variants(matcher, pairs: list[Pair], repeat: int) -> dict:
    """DMGM under ONNX Runtime (where the deploy extra is installed) and, where the CPU has
    AMX, under bf16 autocast, timed in the same run as torch's fp32 figures."""
    from coid.data.cpu import cpu_flags

    out = {"onnx_single_pair_ms": None, "onnx_batched_pairs_per_s": None,
           "bf16_batched_pairs_per_s": None}
    variants = []
    try:
        import onnxruntime  # noqa: F401

        variants.append(("onnx", {"runtime": "onnx"}))
    except ImportError:
        pass
    if "amx_bf16" in cpu_flags() and matcher.options["runtime"] == "torch":
        variants.append(("bf16", {"precision": "bf16"}))
    for key, options in variants:
        m = matcher.with_options(**options)
        if key == "onnx":
            out["onnx_single_pair_ms"] = 1000 * _best(
                lambda m=m: m.decide(m.prepare(pairs[0]), m.threshold), repeat)
        out[f"{key}_batched_pairs_per_s"] = len(pairs) / _best(
            lambda m=m: [m.decide(p, m.threshold) for p in m.prepare_many(pairs)], 3)
    return out


def bench_train(method: str, n_batch: int = 64, steps: int = 5, data=None, checkpoint=None,
                threads: int | None = None, n_pairs: int = 256) -> dict:
    """Training pairs/s of ``method``'s network: collate, forward, MSE loss, backward and an
    Adam step per batch of ``n_batch`` pairs, median over ``steps`` batches, in fp32 and, where
    the CPU has AMX, under bf16 autocast, timed in the same run."""
    import torch

    from coid.data.cpu import cpu_flags
    from coid.matchers.registry import get_matcher
    from coid.models.common import LOSSES, collate, pair_item
    from coid.train.loop import train_step

    if threads:
        torch.set_num_threads(threads)
    matcher = get_matcher(method, **({"checkpoint": checkpoint} if checkpoint else {}))
    if data is not None:
        from coid.data.npz import load

        pairs = [p for _, p in zip(range(n_pairs), load(data).pairs(), strict=False)]
    else:
        pairs = synthetic_pairs(n_pairs)
    items = [pair_item(p, matcher.cfg, need_world=getattr(matcher.cfg, "gnss", False))
             for p in pairs]
    model = matcher.model.train()
    opt = torch.optim.Adam(model.parameters(), lr=1e-4)
    flags = cpu_flags()
    out = {"method": method, "train_batch": n_batch,
           "cpu_flags": sorted(f for f in flags if f.startswith(("amx", "avx512")))}
    for key, bf16 in (("train_pairs_per_s", False), ("train_pairs_per_s_bf16", True)):
        if bf16 and "amx_bf16" not in flags:
            out[key] = None
            continue
        def step(k=[0], bf16=bf16):  # noqa: B006 - k counts the batches taken
            idx = [(k[0] * n_batch + i) % len(items) for i in range(n_batch)]
            k[0] += 1
            train_step(model, model, collate([items[i] for i in idx]), opt, LOSSES["mse"], bf16)

        out[key] = n_batch / _best(step, steps)
    out["bf16_speedup"] = (out["train_pairs_per_s_bf16"] / out["train_pairs_per_s"]
                           if out["train_pairs_per_s_bf16"] else None)
    return out


def add_parser(subparsers):
    from coid.data.argtypes import at_least

    p = subparsers.add_parser("bench", help="single-pair latency and batched pairs/s")
    p.add_argument("--method", required=True, help=method_help())
    p.add_argument("--checkpoint")
    p.add_argument("--data", help="time real pairs from this file (default: synthetic 9-object)")
    p.add_argument("--batch", type=at_least(1), help="pairs per batch (default 256; 64 with "
                   "--train, the shipped configs' training batch)")
    p.add_argument("--threads", type=at_least(1), help="torch CPU threads")
    p.add_argument("--train", action="store_true", help="training pairs/s instead (forward, "
                   "backward, Adam step; fp32, and bf16 autocast where the CPU has AMX)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    if args.train:
        r = bench_train(args.method, args.batch or 64, data=args.data,
                        checkpoint=args.checkpoint, threads=args.threads)
        if args.json:
            print(dumps(r))
        else:
            bf = r["train_pairs_per_s_bf16"]
            bf_text = (f", bf16 autocast {bf:.1f} pairs/s ({r['bf16_speedup']:.2f}x)" if bf
                       else ", no AMX: bf16 not timed")
            print(f"{r['method']} training, batches of {r['train_batch']}: fp32 "
                  f"{r['train_pairs_per_s']:.1f} pairs/s{bf_text}; CPU flags "
                  f"{' '.join(r['cpu_flags']) or 'none of amx/avx512'}")
        return 0
    r = bench(args.method, args.batch or 256, data=args.data, checkpoint=args.checkpoint,
              threads=args.threads)
    if args.json:
        print(dumps({k: r[k] for k in ("method", "single_pair_ms", "batched_pairs_per_s",
                                        "floor_pairs_per_s", "gnss_ratio", "cpu",
                                        "onnx_single_pair_ms", "onnx_batched_pairs_per_s",
                                        "bf16_batched_pairs_per_s") if k in r}))
    else:
        floor = "n/a" if r["floor_pairs_per_s"] is None else f"{r['floor_pairs_per_s']:.0f}"
        print(f"{r['method']}: one pair {r['single_pair_ms']:.2f} ms; batches of {r['batch']}: "
              f"{r['batched_pairs_per_s']:.0f} pairs/s (matmul floor {floor} pairs/s)")
        if r.get("onnx_batched_pairs_per_s"):
            print(f"  onnxruntime: one pair {r['onnx_single_pair_ms']:.2f} ms, "
                  f"{r['onnx_batched_pairs_per_s']:.0f} pairs/s")
        if r.get("bf16_batched_pairs_per_s"):
            print(f"  bf16 autocast: {r['bf16_batched_pairs_per_s']:.0f} pairs/s")
        if r["gnss_ratio"] is not None:
            print(f"  {r['gnss_ratio']:.3g} x gnss's pairs/s, timed in this run; {r['cpu']}")
    return 0
