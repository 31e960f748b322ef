"""``coid export-onnx METHOD OUT.onnx``: a method's network as an ONNX graph; decisions stay numpy.

DMGM (``dmgm``, ``dmgm-nognss``, any checkpoint of the architecture): one pair per call,

    x_a [n, 900], x_b [m, 900]   appearance features (float32)
    adj_a [n, n], adj_b [m, m]   edge attribute a_ij of edge j -> i, 0 off the Delaunay graph
    p_a [n, 3], p_b [m, 3]       world positions (read only by a config with the GNSS term)
    ->  Y [n, m]                 the row SoftMax correspondence (Eq. 10)

n and m are dynamic. The K steps' consensus indicators are a constant table of ``N_MAX`` rows,
sliced to n: a pair of more objects on side a is refused by the runtime. The graph is
``coid.models.padded.infer`` itself (B = 1, no padding), so it is the torch path's arithmetic.
The row-std θ, the GNSS prior and the Hungarian stay in numpy (``coid.matchers.dmgm``); the
config and θ travel in the file's metadata (``coid.config``, ``coid.threshold``).

coid's learned scorer (``coid``, ``coid-nognss``): its MLP, candidate features [N, F] ->
probability [N] (feature standardisation included; the features' order is ``coid.features``).

The baselines (``gcn-gm``, ``dgmc``, ``bdgm``) are refused: see ``REFUSED``.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import torch
from torch import nn

from coid.data.types import FEATURE_DIM, DataError

N_MAX = 256  # rows of the exported indicator table: objects on side a, at most
OPSET = 18
REFUSED = ("the baselines' spline convolution weighs each edge by its 2-d Cartesian "
           "pseudo-coordinates, which the [n, n] edge-attribute input cannot carry (and BDGM "
           "draws its Monte-Carlo masks by each node's row); not exported")
SCORERS = {"coid": "gnss", "coid-nognss": "nognss", "coid-nognss-track": "nognss"}


class DmgmGraph(nn.Module):
    """DMGM on one unpadded pair, the ONNX export's interface (module docstring)."""

    def __init__(self, model, n_max: int = N_MAX, steps: int | None = None):
        super().__init__()
        self.model = model.eval()
        K = model.cfg.steps if steps is None else steps
        self.register_buffer("U", model.padded_indicators(K, n_max)[:, :n_max].clone())

    def forward(self, x_a, x_b, adj_a, adj_b, p_a, p_b):
        from coid.models.padded import infer

        ones_a = torch.ones_like(x_a[None, :, 0], dtype=torch.bool)  # [1, n]
        ones_b = torch.ones_like(x_b[None, :, 0], dtype=torch.bool)
        Y = infer(self.model, x_a[None], x_b[None], adj_a[None] != 0, adj_b[None] != 0,
                  adj_a[None], adj_b[None], ones_a, ones_b, p_a[None], p_b[None], self.U)
        return Y[0]


class ScorerGraph(nn.Module):
    """coid's ``PairScorer`` MLP in torch: [N, F] features -> [N] probability."""

    def __init__(self, scorer):
        super().__init__()
        self.register_buffer("mu", torch.as_tensor(np.asarray(scorer.mu, np.float32)))
        self.register_buffer("sd", torch.as_tensor(np.asarray(scorer.sd, np.float32)))
        self.lins = nn.ModuleList()
        for w, b in scorer.layers:
            lin = nn.Linear(w.shape[0], w.shape[1])
            lin.weight.data = torch.as_tensor(np.asarray(w, np.float32).T.copy())
            lin.bias.data = torch.as_tensor(np.asarray(b, np.float32))
            self.lins.append(lin)

    def forward(self, feats):
        h = (feats - self.mu) / self.sd
        for k, lin in enumerate(self.lins):
            h = lin(h)
            if k < len(self.lins) - 1:
                h = torch.relu(h)
        return torch.sigmoid(h[..., 0].clamp(-30, 30))


def example_inputs(n: int = 5, m: int = 6) -> tuple[torch.Tensor, ...]:
    g = torch.Generator().manual_seed(0)
    adj = [(torch.rand(k, k, generator=g) * (1 - torch.eye(k))) for k in (n, m)]
    return (torch.rand(n, FEATURE_DIM, generator=g), torch.rand(m, FEATURE_DIM, generator=g),
            adj[0], adj[1], torch.rand(n, 3, generator=g), torch.rand(m, 3, generator=g))


def _export(module: nn.Module, args: tuple, names: list[str], dims: dict, out: Path,
            meta: dict, output: str) -> Path:
    import onnx

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".partial")
    # TorchScript's exporter: seconds where torch.export's takes minutes on the K unrolled steps
    with torch.inference_mode(False), torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(module.eval(), args, str(tmp), input_names=names,
                          output_names=[output], dynamic_axes=dims, opset_version=OPSET,
                          dynamo=False)
    proto = onnx.load(str(tmp))
    for k, v in meta.items():
        proto.metadata_props.add(key=k, value=v)
    onnx.save(proto, str(tmp))
    tmp.replace(out)
    return out


def export_dmgm(model, out, method: str, threshold: float, n_max: int = N_MAX) -> Path:
    """Write ``model`` (a DMGM) as ONNX to ``out``."""
    dims = {"x_a": {0: "n"}, "x_b": {0: "m"}, "adj_a": {0: "n", 1: "n"},
            "adj_b": {0: "m", 1: "m"}, "p_a": {0: "n"}, "p_b": {0: "m"}, "Y": {0: "n", 1: "m"}}
    meta = {"coid.method": method, "coid.arch": "dmgm", "coid.n_max": str(n_max),
            "coid.config": json.dumps(model.cfg.to_dict()), "coid.threshold": repr(threshold)}
    return _export(DmgmGraph(model, n_max), example_inputs(), list(dims)[:6], dims, out, meta,
                   "Y")


def export_scorer(method: str, out, checkpoint=None) -> Path:
    from coid.matchers.registry import shipped_weights
    from coid.matchers.scorer import PairScorer

    scorer = PairScorer(SCORERS[method], checkpoint or shipped_weights(method))
    feats = torch.rand(7, len(scorer.features))
    dims = {"feats": {0: "N"}, "p": {0: "N"}}
    meta = {"coid.method": method, "coid.features": json.dumps(list(scorer.features)),
            "coid.threshold": repr(scorer.p_min)}
    return _export(ScorerGraph(scorer), (feats,), ["feats"], dims, out, meta, "p")


def export_method(name: str, out, checkpoint=None) -> Path:
    """``coid export-onnx``'s work: method ``name``'s network (or coid's scorer) to ``out``."""
    from coid.matchers.registry import get_matcher, method

    if name in SCORERS:
        return export_scorer(name, out, checkpoint)
    if not method(name).network:
        raise DataError(f"method '{name}' is learning-free: it has no network to export")
    matcher = get_matcher(name, **({"checkpoint": checkpoint} if checkpoint else {}))
    if getattr(matcher, "arch", None) != "dmgm":
        raise DataError(f"method '{name}': {REFUSED}")
    if matcher.onnx_path is not None:
        raise DataError(f"{checkpoint}: already an ONNX file")
    return export_dmgm(matcher.model, out, name, matcher.threshold)
