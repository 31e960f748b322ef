"""DMGM's network through ONNX Runtime (``--option runtime=onnx``, or ``--checkpoint X.onnx``).

The exported graph (``onnx_export``) gives Y of one pair; the decision is the torch matcher's.
Without an ``.onnx`` checkpoint the method's checkpoint is exported on first use into the cache,
``$COID_CACHE_DIR`` or else ``$XDG_CACHE_HOME/coid`` (``~/.cache/coid``), keyed by the
checkpoint's bytes, so a retrained checkpoint gets its own file.

``precision=int8`` (opt-in) runs a copy of that graph whose weight products are int8,
symmetric per output channel (``onnxruntime.quantization.quantize_dynamic``; activations are
quantized on the fly), cached beside it, keyed by the fp32 file's bytes. One pair reads the
network's weights once a call, so a quarter of the bytes is most of the saving.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np
import torch

from coid.data.types import DataError

FORMAT = "2"  # bumped when the exported graph changes: old cache files are unused


def cache_dir() -> Path:
    if os.environ.get("COID_CACHE_DIR"):
        return Path(os.environ["COID_CACHE_DIR"])
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "coid"


def metadata(path) -> dict:
    import onnx

    try:
        proto = onnx.load(str(path), load_external_data=False)
    except Exception as e:  # noqa: BLE001 - any unreadable file is the same user error
        raise DataError(f"{path}: not a readable ONNX file ({type(e).__name__})") from None
    return {p.key: p.value for p in proto.metadata_props}


class OnnxNetwork(torch.nn.Module):
    """What the matcher reads of a network (its config), for an exported one: no weights."""

    def __init__(self, cfg):
        super().__init__()
        self.cfg = cfg


def network_of_onnx(path, arch: str) -> OnnxNetwork:
    """The config of an exported network; a file of another architecture is refused."""
    from coid.matchers.registry import network_class

    meta = metadata(path)
    if meta.get("coid.arch") != arch or "coid.config" not in meta:
        raise DataError(f"{path}: not an ONNX export of a {arch} network (coid export-onnx)")
    cfg = network_class(arch).Config.from_checkpoint(json.loads(meta["coid.config"]))
    net = OnnxNetwork(cfg)
    net.n_max = int(meta.get("coid.n_max", 0))
    return net


def cached_export(matcher) -> Path:
    """The matcher's checkpoint as ONNX, exported into the cache on first use."""
    from coid.matchers.onnx_export import export_dmgm
    from coid.matchers.registry import installed_weights

    source = Path(matcher.source or installed_weights(matcher.name))
    digest = hashlib.sha256(source.read_bytes() + FORMAT.encode()).hexdigest()[:16]
    path = cache_dir() / "onnx" / f"{matcher.name}-{digest}.onnx"
    if not path.exists():
        from coid.matchers.network import load_network

        with torch.inference_mode(False):  # called from prepare_many's inference block
            model, _ = load_network(source, matcher.arch)
            export_dmgm(model, path, matcher.name, matcher.threshold)
    return path


def quantization_available() -> bool:
    try:
        from onnxruntime.quantization import quantize_dynamic  # noqa: F401
    except ImportError:
        return False
    return True


def quantized(path) -> Path:
    """The int8 copy of an exported graph (module docstring), made into the cache on first use."""
    from onnxruntime.quantization import QuantType, quantize_dynamic

    digest = hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]
    out = cache_dir() / "onnx" / f"{Path(path).stem}-{digest}-int8.onnx"
    if not out.exists():
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = out.with_suffix(f".{os.getpid()}.tmp")
        # only products with a constant weight (MatMulConstBOnly, quantize_dynamic's default):
        # attention's q·k and α·v stay fp32
        quantize_dynamic(str(path), str(tmp), op_types_to_quantize=["MatMul", "Gemm"],
                         per_channel=True, weight_type=QuantType.QInt8)
        tmp.replace(out)  # atomic: a concurrent reader sees no half-written file
    return out


def session_options(threads: int):
    """One pair's options: every graph rewrite, ``threads`` intra-op threads, no inter-op
    parallelism (the graph is one chain), and buffers planned once from the first call's
    shapes."""
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    opts.intra_op_num_threads = threads
    opts.inter_op_num_threads = 1
    opts.enable_mem_pattern = True
    return opts


