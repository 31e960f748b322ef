"""DMGM's inference on padded dense pairs: the same numbers as ``DMGM.forward``, less bookkeeping.

``DMGM.forward`` runs Ψ and Ψ₂ on a flat PyG batch of both sides and scatters to dense [B, n, m]
blocks around every layer: on CoID's 5-20-object graphs most of its time is indexing, not
arithmetic. Here each side stays a padded [B, n, d] tensor with its [B, n, n] adjacency and
edge-attribute blocks from start to end, so a consensus step is a few batched matrix products:
no scatter, no gather, no flat batch. It is also the graph ``coid export-onnx`` traces (B = 1,
no padding), so the ONNX network and the torch one share one definition.

Padding rows carry junk through the layers (never NaN); every score is multiplied by the valid
block and every attention is masked by the adjacency, so they never reach a valid entry.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F

from coid.models.common import PairItem, masked_softmax
from coid.models.consensus import INDICATOR_CHUNK
from coid.models.dense import fused_projection

JOINT_ROWS = 256  # up to this many nodes, both sides' projections are one product


@dataclass
class PaddedPairs:
    """B pairs as padded dense tensors (side a n_max rows, side b m_max)."""

    x_a: torch.Tensor  # [B, n, d]
    x_b: torch.Tensor  # [B, m, d]
    att_a: torch.Tensor  # [B, n, n] edge attribute a_ij of edge j -> i, 0 off the graph
    att_b: torch.Tensor  # [B, m, m]
    adj_a: torch.Tensor  # [B, n, n] bool
    adj_b: torch.Tensor  # [B, m, m] bool
    mask_a: torch.Tensor  # [B, n] valid rows
    mask_b: torch.Tensor  # [B, m] valid columns
    p_a: torch.Tensor | None  # [B, n, 3] world positions
    p_b: torch.Tensor | None  # [B, m, 3]
    sizes: list[tuple[int, int]]


def padded_pairs(items: list[PairItem]) -> PaddedPairs:
    """Pad the pairs' tensors into one batch (1-d edge attributes only)."""
    B = len(items)
    n = max([len(it.x_a) for it in items] + [1])
    m = max([len(it.x_b) for it in items] + [1])
    d = items[0].x_a.shape[1]

    def side(xs, eis, eas, rows):
        x = torch.zeros(B, rows, d)
        att = torch.zeros(B, rows, rows)
        adj = torch.zeros(B, rows, rows, dtype=torch.bool)
        mask = torch.zeros(B, rows, dtype=torch.bool)
        for k, (xk, ei, ea) in enumerate(zip(xs, eis, eas)):
            x[k, :len(xk)] = xk
            mask[k, :len(xk)] = True
            src, dst = ei
            att[k, dst, src] = ea[:, 0]
            adj[k, dst, src] = True
        return x, att, adj, mask

    xa, atta, adja, ma = side([i.x_a for i in items], [i.ei_a for i in items],
                              [i.ea_a for i in items], n)
    xb, attb, adjb, mb = side([i.x_b for i in items], [i.ei_b for i in items],
                              [i.ea_b for i in items], m)
    p_a = p_b = None
    if all(it.p_a is not None and it.p_b is not None for it in items):
        p_a, p_b = torch.zeros(B, n, 3), torch.zeros(B, m, 3)
        for k, it in enumerate(items):
            p_a[k, :len(it.p_a)] = it.p_a
            p_b[k, :len(it.p_b)] = it.p_b
    return PaddedPairs(xa, xb, atta, attb, adja, adjb, ma, mb, p_a, p_b,
                       [(len(it.x_a), len(it.x_b)) for it in items])


def tracing() -> bool:
    """Under an exporter's trace (ONNX): one unpadded pair, no data-dependent branch."""
    return torch.jit.is_tracing() or torch.compiler.is_compiling()


