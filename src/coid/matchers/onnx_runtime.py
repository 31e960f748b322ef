"""DMGM's network through ONNX Runtime (``--option runtime=onnx``, or ``--checkpoint X.onnx``).

The exported graph (``onnx_export``) gives Y of one pair; the decision is the torch matcher's.
Without an ``.onnx`` checkpoint the method's checkpoint is exported on first use into the cache,
``$COID_CACHE_DIR`` or else ``$XDG_CACHE_HOME/coid`` (``~/.cache/coid``), keyed by the
checkpoint's bytes, so a retrained checkpoint gets its own file.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np
import torch

from coid.data.types import DataError

FORMAT = "1"  # bumped when the exported graph's interface changes: old cache files are unused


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


def session(matcher):
    """The matcher's ONNX Runtime session, opened once, with the matcher's thread count."""
    if matcher._session is None:
        import onnxruntime as ort

        if matcher.onnx_path is None:
            if matcher.options["steps"] is not None:
                raise DataError(f"method '{matcher.name}': runtime=onnx runs the exported K; "
                                "option steps is torch's")
            matcher.onnx_path = cached_export(matcher)
            matcher.n_max = int(metadata(matcher.onnx_path).get("coid.n_max", 0))
        else:
            matcher.n_max = matcher.model.n_max
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = matcher.options["threads"] or torch.get_num_threads()
        opts.inter_op_num_threads = 1
        matcher._session = ort.InferenceSession(str(matcher.onnx_path), opts,
                                                providers=["CPUExecutionProvider"])
    return matcher._session


def dense_attributes(ei: torch.Tensor, ea: torch.Tensor, n: int) -> np.ndarray:
    """[n, n] a_ij of edge j -> i, 0 off the graph, from a pair item's edges."""
    adj = np.zeros((n, n), np.float32)
    src, dst = ei.numpy()
    adj[dst, src] = ea[:, 0].numpy()
    return adj


def onnx_outputs(matcher, items: list) -> list[np.ndarray]:
    """[n, m] Y of each pair item, one session call a pair."""
    sess = session(matcher)
    out = []
    for it in items:
        n, m = len(it.x_a), len(it.x_b)
        if matcher.n_max and n > matcher.n_max:
            raise DataError(f"{matcher.onnx_path}: exported for at most {matcher.n_max} objects "
                            f"on side a, got {n}")
        zeros = (np.zeros((n, 3), np.float32), np.zeros((m, 3), np.float32))
        feed = {"x_a": it.x_a.numpy(), "x_b": it.x_b.numpy(),
                "adj_a": dense_attributes(it.ei_a, it.ea_a, n),
                "adj_b": dense_attributes(it.ei_b, it.ea_b, m),
                "p_a": it.p_a.numpy() if it.p_a is not None else zeros[0],
                "p_b": it.p_b.numpy() if it.p_b is not None else zeros[1]}
        names = {i.name for i in sess.get_inputs()}  # the exporter drops unread inputs
        out.append(sess.run(None, {k: v for k, v in feed.items() if k in names})[0])
    return out
