"""Where the work runs: here (``local``) or as Ray tasks (``ray``, the ``cluster`` extra).

The one module that imports Ray, and only when a Ray executor is used. ``coid simulate`` sends one
task per shard, ``evaluate``, ``table`` and ``report`` chunks of pairs (``coid.eval.distributed``).
The subcommands' ``--executor`` and ``--address`` select it for the whole command::

    with executor.use(args.executor, args.address):
        ...  # the engine asks executor.current() where to send its work

``--address`` names a running cluster (``auto``: the one ``ray start --head`` started on this
machine, or ``ray://host:10001``); without it a local Ray starts with the machine's cores and
stops at the end of the command.
"""

from __future__ import annotations

import contextlib
import functools
import os
import sys
import time
from dataclasses import dataclass, field

from coid.data.types import DataError

EXECUTORS = ("local", "ray")


@dataclass(frozen=True)
class Executor:
    kind: str = "local"
    address: str | None = None
    num_cpus: int | None = None  # of a local Ray this command starts (default: the machine's)
    cache: dict = field(default_factory=dict, compare=False)  # object-store refs of this command

    @property
    def distributed(self) -> bool:
        return self.kind == "ray"


_current = Executor()


def current() -> Executor:
    return _current


def add_executor_args(p) -> None:
    p.add_argument("--executor", choices=EXECUTORS, default="local",
                   help="run the work here (local, default) or as Ray tasks (ray; needs the "
                   "'cluster' extra)")
    p.add_argument("--address", default=None,
                   help="with --executor ray: the cluster to join ('auto' for the one "
                   "'ray start --head' runs here, or ray://HOST:PORT); default: start a local "
                   "Ray with this machine's cores")


def on_executor(run):
    """A subcommand's run function, run inside ``use(args.executor, args.address)``."""
    @functools.wraps(run)
    def wrapped(args):
        with use(getattr(args, "executor", "local"), getattr(args, "address", None)):
            return run(args)
    return wrapped


def require_ray():
    try:
        import ray
    except ImportError:
        raise ImportError("--executor ray needs Ray: install the 'cluster' extra "
                          "(pip install 'coid[cluster]')") from None
    return ray


@contextlib.contextmanager
def use(kind: str = "local", address: str | None = None, num_cpus: int | None = None):
    """Run the enclosed work with this executor; with Ray, connect (or start a local Ray) first
    and, where this call started it, shut it down after."""
    global _current
    old = _current
    _current = Executor(kind, address, num_cpus)
    try:
        if kind == "ray":
            try:
                require_ray()
            except ImportError as e:  # one line from the command, not a traceback
                raise DataError(str(e)) from None
            with session(address, num_cpus):
                yield _current
        else:
            yield _current
    finally:
        _current = old


@contextlib.contextmanager
def session(address: str | None = None, num_cpus: int | None = None):
    """A connected Ray: joins ``address`` or starts a local one; a Ray the caller already
    initialised is used as it is, and left running."""
    ray = require_ray()
    if ray.is_initialized():
        yield ray
        return
    t0 = time.perf_counter()
    # the workers import coid from where this process does (a checkout, an editable install)
    src = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    path = os.pathsep.join(p for p in (src, os.environ.get("PYTHONPATH", "")) if p)
    env = {"env_vars": {"PYTHONPATH": path}}
    if address:
        ray.init(address=address, runtime_env=env, log_to_driver=False)
    else:
        # "local": a fresh Ray of its own, even where a cluster runs on this machine
        ray.init(address="local", num_cpus=num_cpus or os.cpu_count(),
                 include_dashboard=False, runtime_env=env, log_to_driver=False)
    print(f"ray: {'joined ' + address if address else 'started a local Ray'} in "
          f"{time.perf_counter() - t0:.1f} s ({int(ray.cluster_resources().get('CPU', 0))} CPUs)",
          file=sys.stderr)
    try:
        yield ray
    finally:
        ray.shutdown()


def threads() -> dict:
    """The driver's CPU threads, torch's and the BLAS libraries', for its tasks to use the same:
    a sum split over more threads is added in another order, and the last digits change."""
    torch = sys.modules.get("torch")
    out = {"torch": torch.get_num_threads() if torch is not None else 1}
    try:
        from threadpoolctl import threadpool_info
    except ImportError:  # the cluster extra brings it; a local run does not need it
        return out
    out["blas"] = {i["prefix"]: i["num_threads"] for i in threadpool_info()
                   if i["user_api"] == "blas"}
    return out


@contextlib.contextmanager
def same_threads(counts: dict):
    """Run the enclosed work of a task with the driver's ``threads()``."""
    torch = sys.modules.get("torch")
    if torch is not None and counts.get("torch"):
        torch.set_num_threads(counts["torch"])
    blas = counts.get("blas")
    if not blas:
        yield
        return
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=blas):
        yield