def project(conv, x_a: torch.Tensor, x_b: torch.Tensor, mask_a=None, mask_b=None):
    """Query, key, value and root projections of both sides' nodes in one product (inference is
    bound by reading the weights: one read serves both graphs), [B, n, d], [B, m, d] ->
    [B, n, 3HC + out], [B, m, 3HC + out]. With masks [B, n], [B, m] the padding rows are
    skipped (they would double Ψ's flops in a batch of unequal graphs) and come back zero."""
    w, b = fused_projection(conv)
    rows_a = x_a.reshape(-1, x_a.shape[-1]) if mask_a is None else x_a[mask_a]
    rows_b = x_b.reshape(-1, x_b.shape[-1]) if mask_b is None else x_b[mask_b]
    na = rows_a.shape[0]  # not len(): a trace keeps shape[0] symbolic
    if tracing() or na + rows_b.shape[0] <= JOINT_ROWS:
        flat = F.linear(torch.cat([rows_a, rows_b]), w, b)
        flat_a, flat_b = flat[:na], flat[na:]
    else:  # enough rows to amortise the weights' read: no copy into one block
        flat_a, flat_b = F.linear(rows_a, w, b), F.linear(rows_b, w, b)
    out = []
    for x, mask, rows in ((x_a, mask_a, flat_a), (x_b, mask_b, flat_b)):
        if mask is None:
            out.append(rows.reshape(x.shape[0], x.shape[1], -1))
        else:
            full = rows.new_zeros(x.shape[0], x.shape[1], rows.shape[-1])
            full[mask] = rows
            out.append(full)
    return out


def graph_blocks(adj: torch.Tensor, att: torch.Tensor) -> tuple[torch.Tensor, ...]:
    """What every attention layer reads of one side's graphs, built once a forward pass:
    (no edge [B, 1, n, n] bool, a_ij [B, 1, n, n], has a neighbour [B, 1, n, 1])."""
    edge = adj[:, None]
    return ~edge, att[:, None], edge.any(-1, keepdim=True).to(att.dtype)


def attend(conv, qkvs: torch.Tensor, g: tuple[torch.Tensor, ...]) -> torch.Tensor:
    """``TransformerConv`` (edge_dim 1, root weight) on padded graphs from their projections,
    [B, n, 3HC + out] -> [B, n, out]: ``dense.dense_conv`` without the flat layout; g is
    ``graph_blocks``'. A node without neighbours gets its root term alone, as in PyG."""
    H, C = conv.heads, conv.out_channels
    B, n = qkvs.shape[:2]
    no_edge, a, has_nb = g
    q, k, v = qkvs[..., :3 * H * C].reshape(B, n, 3, H, C).permute(2, 0, 3, 1, 4)
    we = conv.lin_edge.weight.view(H, C).to(q.dtype)  # e_ij = a_ij w_e
    a = a.to(q.dtype)
    logit = (q @ k.transpose(-1, -2) + a * (q @ we[None, :, :, None])) / math.sqrt(C)
    # a finite fill and a row mask, not -inf and nan_to_num: exports to ONNX without NaN tricks
    logit = logit.masked_fill(no_edge, torch.finfo(logit.dtype).min)
    alpha = torch.softmax(logit, dim=-1) * has_nb.to(logit.dtype)
    if conv.training:
        alpha = F.dropout(alpha, conv.dropout, True)
    out = alpha @ v + (alpha * a).sum(-1, keepdim=True) * we[None, :, None, :]
    out = out.transpose(1, 2)  # [B, n, H, C]
    out = out.reshape(B, n, H * C) if conv.concat else out.mean(2)
    return out + qkvs[..., 3 * H * C:]


def gnn_pair(net, x_a, x_b, g_a, g_b, mask_a=None, mask_b=None):
    """``AttentionalGNN._run`` of Ψ or Ψ₂ on both sides at once: g_a, g_b the sides'
    ``graph_blocks``, masks as ``project``'s."""
    last = len(net.convs) - 1
    drop = net.training and net.dropout > 0  # F.dropout is a no-op in eval: skip its calls
    for l, conv in enumerate(net.convs):  # noqa: E741
        qa, qb = project(conv, x_a, x_b, mask_a, mask_b)
        x_a, x_b = attend(conv, qa, g_a), attend(conv, qb, g_b)
        if net.final_linear or l < last:
            x_a, x_b = F.relu(x_a), F.relu(x_b)
        if drop and not net.final_linear:
            x_a, x_b = (F.dropout(x, net.dropout, True) for x in (x_a, x_b))
    if net.final_linear:
        if drop:
            x_a, x_b = (F.dropout(x, net.dropout, True) for x in (x_a, x_b))
        x_a, x_b = net.final(x_a), net.final(x_b)
    return x_a, x_b


