"""The engine's prepare step as Ray tasks (``--executor ray`` of evaluate, table and report).

The pair set goes into Ray's object store once per command (a cache keyed by the data object);
each task prepares one chunk of pairs with a copy of the matcher and the driver's torch and BLAS
thread counts, and the driver fits, decides and summarises as a local run does. The chunks are
the local run's blocks (``chunk`` pairs, the same boundaries, so a network batches the same
pairs), and a matcher that carries state from one frame of a run to the next
(``coid-nognss-track``) gets whole runs per task, in order: every prepared output, and so every
number, equals the local run's.
"""

from __future__ import annotations

import time

import numpy as np

from coid.data import executor
from coid.data.npz import PairSet, to_arrays
from coid.data.types import Pair


def _carries_state(matcher) -> bool:
    return bool(getattr(matcher, "options", {}).get("track", False))


def chunk_bounds(runs: np.ndarray, chunk: int, whole_runs: bool) -> list[tuple[int, int]]:
    """[lo, hi) positions of the tasks' chunks: ``chunk`` pairs each, or, with ``whole_runs``,
    cut only where no run has pairs on both sides."""
    n = len(runs)
    if not whole_runs:
        return [(lo, min(n, lo + chunk)) for lo in range(0, n, chunk)]
    last = {r: i for i, r in enumerate(runs)}
    bounds, lo, reach = [], 0, -1
    for i, r in enumerate(runs):
        reach = max(reach, last[r])
        if reach == i and (i + 1 - lo >= chunk or i == n - 1):
            bounds.append((lo, i + 1))
            lo = i + 1
    if lo < n:
        bounds.append((lo, n))
    return bounds


def _pairs_of(held, lo: int, hi: int) -> list[Pair]:
    if isinstance(held, list):
        return held[lo:hi]
    arrays, source = held
    ps = PairSet(arrays, source, feature_dim=None)
    return [ps.pair(k) for k in range(lo, hi)]


def _prepare_task(matcher, held, lo: int, hi: int, chunk: int, threads: dict):
    out, spent = [], 0.0
    start = lo
    with executor.same_threads(threads):
        while start < hi:  # the local run's blocks: global multiples of ``chunk``
            stop = min(hi, (start // chunk + 1) * chunk)
            block = _pairs_of(held, start, stop)
            t0 = time.perf_counter()
            out.extend(matcher.prepare_many(block))
            spent += time.perf_counter() - t0
            start = stop
    return out, spent


def _put_once(ray, data):
    """The object-store copy of ``data``, put on first use in this command."""
    cache = executor.current().cache
    hit = cache.get(id(data))
    if hit is not None and hit[0] is data:
        return hit[1]
    if isinstance(data, list):
        held = data
    else:
        arrays = to_arrays(data)
        if "pair_id" not in arrays:  # the ids the local run gives: positions in the file
            arrays["pair_id"] = data.index.astype(np.int64)
        held = (arrays, data.source)
    ref = ray.put(held)
    cache[id(data)] = (data, ref)  # holding data keeps its id from being reused
    return ref


def prepare_all(matcher, data, desc: str, bar, chunk: int = 256):
    """(pairs, prepared outputs, seconds spent preparing, summed over the tasks)."""
    ray = executor.require_ray()
    pairs = list(data) if isinstance(data, list) else list(data.pairs())
    for pair in pairs:  # refuse unusable input here, in one line, as the local run does
        matcher.check(pair)
    bar.set_postfix_str(desc, refresh=True)
    ref, mref = _put_once(ray, data), ray.put(matcher)
    runs = np.array([p.run for p in pairs])
    task = ray.remote(num_cpus=1)(_prepare_task)
    threads = executor.threads()
    bounds = chunk_bounds(runs, chunk, _carries_state(matcher))
    refs = {task.remote(mref, ref, lo, hi, chunk, threads): (lo, hi) for lo, hi in bounds}
    results, pending, spent = {}, list(refs), 0.0
    while pending:
        done, pending = ray.wait(pending, num_returns=1)
        for r in done:
            prepared, s = ray.get(r)
            results[refs[r][0]] = prepared
            spent += s
            bar.update(len(prepared))
    prepared = [p for lo, _ in bounds for p in results[lo]]
    return pairs, prepared, spent