_SESSIONS: dict = {}  # (graph file, its mtime, threads) -> (session, its input names)
_EXPORTS: dict = {}  # a checkpoint or graph file (with its mtime) -> its cached export


def open_session(path, threads: int):
    """One session per graph file and thread count in this process: ``with_options`` copies
    (``coid.api.match`` makes one a call when given options) share it."""
    import onnxruntime as ort

    key = (str(path), Path(path).stat().st_mtime_ns, threads)
    if key not in _SESSIONS:
        sess = ort.InferenceSession(str(path), session_options(threads),
                                    providers=["CPUExecutionProvider"])
        # the exporter drops unread inputs (p_a, p_b without the GNSS term)
        _SESSIONS[key] = sess, {i.name for i in sess.get_inputs()}
    return _SESSIONS[key]


def session(matcher):
    """The matcher's ONNX Runtime session, opened once and reused, with the matcher's threads."""
    if matcher._session is None:
        cache = str(cache_dir())
        if matcher.onnx_path is None:
            if matcher.options["steps"] is not None:
                raise DataError(f"method '{matcher.name}': runtime=onnx runs the exported K; "
                                "option steps is torch's")
            source = Path(matcher.source or "")
            st = source.stat() if matcher.source else None
            key = (str(source), st and (st.st_mtime_ns, st.st_size), cache, matcher.name)
            if key not in _EXPORTS:  # hashing and reading the files take tens of ms
                path = cached_export(matcher)
                _EXPORTS[key] = path, int(metadata(path).get("coid.n_max", 0))
            matcher.onnx_path, matcher.n_max = _EXPORTS[key]
        elif not hasattr(matcher, "n_max"):  # a copy of a matcher that ran keeps its own
            matcher.n_max = matcher.model.n_max  # an .onnx checkpoint's
        path = matcher.onnx_path
        if matcher.options["precision"] == "int8":
            key = (str(path), Path(path).stat().st_mtime_ns, cache)
            if key not in _EXPORTS:
                _EXPORTS[key] = quantized(path)
            path = _EXPORTS[key]
        threads = matcher.options["threads"] or torch.get_num_threads()
        matcher._session, matcher._session_inputs = open_session(path, threads)
    return matcher._session


def dense_attributes(ei: torch.Tensor, ea: torch.Tensor, n: int) -> np.ndarray:
    """[n, n] a_ij of edge j -> i, 0 off the graph, from a pair item's edges."""
    adj = np.zeros((n, n), np.float32)
    src, dst = ei.numpy()
    adj[dst, src] = ea[:, 0].numpy()
    return adj


def float32(t: torch.Tensor) -> np.ndarray:
    """A tensor as the C-contiguous float32 array ORT reads, a view where it already is one."""
    return np.ascontiguousarray(t.numpy(), dtype=np.float32)


def positions(p: torch.Tensor | None, n: int) -> np.ndarray:
    """[n, 3] world positions, zeros where the pair has none (a config that reads them has
    refused such a pair already)."""
    return np.zeros((n, 3), np.float32) if p is None else float32(p)


def onnx_outputs(matcher, items: list) -> list[np.ndarray]:
    """[n, m] Y of each pair item, one session call a pair."""
    sess = session(matcher)
    out = []
    for it in items:
        n, m = len(it.x_a), len(it.x_b)
        if not n or not m:  # nothing to match: the graph's reshapes need a row (torch pads one)
            out.append(np.zeros((n, m), np.float32))
            continue
        if matcher.n_max and n > matcher.n_max:
            raise DataError(f"{matcher.onnx_path}: exported for at most {matcher.n_max} objects "
                            f"on side a, got {n}")
        feed = {"x_a": float32(it.x_a), "x_b": float32(it.x_b),
                "adj_a": dense_attributes(it.ei_a, it.ea_a, n),
                "adj_b": dense_attributes(it.ei_b, it.ea_b, m)}
        if "p_a" in matcher._session_inputs:
            feed["p_a"], feed["p_b"] = positions(it.p_a, n), positions(it.p_b, m)
        out.append(sess.run(None, feed)[0])
    return out
