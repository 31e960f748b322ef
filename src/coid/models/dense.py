"""Dense evaluation of PyG attention layers on batches of small graphs: the same numbers, fewer ops.

A CoID graph has 5-18 nodes, so PyG's gather/scatter message passing spends most of its time
in per-edge bookkeeping. Here each graph is a dense [n, n] block: for ``TransformerConv`` with a
1-d edge attribute a_ij, the edge embedding is a_ij · w_e, so the attention logit is
q_i·k_j + a_ij (q_i·w_e) and the message α_ij (v_j + a_ij w_e) — all batched matrix products over
[B, heads, n, n]. ``dense_conv`` reproduces ``TransformerConv.forward`` from the same weights,
attention-coefficient dropout (``conv.dropout``, the authors' 0.5) included while training.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch_geometric.nn import TransformerConv


@dataclass
class DenseGraphs:
    """A flat batch of G graphs, each as a dense block padded to n nodes."""

    graph: torch.Tensor  # [N] graph of each flat node
    local: torch.Tensor  # [N] its index inside its graph
    adj: torch.Tensor  # [G, n, n] bool, adj[g, i, j]: edge j -> i
    att: torch.Tensor  # [G, n, n] edge attribute a_ij, 0 where there is no edge

    def scatter(self, x: torch.Tensor) -> torch.Tensor:
        """[N, ...] flat -> [G, n, ...] padded with zeros."""
        out = x.new_zeros((self.adj.shape[0], self.adj.shape[1]) + tuple(x.shape[1:]))
        out[self.graph, self.local] = x
        return out

    def gather(self, x: torch.Tensor) -> torch.Tensor:
        """[G, n, ...] padded -> [N, ...] flat."""
        return x[self.graph, self.local]


def dense_graphs(edge_index: torch.Tensor, edge_attr: torch.Tensor, batch: torch.Tensor,
                 n_graphs: int) -> DenseGraphs:
    """Dense blocks of the flat PyG batch (nodes ordered by graph, as PyG batches are)."""
    counts = torch.bincount(batch, minlength=n_graphs)
    ptr = torch.zeros(n_graphs + 1, dtype=torch.long)
    ptr[1:] = counts.cumsum(0)
    local = torch.arange(len(batch)) - ptr[batch]
    n = int(counts.max()) if len(batch) else 1
    src, dst = edge_index
    g = batch[dst]
    adj = torch.zeros(n_graphs, n, n, dtype=torch.bool)
    att = torch.zeros(n_graphs, n, n, dtype=edge_attr.dtype)
    adj[g, local[dst], local[src]] = True
    att[g, local[dst], local[src]] = edge_attr[:, 0]
    return DenseGraphs(batch, local, adj, att)


_FUSED: dict[int, tuple] = {}


def fused_projection(conv: TransformerConv) -> tuple[torch.Tensor, torch.Tensor]:
    """(W [4 HC or 3 HC + C, d], b) of query, key, value and root weight in one matrix, so that
    one pass over the input reads them (inference is bound by reading the weights). Cached while
    the weights are unchanged and no gradient is needed."""
    lins = (conv.lin_query, conv.lin_key, conv.lin_value, conv.lin_skip)
    # traced (ONNX export): weights are symbols; inference tensors (a network built inside
    # torch.inference_mode) keep no version counter: either way, no cache
    if torch.compiler.is_compiling() or conv.lin_query.weight.is_inference():
        return torch.cat([lin.weight for lin in lins]), torch.cat([lin.bias for lin in lins])
    key = id(conv)
    version = tuple((lin.weight._version, lin.bias._version, lin.weight.data_ptr()) for lin in lins)
    grad = torch.is_grad_enabled() and conv.lin_query.weight.requires_grad
    hit = _FUSED.get(key)
    if grad:  # training: the products must carry the gradient to each weight
        return torch.cat([lin.weight for lin in lins]), torch.cat([lin.bias for lin in lins])
    if hit is not None and hit[0] == version:
        return hit[1], hit[2]
    with torch.inference_mode(False), torch.no_grad():  # cached past an inference block
        w = torch.cat([lin.weight for lin in lins])
        b = torch.cat([lin.bias for lin in lins])
    _FUSED[key] = (version, w, b)
    return w, b


def dense_conv(conv: TransformerConv, x: torch.Tensor, g: DenseGraphs) -> torch.Tensor:
    """``conv`` (edge_dim 1, root weight, no beta) on flat nodes [N, d] -> [N, out]: the
    projections on the flat nodes (no padding), the attention on the dense blocks."""
    H, C = conv.heads, conv.out_channels
    qkvs = torch.nn.functional.linear(x, *fused_projection(conv))
    qkv, skip = qkvs[:, :3 * H * C], qkvs[:, 3 * H * C:]
    G, n = g.adj.shape[:2]
    q, k, v = g.scatter(qkv).view(G, n, 3, H, C).permute(2, 0, 3, 1, 4)  # each [G, H, n, C]
    we = conv.lin_edge.weight.view(H, C)  # lin_edge has no bias: e_ij = a_ij w_e
    att = g.att[:, None]  # [G, 1, n, n]
    logit = (q @ k.transpose(-1, -2) + att * (q @ we[None, :, :, None])) / math.sqrt(C)
    logit = logit.masked_fill(~g.adj[:, None], float("-inf"))
    alpha = torch.softmax(logit, dim=-1).nan_to_num(0.0)  # a node without neighbours gets 0
    alpha = torch.nn.functional.dropout(alpha, conv.dropout, conv.training)
    out = alpha @ v + (alpha * att).sum(-1, keepdim=True) * we[None, :, None, :]
    out = g.gather(out.transpose(1, 2))  # [N, H, C]
    out = out.reshape(len(x), H * C) if conv.concat else out.mean(1)
    return out + skip
