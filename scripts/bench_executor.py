#!/usr/bin/env python
"""Throughput of ``coid simulate``, the local executor against a running local Ray.

    python scripts/bench_executor.py [--pairs 1000] [--cpus 2]

1. ``coid simulate --pairs N --workers C`` (the local executor, C processes);
2. ``ray start --head --num-cpus C`` (timed apart: a cluster starts once, not per command), then
   ``coid simulate --pairs N --executor ray --address auto``, then ``ray stop``.
It checks that both sets are equal array for array, and prints the wall times, their ratio (Ray
over local), the CPU flags, the load, and the projected time of 69,469 and 1,000,000 pairs on N
cores from the measured CPU seconds per pair. Needs the sim and cluster extras.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _coid(args: list[str], env) -> tuple[float, dict]:
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-c", "import sys; from coid.cli import main; "
                        "sys.exit(main())", *args], env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if r.returncode:
        sys.exit(f"coid {' '.join(args)} failed:\n{r.stderr[-3000:]}")
    return wall, json.loads(r.stdout[r.stdout.index("{"):])


def _cpu() -> str:
    from coid.data.cpu import cpu_model_and_flags

    model, flags = cpu_model_and_flags()
    if model == "unknown CPU":
        model = platform.processor() or "?"
    shown = " ".join(f for f in ("avx", "avx2", "avx512f", "fma", "sse4_2") if f in flags)
    return f"{model}; {os.cpu_count()} logical CPUs; flags: {shown or '?'}"


def _ray_run(ray_bin, args, common, out, env) -> tuple[float, float, dict]:
    """(start-up s, wall s, coid's answer) of one run on a fresh ``ray start --head``."""
    current = Path(tempfile.gettempdir()) / "ray" / "ray_current_cluster"
    pointer = None
    t0 = time.perf_counter()
    # --block keeps the head's processes children of this one: stopping it stops them, and no
    # other Ray on the machine (``ray stop`` would stop every one)
    head = subprocess.Popen([ray_bin, "start", "--head", "--block", "--num-cpus", str(args.cpus),
                             "--include-dashboard=false", "--disable-usage-stats"], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        for line in head.stdout:
            if "Ray runtime started" in line:
                break
        else:
            sys.exit("ray start --head did not start")
        start_s = time.perf_counter() - t0
        for _ in range(100):  # the head writes its address just after the message
            if current.exists():
                pointer = current.read_text()
                break
            time.sleep(0.1)
        wall, res = _coid([*common, "--out", str(out), "--executor", "ray", "--address",
                           args.address], env)
        return start_s, wall, res
    finally:
        head.terminate()
        head.wait(timeout=120)
        # what ``ray stop`` would also remove: the pointer to the head just stopped, which a
        # later ``ray.init()`` would otherwise try to join
        if pointer is not None and current.exists() and current.read_text() == pointer:
            current.unlink()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--pairs", type=int, default=1000)
    ap.add_argument("--cpus", type=int, default=2, help="local workers = the Ray head's CPUs")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--sim-args", default="", help="more coid simulate options, e.g. "
                    "'--width 960 --height 540' (both runs get them)")
    ap.add_argument("--repeat", type=int, default=1, help="alternated local / Ray runs; the "
                    "medians are compared")
    ap.add_argument("--address", default="auto", help="how coid finds the head (default auto: "
                    "the one just started on this machine)")
    args = ap.parse_args()
    ray_bin = shutil.which("ray") or str(Path(sys.executable).with_name("ray"))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        p for p in (str(ROOT / "src"), os.environ.get("PYTHONPATH", "")) if p))
    work = Path(tempfile.mkdtemp(prefix="coid-bench-"))
    common = ["simulate", "--pairs", str(args.pairs), "--seed", str(args.seed), "--no-progress",
              *args.sim_args.split()]
    print(f"cpu: {_cpu()}\nload average before: {os.getloadavg()}", flush=True)
    sys.path.insert(0, str(ROOT / "src"))
    import numpy as np

    from coid.data import npz

    try:
        rows = []
        for r in range(args.repeat):  # alternated: a shared machine's load drifts
            local_s, local = _coid([*common, "--out", str(work / f"local{r}"), "--workers",
                                    str(args.cpus)], env)
            print(f"local executor, {args.cpus} workers: {local_s:.1f} s wall, "
                  f"{local['cpu_s_per_pair']:.4f} CPU s per pair", flush=True)
            start_s, ray_s, on_ray = _ray_run(ray_bin, args, common, work / f"ray{r}", env)
            print(f"ray start --head --num-cpus {args.cpus}: {start_s:.1f} s (apart); "
                  f"--executor ray --address {args.address}: {ray_s:.1f} s wall, "
                  f"{on_ray['cpu_s_per_pair']:.4f} CPU s per pair (tasks)", flush=True)
            a = npz.to_arrays(npz.load(work / f"local{r}"))
            b = npz.to_arrays(npz.load(work / f"ray{r}"))
            same = set(a) == set(b) and all(np.array_equal(a[k], b[k]) for k in a)
            rows.append((local_s, ray_s, local["cpu_s_per_pair"], same))
            shutil.rmtree(work / f"local{r}")
            shutil.rmtree(work / f"ray{r}")
        local_s = float(np.median([x[0] for x in rows]))
        ray_s = float(np.median([x[1] for x in rows]))
        cpu_s = float(np.median([x[2] for x in rows]))
        same = all(x[3] for x in rows)
        print(f"load average after: {os.getloadavg()}")
        print(f"same arrays: {same}")
        print(f"wall ratio ray / local: {ray_s / local_s:.3f}  (medians of {args.repeat}: "
              f"{ray_s:.1f} s / {local_s:.1f} s; {args.pairs} pairs, {args.cpus} CPUs; each "
              "run's ratio: " + ", ".join(f"{x[1] / x[0]:.3f}" for x in rows) + "; the "
              "cluster's start-up not included)")
        print(f"local: {args.pairs / local_s:.2f} pairs/s wall; {cpu_s:.4f} CPU s per pair "
              f"(per core: {1 / cpu_s:.2f} pairs/s)")
        for n_pairs in (69_469, 1_000_000):
            row = ", ".join(f"{n} cores {n_pairs * cpu_s / n / 60:.1f} min"
                            for n in (2, 16, 64, 256, 1024))
            print(f"projected {n_pairs:,} pairs: {row}")
        return 0 if same else 1
    finally:
        shutil.rmtree(work, ignore_errors=True)

if __name__ == "__main__":
    raise SystemExit(main())
