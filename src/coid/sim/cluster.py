"""``coid simulate --executor ray``: one Ray task per shard.

A shard depends only on (seed, shard index) and its task writes only its own file, atomically
(``coid.data.npz.save``), so a task that Ray reruns after its worker died (``max_retries``)
rewrites that one shard and no other, and a killed driver resumes like a local run: the shards
already on disk are kept. The driver writes the manifests once every shard is written.
Progress: every task reports its pairs to a small counter actor that the bar reads.
"""

from __future__ import annotations

from pathlib import Path

MAX_RETRIES = 3  # reruns of a task whose worker process died (a crash, a lost node)


class _Counter:
    """Pairs written so far, per shard; a retried shard starts its count again."""

    def __init__(self):
        self.counts: dict[int, int] = {}

    def start(self, index: int):
        self.counts[index] = 0

    def add(self, index: int):
        self.counts[index] = self.counts.get(index, 0) + 1

    def total(self) -> int:
        return sum(self.counts.values())


def _shard_task(spec, cfg, out: str, counter):
    from coid.sim.generate import run_shard_reporting

    queue = None
    if counter is not None:
        counter.start.remote(spec.index)
        queue = _CounterQueue(counter, spec.index)
    return run_shard_reporting(spec, cfg, Path(out), queue)


class _CounterQueue:
    def __init__(self, counter, index: int):
        self.counter, self.index = counter, index

    def put(self, _k):
        self.counter.add.remote(self.index)


def run_shards(todo, cfg, out: Path, bar=None) -> list[dict]:
    """Generate the shards ``todo`` as Ray tasks on the connected Ray; each finished shard's
    timing figures, in the order they finish."""
    from coid.data.executor import session

    with session() as ray:  # the connected Ray (coid.data.executor.use), or a local one
        return _run(ray, todo, cfg, out, bar)


def _run(ray, todo, cfg, out: Path, bar) -> list[dict]:
    task = ray.remote(num_cpus=1, max_retries=MAX_RETRIES)(_shard_task)
    counter = ray.remote(num_cpus=0)(_Counter).remote() if bar is not None else None
    pending = [task.remote(s, cfg, str(out), counter) for s in todo]
    stats = []
    while pending:
        done, pending = ray.wait(pending, num_returns=1, timeout=0.5)
        for ref in done:
            try:
                stats.append(ray.get(ref))
            except ray.exceptions.RayTaskError as e:  # the shard's own error, as a local run
                for other in pending:
                    ray.cancel(other, force=True)
                raise e.as_instanceof_cause() from None
        if counter is not None:
            bar.n = ray.get(counter.total.remote())
            bar.refresh()
    if counter is not None:  # the last reports may still be on their way to the counter
        bar.n = sum(st["pairs"] for st in stats)
        bar.refresh()
        ray.kill(counter)
    return stats
