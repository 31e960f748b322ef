"""``coid bench``: single-pair latency, batched throughput and their floor on this CPU; with
``--objects``, time and peak memory as the scene grows.

Pairs are CAD-sized synthetic ones (9 objects each, 900-d features) unless ``--data`` gives real
ones. Every figure comes with its yardstick timed in the same run, since the cores may be shared:
a network's floor (``FLOORS``: its dense matrix products alone at the same shapes, timed right
before and after it) and, for every method, ``gnss`` on the same pairs. Another runtime of a
method (``RUNTIMES``) or another network's floor is one entry there.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time

import numpy as np

from coid.data.jsonio import dumps
from coid.data.packed import WIRES, observation_to_dict
from coid.data.types import Observation, Pair
from coid.matchers.cli import method_help

SINGLE_PAIRS = 200  # latency: median and p95 over this many pairs, each timed once
OBJECTS = (10, 50, 100, 500, 2000)
SCALE_METHODS = ("gnss", "hog", "gnss-consensus", "geometric-nognss", "coid", "coid-nognss")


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


def median_seconds(fn, repeat: int, clock=time.perf_counter) -> float:
    """Median seconds of ``fn`` over ``repeat`` calls, after one warm-up, by ``clock`` (wall
    time; ``time.process_time``: this process's CPU time, the figure to read on shared cores)."""
    fn()
    times = []
    for _ in range(repeat):
        t0 = clock()
        fn()
        times.append(clock() - t0)
    return float(np.median(times))


def median_times(fn, repeat: int) -> tuple[float, float]:
    """Median (wall, process CPU) seconds of ``fn`` over ``repeat`` calls, after one warm-up."""
    fn()
    wall, cpu = [], []
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return float(np.median(wall)), float(np.median(cpu))


def matmul_floor(model, batches: list[list[Pair]], cpu: list | None = None) -> float:
    """Seconds for the dense matrix products of one forward pass over each of ``batches`` (the
    pairs as the matcher's network runs them, ``network_batches``): every attention layer's
    query, key, value and root projections at its own input and output widths (read off the
    network) on the batch's objects, the final Linear layers, H H'ᵀ and, per consensus step,
    φ's first Linear on every candidate pair's difference, at the batch's padded sizes. Wall
    seconds; ``cpu`` collects the CPU seconds too."""
    import torch

    cfg = model.cfg

    def widths(net):  # (input, output) of each layer's projections, then its final Linear
        lins = [(c.lin_query, c.lin_key, c.lin_value, c.lin_skip) for c in net.convs]
        lins += [(net.final,)] if net.final_linear else []
        return [(ls[0].weight.shape[1], sum(lin.weight.shape[0] for lin in ls)) for ls in lins]

    # one set of weights for every batch, as the network has
    w_psi = [torch.randn(i, o) for i, o in widths(model.psi)]
    w_psi2 = [torch.randn(i, o) for i, o in widths(model.psi2)] if cfg.steps else []
    wphi = torch.randn(cfg.r, cfg.r)
    shapes = []
    for pairs in batches:
        N = sum(len(p.a) + len(p.b) for p in pairs)
        B, n, m = len(pairs), max(len(p.a) for p in pairs), max(len(p.b) for p in pairs)
        shapes.append(([(torch.randn(N, w.shape[0]), w) for w in w_psi],
                       [(torch.randn(N, w.shape[0]), w) for w in w_psi2],
                       torch.randn(B, n, cfg.hidden), torch.randn(B, m, cfg.hidden),
                       torch.randn(B * n * m, cfg.r)))

    def run():
        for psi, psi2, H, Hp, D in shapes:
            for x, w in psi:
                x @ w
            H @ Hp.transpose(1, 2)
            for _ in range(cfg.steps):
                D @ wphi
                for x, w in psi2:
                    x @ w

    with torch.no_grad():
        wall, cpu_s = median_times(run, 5)
    if cpu is not None:
        cpu.append(cpu_s)
    return wall


def network_batches(matcher, pairs: list[Pair]) -> list[list[Pair]]:
    """``pairs`` as the matcher's network runs them: oriented and grouped into its padded
    batches (``DmgmMatcher.network_batches``), or one batch where the matcher does not say."""
    if not hasattr(matcher, "network_batches"):
        return [pairs]
    views, _ = matcher.oriented(pairs)
    return [[views[k] for k in idx] for idx in matcher.network_batches(views)]


def cpu_text() -> str:
    """The CPU model and its vector extensions, for reading a speed beside another's."""
    from coid.data.cpu import cpu_model_and_flags

    model, flags = cpu_model_and_flags()
    wanted = ("sse4_2", "avx", "avx2", "fma", "avx512f", "avx512_vnni", "amx_tile")
    return f"{model} [{' '.join(f for f in wanted if f in flags)}]"


FLOORS = {"dmgm": matmul_floor}  # a network's arch -> seconds of its dense products


def default_runtime(method: str, checkpoint=None):
    from coid.matchers.registry import get_matcher

    return get_matcher(method, **({"checkpoint": checkpoint} if checkpoint else {}))


RUNTIMES = {"default": default_runtime}  # name -> (method, checkpoint) -> a matcher


def set_threads(threads: int | None) -> None:
    """``threads`` for torch (where a network loaded it: the learning-free and coid matchers
    never import it) and numpy's BLAS (through threadpoolctl where installed)."""
    if not threads:
        return
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(threads)
    try:
        from threadpoolctl import threadpool_limits

        threadpool_limits(threads)
    except ImportError:
        pass


def torch_threads() -> int | None:
    return sys.modules["torch"].get_num_threads() if "torch" in sys.modules else None


def latencies(matcher, pairs: list[Pair], method: str, single: bool,
              checkpoint=None, wire: str = "json", cpu_ms: list | None = None,
              options: dict | None = None) -> np.ndarray:
    """Milliseconds for one pair, each of ``pairs`` timed once after one warm-up: the matcher's
    ``match``, or with ``single`` the path of ``coid match`` (the two observations' JSON, its
    float arrays as ``wire`` writes them, parsed, matched, the answer written as JSON) without
    the process start-up, with the method's ``options``. ``cpu_ms`` collects each pair's
    process CPU milliseconds too, the figure to read on shared cores."""
    if single:
        from coid.api import match

        texts = wire_texts(pairs, wire)

        def one(k):
            dumps(match(json.loads(texts[k][0]), json.loads(texts[k][1]), method,
                        checkpoint=checkpoint, **(options or {})))
    else:
        def one(k):
            matcher.match(pairs[k])
    one(0)
    out = []
    for k in range(len(pairs)):
        t0, c0 = time.perf_counter(), time.process_time()
        one(k)
        out.append(time.perf_counter() - t0)
        if cpu_ms is not None:
            cpu_ms.append(1000 * (time.process_time() - c0))
    return 1000 * np.array(out)


def wire_texts(pairs: list[Pair], wire: str = "json") -> list[tuple[str, str]]:
    """Each pair's two observations as ``coid match`` reads them, float arrays as nested lists
    (``json``) or packed (``base64``, ``coid.data.packed``)."""
    return [(json.dumps(observation_to_dict(p.a, wire)),
             json.dumps(observation_to_dict(p.b, wire)))
            for p in pairs]


def parse_latencies(pairs: list[Pair], wire: str = "json") -> np.ndarray:
    """Milliseconds to parse each pair's two observations from JSON alone: the floor of
    ``coid match``'s path, whatever the matcher (900 HOG numbers an object as text with
    ``json``)."""
    texts = wire_texts(pairs, wire)
    out = []
    for a, b in texts:
        t0 = time.perf_counter()
        json.loads(a), json.loads(b)
        out.append(time.perf_counter() - t0)
    return 1000 * np.array(out)


def batched_seconds(matcher, pairs: list[Pair], repeat: int = 3) -> float:
    return median_seconds(lambda: [matcher.decide(p, matcher.threshold)
                                   for p in matcher.prepare_many(pairs)], repeat)


def load_pairs(data, n: int) -> list[Pair]:
    if data is None:
        return synthetic_pairs(n)
    from coid.data.npz import load

    return [p for _, p in zip(range(n), load(data).pairs(), strict=False)]


def bench(method: str, n_batch: int = 256, data=None, checkpoint=None, threads: int | None = None,
          single: bool = False, runtime: str = "default", wire: str = "json") -> dict:
    """The issue's keys: single-pair latency (median, p95 over ``SINGLE_PAIRS`` pairs), batched
    pairs/s, the floor's pairs/s and their ratio, ``gnss``'s pairs/s on the same pairs, the
    threads and the CPU's flags."""
    from coid.data.cpu import cpu_flags

    matcher = RUNTIMES[runtime](method, checkpoint)
    set_threads(threads)
    pairs = load_pairs(data, max(n_batch, SINGLE_PAIRS))
    batch = pairs[:n_batch]
    floor_fn = FLOORS.get(getattr(matcher, "arch", None)) if hasattr(matcher, "model") else None
    batches = network_batches(matcher, batch)
    floor_cpu: list = []
    floor = [floor_fn(matcher.model, batches, floor_cpu)] if floor_fn else []
    cpu_ms = []
    ms = latencies(matcher, pairs[:SINGLE_PAIRS], method, single, checkpoint, wire, cpu_ms)
    batched, batched_cpu = median_times(lambda: [matcher.decide(p, matcher.threshold)
                                                 for p in matcher.prepare_many(batch)], 3)
    if floor_fn:  # right after too: the cores may be shared
        floor.append(floor_fn(matcher.model, batches, floor_cpu))
    gnss = None
    if all(p.a.pos_world is not None and p.b.pos_world is not None for p in batch):
        # gnss takes milliseconds a batch: more repeats keep its median steady on shared cores
        gnss = len(batch) / batched_seconds(default_runtime("gnss"), batch, 21)
    json_ms = float(np.median(parse_latencies(pairs[:SINGLE_PAIRS], wire))) if single else None
    floor_ps = len(batch) / min(floor) if floor else None
    rate = len(batch) / batched
    # CPU time: the figures to read where other jobs share the cores (they inflate wall time)
    cpu_rates = (len(batch) / batched_cpu, len(batch) / min(floor_cpu) if floor_cpu else None)
    out = {"method": method, "runtime": runtime, "batch": len(batch), "single": single,
            "wire": wire if single else None,
            "single_ms_median": float(np.median(ms)), "single_ms_p95": float(np.percentile(ms, 95)),
            "json_parse_ms_median": json_ms, "single_cpu_ms_median": float(np.median(cpu_ms)),
            "batched_pairs_per_s": rate, "floor_pairs_per_s": floor_ps,
            "ratio_to_floor": rate / floor_ps if floor_ps else None,
            "batched_cpu_pairs_per_s": cpu_rates[0], "floor_cpu_pairs_per_s": cpu_rates[1],
            "ratio_to_floor_cpu": cpu_rates[0] / cpu_rates[1] if cpu_rates[1] else None,
            "gnss_pairs_per_s": gnss, "ratio_to_gnss": rate / gnss if gnss else None,
            "torch_threads": torch_threads(),
            "cpu_flags": sorted(f for f in cpu_flags() if f.startswith(("amx", "avx512"))),
            "cpu": cpu_text()}
    if floor_fn and getattr(matcher, "arch", None) == "dmgm":
        out.update(dmgm_variants(matcher, batch, pairs[:SINGLE_PAIRS],
                                 (method, single, checkpoint, wire)))
    return out


def dmgm_variants(matcher, pairs: list[Pair], singles: list[Pair], path: tuple) -> dict:
    """DMGM under ONNX Runtime, fp32 and int8 (where the deploy extra is installed), and, where
    the CPU has AMX, with bf16 weight products (``precision=bf16``), timed in the same run as
    torch's fp32 figures. Each one pair is ``latencies``' on the same ``singles`` and the same
    ``path`` (method, single, checkpoint, wire) as torch's ``single_ms_median``: end to end,
    the decision included."""
    from coid.data.cpu import cpu_flags

    out = {"onnx_single_pair_ms": None, "onnx_single_cpu_ms_median": None,
           "onnx_batched_pairs_per_s": None, "onnx_int8_single_pair_ms": None,
           "onnx_int8_single_cpu_ms_median": None, "onnx_int8_batched_pairs_per_s": None,
           "bf16_single_pair_ms": None, "bf16_single_cpu_ms_median": None,
           "bf16_batched_pairs_per_s": None}
    variants = []
    try:
        from coid.matchers.onnx_runtime import quantization_available

        variants.append(("onnx", {"runtime": "onnx"}))
        if quantization_available():
            variants.append(("onnx_int8", {"runtime": "onnx", "precision": "int8"}))
    except ImportError:
        pass
    if "amx_bf16" in cpu_flags() and matcher.options["runtime"] == "torch":
        variants.append(("bf16", {"precision": "bf16"}))
    method, single, checkpoint, wire = path
    for key, options in variants:
        m = matcher.with_options(**options)
        if key.startswith("onnx") and matcher.options["threads"]:
            options = {**options, "threads": matcher.options["threads"]}
        cpu: list = []
        ms = latencies(m, singles, method, single, checkpoint, wire, cpu, options)
        out[f"{key}_single_pair_ms"] = float(np.median(ms))
        out[f"{key}_single_cpu_ms_median"] = float(np.median(cpu))
        out[f"{key}_batched_pairs_per_s"] = len(pairs) / median_seconds(
            lambda m=m: [m.decide(p, m.threshold) for p in m.prepare_many(pairs)], 3)
    return out


def scale_one(method: str, n: int, seed: int = 0) -> dict:
    """Seconds and peak memory of one ``match`` of a crowd pair with ``n`` objects a side (the
    median of 3 where one takes under a second), in this process: run it in a fresh one
    (``scale``) for its peak RSS to mean anything."""
    import resource

    from coid.sim.crowd import crowd_pair

    pair = crowd_pair(n, seed)
    matcher = default_runtime(method)
    rss_before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    t0 = time.perf_counter()
    found = matcher.match(pair)
    seconds = [time.perf_counter() - t0]
    while sum(seconds) < 1.0 and len(seconds) < 3:
        t0 = time.perf_counter()
        matcher.match(pair)
        seconds.append(time.perf_counter() - t0)
    truth = {tuple(x) for x in pair.ground_truth().tolist()}
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux
    return {"method": method, "objects": n, "seconds": float(np.median(seconds)),
            "peak_rss_mb": peak / 1024, "match_rss_mb": (peak - rss_before) / 1024,
            "matches": len(found.pairs),
            "true_matches": sum(tuple(x) in truth for x in found.pairs.tolist())}


def scale(methods, objects=OBJECTS, threads: int | None = 1, timeout: float = 600) -> list[dict]:
    """``scale_one`` of every method at every size, each in its own process (peak RSS is the
    honest memory figure: it counts what numpy and scipy allocate outside Python), with
    ``gnss`` timed at each size in the same run."""
    import os

    env = dict(os.environ)
    if threads:
        env.update(OMP_NUM_THREADS=str(threads), OPENBLAS_NUM_THREADS=str(threads),
                   MKL_NUM_THREADS=str(threads))
    rows = []
    for n in objects:
        for method in dict.fromkeys(["gnss", *methods]):
            code = (f"import json; from coid.bench import scale_one; "
                    f"print(json.dumps(scale_one({method!r}, {int(n)})))")
            try:
                r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                                   env=env, timeout=timeout)
            except subprocess.TimeoutExpired:
                rows.append({"method": method, "objects": n, "error": f"over {timeout:.0f} s"})
                continue
            if r.returncode != 0:
                last = (r.stderr.strip().splitlines() or [f"exit {r.returncode}"])[-1]
                rows.append({"method": method, "objects": n, "error": last})
                continue
            rows.append(json.loads(r.stdout.strip().splitlines()[-1]))
        gnss = next((x for x in rows if x["method"] == "gnss" and x["objects"] == n
                     and "seconds" in x), None)
        for x in rows:
            if x["objects"] == n and "seconds" in x and gnss:
                x["ratio_to_gnss"] = gnss["seconds"] / x["seconds"]
    return rows