def distances(p_a: torch.Tensor, p_b: torch.Tensor) -> torch.Tensor:
    """[B, n, m] ‖p_i − p'_j‖: one batched ``cdist``; written out where traced (ONNX has no
    cdist), the same numbers on CoID's sizes (cdist takes the direct form below 25 rows)."""
    if tracing():
        return (p_a[:, :, None] - p_b[:, None]).square().sum(-1).sqrt()
    return torch.cdist(p_a, p_b)


def phi(model, o: torch.Tensor, op: torch.Tensor) -> torch.Tensor:
    """φ(o_i − o'_j) [B, n, m] as ``ConsensusMixin.phi_of_difference``; in eval its hidden
    [B, n, m, r'] block is rectified in place (one such block, not three)."""
    if model.training:
        return model.phi_of_difference(o, op)
    lin1, lin2 = model.phi[0], model.phi[3]
    h = F.linear(o, lin1.weight, lin1.bias)[:, :, None, :] - F.linear(op, lin1.weight)[:, None]
    return F.linear(h.relu_(), lin2.weight, lin2.bias).squeeze(-1)


def indicator_table(model, steps: int, n: int) -> torch.Tensor:
    """U [K, rows, r] of eval mode, rows ≥ n in whole chunks: row i of step k is
    ``ConsensusMixin.indicators``' row i, whatever n the table was built for."""
    rows = max(1, -(-n // INDICATOR_CHUNK)) * INDICATOR_CHUNK
    if not steps:
        return torch.zeros(0, rows, model.cfg.r)
    with torch.inference_mode(False), torch.no_grad():  # cached past an inference block
        return torch.stack([model.indicators(k, 1, rows)[0] for k in range(steps)])


def infer(model, x_a, x_b, adj_a, adj_b, att_a, att_b, mask_a, mask_b, p_a, p_b,
          U: torch.Tensor, flat_a=None, flat_b=None) -> torch.Tensor:
    """Y [B, n, m] of DMGM (Eq. 5-10) on padded pairs; U [K, ≥n, r] the indicators of the K
    steps (K = len(U)); ``flat_a``, ``flat_b`` the masks Ψ's projections skip padding by (None:
    no padding, as in the exported graph)."""
    cfg = model.cfg
    valid = (mask_a[:, :, None] & mask_b[:, None, :]).to(x_a.dtype)
    g_a, g_b = graph_blocks(adj_a, att_a), graph_blocks(adj_b, att_b)
    H, Hp = gnn_pair(model.psi, x_a, x_b, g_a, g_b, flat_a, flat_b)
    S = (H @ Hp.transpose(1, 2)) * valid
    G = None
    if cfg.gnss:
        G = valid / distances(p_a, p_b).clamp_min(cfg.gnss_eps)
        if cfg.gnss_in_consensus:
            S = S + G
    n = x_a.shape[1]
    row = mask_a[:, :, None].to(S.dtype)
    for k in range(U.shape[0]):
        Uk = U[k, :n][None] * row  # [B, n, r]
        Ut = masked_softmax(S, mask_b).transpose(1, 2) @ Uk
        o, op = gnn_pair(model.psi2, Uk, Ut, g_a, g_b)
        S = S + phi(model, o, op) * valid
    if G is not None and not cfg.gnss_in_consensus:
        S = S + G
    return masked_softmax(S, mask_b) * row


def infer_pairs(model, pp: PaddedPairs, steps: int | None = None,
                precision: str = "fp32") -> torch.Tensor:
    """Y [B, n, m] of the padded pairs, in eval mode; ``precision`` "bf16" runs the products
    under bf16 autocast (the softmax and the sums stay fp32)."""
    K = model.cfg.steps if steps is None else steps
    U = model.padded_indicators(K, pp.x_a.shape[1])
    flat = [None if bool(mk.all()) else mk for mk in (pp.mask_a, pp.mask_b)]
    args = (pp.x_a, pp.x_b, pp.adj_a, pp.adj_b, pp.att_a, pp.att_b, pp.mask_a, pp.mask_b,
            pp.p_a, pp.p_b, U, *flat)
    if precision == "bf16":
        with torch.autocast("cpu", dtype=torch.bfloat16):
            return infer(model, *args).float()
    return infer(model, *args)