def scale_text(rows: list[dict]) -> str:
    lines = ["| method | objects a side | seconds | peak RSS (MB) | of it, the match (MB) | "
             "× gnss pairs/s | true matches found |", "|---|---|---|---|---|---|---|"]
    for x in rows:
        if "error" in x:
            lines.append(f"| `{x['method']}` | {x['objects']} | failed: {x['error']} | | | | |")
            continue
        lines.append(f"| `{x['method']}` | {x['objects']} | {x['seconds']:.3g} | "
                     f"{x['peak_rss_mb']:.0f} | {x['match_rss_mb']:.0f} | "
                     f"{x.get('ratio_to_gnss', float('nan')):.3g} | {x['true_matches']} of "
                     f"{x['matches']} |")
    return "\n".join(lines)


def batch_curve(method: str, sizes=(1, 4, 16, 64, 256), data=None) -> list[tuple[int, float]]:
    """(batch size, pairs/s) of ``method``'s prepare-and-decide on batches of each size."""
    matcher = default_runtime(method)
    pairs = load_pairs(data, max(sizes))
    return [(b, b / batched_seconds(matcher, pairs[:b], 3 if b >= 16 else 15)) for b in sizes]


def plot(methods, path: str, objects=(10, 50, 100, 500), data=None) -> None:
    """Pairs/s against batch size (CAD-sized pairs) and against objects a side, one line a
    method, written to ``path``."""
    import matplotlib  # the plot extra; cli names it where missing

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    set_threads(1)
    rows = scale(methods, objects)
    fig, (left, right) = plt.subplots(1, 2, figsize=(10, 4))
    for method in dict.fromkeys(["gnss", *methods]):
        curve = batch_curve(method, data=data)
        left.plot(*zip(*curve), marker="o", label=method)
        pts = [(x["objects"], 1 / x["seconds"]) for x in rows
               if x["method"] == method and "seconds" in x]
        right.plot(*zip(*pts), marker="o", label=method)
    for ax, xlabel in ((left, "pairs per batch (9 objects a side)"),
                       (right, "objects a side (one pair)")):
        ax.set(xscale="log", yscale="log", xlabel=xlabel, ylabel="pairs/s")
        ax.grid(True, which="both", alpha=0.3)
    left.legend(fontsize=8)
    fig.suptitle(f"coid bench --plot, one thread; {cpu_text()}", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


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

        out[key] = n_batch / median_seconds(step, steps)
    out["bf16_speedup"] = (out["train_pairs_per_s_bf16"] / out["train_pairs_per_s"]
                           if out["train_pairs_per_s_bf16"] else None)
    return out


def add_parser(subparsers):
    from coid.data.argtypes import at_least

    p = subparsers.add_parser("bench", help="single-pair latency and batched pairs/s against "
                              "their floor; --objects: cost as the scene grows")
    p.add_argument("--method", action="append", required=True,
                   help=method_help("repeatable; "))
    p.add_argument("--checkpoint")
    p.add_argument("--data", help="time real pairs from this file (default: synthetic 9-object)")
    p.add_argument("--batch", type=at_least(1), help="pairs per batch (default 256; 64 with "
                   "--train, the shipped configs' training batch)")
    p.add_argument("--threads", type=at_least(1), help="torch and BLAS threads (--objects: "
                   "default 1)")
    p.add_argument("--single", action="store_true", help="time coid match's path: each pair's "
                   "two observations as JSON, parsed, matched, answered (no process start-up)")
    p.add_argument("--wire", choices=WIRES, default="json", help="--single: the "
                   "observations' float arrays as nested lists (default) or packed base64")
    p.add_argument("--objects", type=object_list, metavar="N,N,...",
                   help="seconds and peak RSS of one crowd pair of N objects a side, per method "
                   f"(e.g. {','.join(map(str, OBJECTS))})")
    p.add_argument("--plot", metavar="PNG", help="pairs/s against batch size and objects a side")
    p.add_argument("--train", action="store_true", help="training pairs/s instead (forward, "
                   "backward, Adam step; fp32, and bf16 autocast where the CPU has AMX)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)
    return p


def object_list(text: str) -> list[int]:
    import argparse

    try:
        out = [int(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected N,N,... object counts, got {text!r}") from None
    if not out or min(out) < 1:
        raise argparse.ArgumentTypeError(f"object counts must be at least 1, got {text!r}")
    return out


def run(args) -> int:
    if args.objects or args.plot:
        if args.plot:
            plot(args.method, args.plot, args.objects or (10, 50, 100, 500), args.data)
            print(f"wrote {args.plot}")
        if args.objects:
            rows = scale(args.method, args.objects, args.threads or 1)
            print(dumps(rows) if args.json else scale_text(rows) + f"\n{cpu_text()}")
        return 0
    for method in args.method:
        run_one(args, method)
    return 0


def run_one(args, method: str) -> None:
    if args.train:
        r = bench_train(method, args.batch or 64, data=args.data,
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
        return
    r = bench(method, args.batch or 256, data=args.data, checkpoint=args.checkpoint,
              threads=args.threads, single=args.single, wire=args.wire)
    if args.json:
        print(dumps(r))
        return
    floor = ("" if r["floor_pairs_per_s"] is None else
             f" (floor {r['floor_pairs_per_s']:.0f} pairs/s: {r['ratio_to_floor']:.2f} of it; "
             f"CPU time {r['batched_cpu_pairs_per_s']:.0f} against "
             f"{r['floor_cpu_pairs_per_s']:.0f}: {r['ratio_to_floor_cpu']:.2f})")
    path = (f"coid match's path, {r['wire']} wire (of it, JSON parsing alone "
            f"{r['json_parse_ms_median']:.2f} ms)" if r["single"] else "one pair")
    print(f"{r['method']}: {path} {r['single_ms_median']:.2f} ms median, "
          f"{r['single_ms_p95']:.2f} ms p95 ({r['single_cpu_ms_median']:.2f} ms of CPU); "
          f"batches of {r['batch']}: "
          f"{r['batched_pairs_per_s']:.0f} pairs/s{floor}")
    for key, label in (("onnx", "onnxruntime"), ("onnx_int8", "onnxruntime int8")):
        if r.get(f"{key}_batched_pairs_per_s"):
            print(f"  {label}: one pair {r[f'{key}_single_pair_ms']:.2f} ms "
                  f"(CPU {r[f'{key}_single_cpu_ms_median']:.2f} ms), "
                  f"{r[f'{key}_batched_pairs_per_s']:.0f} pairs/s")
    if r.get("bf16_batched_pairs_per_s"):
        print(f"  bf16 weights: one pair {r['bf16_single_pair_ms']:.2f} ms "
              f"(CPU {r['bf16_single_cpu_ms_median']:.2f} ms), "
              f"{r['bf16_batched_pairs_per_s']:.0f} pairs/s")
    if r["gnss_pairs_per_s"] is not None:
        print(f"  gnss {r['gnss_pairs_per_s']:.0f} pairs/s in this run: {r['ratio_to_gnss']:.3g} "
              f"x gnss; torch threads {r['torch_threads']}; {r['cpu']}")
