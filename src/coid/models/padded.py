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
import warnings
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

from coid.data.types import DataError, Pair
from coid.graph import build_graph
from coid.models.common import WORLD_NEEDED, PairItem, masked_softmax
from coid.models.consensus import INDICATOR_CHUNK
from coid.models.dense import fused_projection

JOINT_ROWS = 256  # up to this many nodes, both sides' projections are one product
PER_HEAD_PAIRS = 8  # from this many pairs, attention runs head by head (``attend_per_head``)
SKIP_PADDING = 0.25  # Ψ's projections skip the padding rows above this fraction of a side's
OWN_SOFTMAX = 2048  # from this many entries, ``softmax`` is written out
PACKED_ROWS = 64  # up to this many rows, bf16 products read their weights pre-packed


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


def padded_batch(pairs: list[Pair], cfg) -> PaddedPairs:
    """``padded_pairs([pair_item(p, cfg) for p in pairs])`` straight from the observations: each
    graph's features, Delaunay edges and positions written once into the padded numpy blocks
    (no per-pair tensors, no ground truth). World positions where ``cfg.gnss`` asks for them."""
    B = len(pairs)
    sizes = [(len(p.a), len(p.b)) for p in pairs]
    n = max([s[0] for s in sizes] + [1])
    m = max([s[1] for s in sizes] + [1])
    d = pairs[0].a.features.shape[1] if B else 0
    world = bool(getattr(cfg, "gnss", False))

    def side(obs_list, rows):
        x = np.zeros((B, rows, d), np.float32)
        att = np.zeros((B, rows, rows), np.float32)
        adj = np.zeros((B, rows, rows), bool)
        p = np.zeros((B, rows, 3), np.float32) if world else None
        for k, obs in enumerate(obs_list):
            # CAD's features are column-major: made row-major first, then widened to float32
            x[k, :len(obs)] = np.ascontiguousarray(obs.features)
            (src, dst), ea = build_graph(obs, cfg.plane, cfg.edge_attr)
            att[k, dst, src] = ea[:, 0]
            adj[k, dst, src] = True
            if world:
                if obs.pos_world is None:
                    raise DataError(WORLD_NEEDED)
                p[k, :len(obs)] = obs.pos_world
        lens = np.array([len(o) for o in obs_list])
        mask = np.arange(rows)[None] < lens[:, None]
        return x, att, adj, mask, p

    a, b = side([q.a for q in pairs], n), side([q.b for q in pairs], m)
    t = [None if v is None else torch.from_numpy(v) for v in (*a, *b)]
    return PaddedPairs(t[0], t[5], t[1], t[6], t[2], t[7], t[3], t[8], t[4], t[9], sizes)


def tracing() -> bool:
    """Under an exporter's trace (ONNX): one unpadded pair, no data-dependent branch."""
    return torch.jit.is_tracing() or torch.compiler.is_compiling()


def project(conv, x_a: torch.Tensor, x_b: torch.Tensor, mask_a=None, mask_b=None,
            weights: str = "fp32", bias: bool = True):
    """Query, key, value and root projections of both sides' nodes in one product (inference is
    bound by reading the weights: one read serves both graphs), [B, n, d], [B, m, d] ->
    [B, n, 3HC + out], [B, m, 3HC + out]. With masks [B, n], [B, m] the padding rows are
    skipped (they would double Ψ's flops in a batch of unequal graphs) and come back zero.
    ``weights``: the product's weights, "fp32", "bf16" (``weight_product``) or "int8"
    (``int8_projection``); ``bias`` False leaves the bias out (``attend_per_head`` adds it
    where it is cheaper; not with int8)."""
    w, b = fused_projection(conv)
    packed = int8_projection(conv, w, b) if weights == "int8" else None
    b = b if bias else None

    def lin(x):
        if packed is not None:
            return torch.ops.quantized.linear_dynamic(x, packed)
        return weight_product(conv, x, w, b, weights)

    rows_a = flat_rows(x_a) if mask_a is None else x_a[mask_a]
    rows_b = flat_rows(x_b) if mask_b is None else x_b[mask_b]
    na = rows_a.shape[0]  # not len(): a trace keeps shape[0] symbolic
    if tracing() or na + rows_b.shape[0] <= JOINT_ROWS:
        flat = lin(torch.cat([rows_a, rows_b]))
        flat_a, flat_b = flat[:na], flat[na:]
    else:  # enough rows to amortise the weights' read: no copy into one block
        flat_a, flat_b = lin(rows_a), lin(rows_b)
    out = []
    for x, mask, rows in ((x_a, mask_a, flat_a), (x_b, mask_b, flat_b)):
        if mask is None:
            out.append(rows[None] if tracing() else rows.reshape(x.shape[0], -1, rows.shape[-1]))
        else:
            full = rows.new_zeros(x.shape[0], x.shape[1], rows.shape[-1])
            full[mask] = rows
            out.append(full)
    return out


def batch(t: torch.Tensor) -> int:
    """t's leading (pair) size; 1 where traced, as the exported graph is one pair: a traced size
    becomes a Shape and a Gather in the graph, about 2 µs each a call in ONNX Runtime."""
    return 1 if tracing() else t.shape[0]


def flat_rows(x: torch.Tensor) -> torch.Tensor:
    """[B, n, d] -> [B·n, d] (traced: the one pair's [n, d], with no size read)."""
    return x[0] if tracing() else x.reshape(-1, x.shape[-1])


def autocast_dtype() -> torch.dtype | None:
    """The dtype CPU autocast casts products to, or None outside it (and where traced)."""
    if tracing() or not torch.is_autocast_enabled("cpu"):
        return None
    return torch.get_autocast_dtype("cpu")


def weight_product(owner, x: torch.Tensor, w: torch.Tensor, b: torch.Tensor | None,
                   weights: str = "fp32") -> torch.Tensor:
    """x wᵀ + b in float32. ``weights`` "bf16": the product in bfloat16 (AMX's), from a bf16
    copy of w made once (``cached`` on ``owner``), with float32 out and the bias added in
    float32. Products with weights are what one pair's time goes to (reading the weights);
    autocast would cast the fp32 weights again on every call, which on one pair costs as much
    as the product, and it would run the small attention products in bf16 too, which are
    slower there than in fp32. Up to ``PACKED_ROWS`` rows (one pair, a few) the bf16 product
    reads oneDNN's packed copy of the weights, also made once, which spares oneDNN reordering
    the plain copy on every call: the same numbers. (Packing fp32 weights gained nothing in
    the network: there each product reads its weights from memory.)"""
    if weights != "bf16":
        return F.linear(x, w, b)
    rows = x.numel() // max(x.shape[-1], 1)
    if 0 < rows <= PACKED_ROWS and packed_available() and not tracing():
        pw = cached(owner, ("bf16 packed", w.shape), [w], lambda: torch.ops.mkldnn
                    ._reorder_linear_weight(w.to(torch.bfloat16), PACKED_ROWS))
        y = torch.ops.mkldnn._linear_pointwise(x.to(torch.bfloat16), pw, None, "none", [], "")
    else:
        w16 = cached(owner, ("bf16", w.shape), [w], lambda: w.to(torch.bfloat16))
        y = F.linear(x.to(torch.bfloat16), w16)
    y = y.float()
    return y if b is None else y.add_(b)


def packed_available() -> bool:
    """Whether this torch has oneDNN's linear on pre-packed weights."""
    return torch.backends.mkldnn.is_available() and hasattr(torch.ops.mkldnn,
                                                            "_linear_pointwise")


def int8_available() -> bool:
    return hasattr(torch.ops.quantized, "linear_dynamic") and \
        hasattr(torch, "quantize_per_channel")


def int8_projection(conv, w: torch.Tensor, b: torch.Tensor):
    """The fused projection with int8 weights, symmetric per output channel, for
    ``torch.ops.quantized.linear_dynamic`` (the input is quantized per call): a quarter of the
    fp32 weights' bytes, which bound one pair's latency. Cached as ``cached``."""
    def build():
        scale = (w.abs().amax(1).clamp_min(1e-12) / 127).double()
        with warnings.catch_warnings():  # quantized tensors are deprecated in torch 2.13
            warnings.simplefilter("ignore")
            q = torch.quantize_per_channel(w, scale, torch.zeros(len(w), dtype=torch.long), 0,
                                           torch.qint8)
            return torch.ops.quantized.linear_prepack(q, b)

    return cached(conv, "int8", [w, b], build)


def graph_blocks(adj: torch.Tensor, att: torch.Tensor) -> tuple[torch.Tensor, ...]:
    """What every attention layer reads of one side's graphs, built once a forward pass:
    (no edge [B, 1, n, n] bool, a_ij [B, 1, n, n], has a neighbour [B, 1, n, 1])."""
    edge = adj[:, None]
    return ~edge, att[:, None], edge.any(-1, keepdim=True).to(att.dtype)


def heads(qkvs: torch.Tensor, H: int, C: int) -> tuple[torch.Tensor, ...]:
    """q, k, v [B, H, n, C] of projections [B, n, 3HC + out], in one contiguous block: one
    copy here, none in the three products that read them."""
    return qkvs[..., :3 * H * C].reshape(batch(qkvs), -1, 3, H, C).permute(2, 0, 3, 1, 4) \
        .contiguous().unbind(0)


def softmax(x: torch.Tensor) -> torch.Tensor:
    """``torch.softmax`` over the last dimension, written out for float32 where not traced:
    torch's CPU kernel takes about 10× longer on rows whose length is not a multiple of its
    vector width, as CoID's 5-20 objects are. Small tensors and bf16 (autocast's fp32 softmax)
    keep torch's."""
    if x.dtype != torch.float32 or x.numel() < OWN_SOFTMAX or tracing():
        return torch.softmax(x, -1)
    e = torch.sub(x, x.amax(-1, keepdim=True)).exp_()
    return e.div_(e.sum(-1, keepdim=True))


def column_softmax(s: torch.Tensor, mask_b: torch.Tensor) -> torch.Tensor:
    """``common.masked_softmax`` by ``softmax``: the row SoftMax of [B, n, m] over the valid
    columns, the invalid ones exactly 0."""
    if s.dtype != torch.float32:
        return masked_softmax(s, mask_b)
    m = mask_b[:, None, :]
    return softmax(s.masked_fill(~m, torch.finfo(s.dtype).min)) * m


def attend(conv, qkvs: torch.Tensor, g: tuple[torch.Tensor, ...], bias=None) -> torch.Tensor:
    """``TransformerConv`` (edge_dim 1, root weight) on padded graphs from their projections,
    [B, n, 3HC + out] -> [B, n, out]: ``dense.dense_conv`` without the flat layout; g is
    ``graph_blocks``'. A node without neighbours gets its root term alone, as in PyG.
    ``bias``: the projections' bias where ``qkvs`` lack it (``attend_per_head``).

    Not ``scaled_dot_product_attention``: the message α_ij (v_j + a_ij w_e) needs α itself."""
    H, C = conv.heads, conv.out_channels
    no_edge, a, has_nb = g
    B, n = batch(no_edge), qkvs.shape[1]  # qkvs may be one [1, n, ·] block every pair shares
    if bias is not None or (qkvs.shape[0] == B >= PER_HEAD_PAIRS and not conv.training
                            and not tracing()):
        return attend_per_head(conv, qkvs, g, bias)
    q, k, v = heads(qkvs, H, C)
    we = conv.lin_edge.weight.view(H, C).to(q.dtype)  # e_ij = a_ij w_e
    a = a.to(q.dtype)
    logit = torch.addcmul(q @ k.transpose(-1, -2), a, q @ we[None, :, :, None])
    # a finite fill and a row mask, not -inf and nan_to_num: exports to ONNX without NaN tricks
    logit = logit.mul_(1 / math.sqrt(C)).masked_fill_(no_edge, torch.finfo(logit.dtype).min)
    alpha = softmax(logit).mul_(has_nb.to(logit.dtype))
    if conv.training:
        alpha = F.dropout(alpha, conv.dropout, True)
    if v.shape[0] == B:
        out = alpha @ v
    else:  # the shared values: one product per head over all pairs' rows, v never copied B times
        out = (alpha.transpose(0, 1).reshape(H, B * n, n) @ v[0]).view(H, B, n, C).transpose(0, 1)
    out = out.addcmul_((alpha * a).sum(-1, keepdim=True), we[None, :, None, :])
    if conv.concat:
        return torch.add(qkvs[..., 3 * H * C:], out.transpose(1, 2).reshape(B, -1, H * C))
    return torch.add(qkvs[..., 3 * H * C:], out.mean(1))


def attend_per_head(conv, qkvs: torch.Tensor, g: tuple[torch.Tensor, ...],
                    bias: torch.Tensor | None = None) -> torch.Tensor:
    """``attend`` in eval mode, its products one head at a time on strided views of the
    projections (a batched product reads a row stride): no per-head copy of q, k and v, which
    costs more than the extra calls from about ``PER_HEAD_PAIRS`` pairs on.

    ``bias`` [3HC + out]: the projections' bias where ``qkvs`` lack it (the product then
    writes its output once, not over a copy of the bias). q's enters as a column term b_q·k_j
    of the logits, k's adds one value to a row's logits, which the SoftMax cancels, v's comes
    through α's row sums (1 where a node has a neighbour), the root's is added at the end."""
    H, C = conv.heads, conv.out_channels
    no_edge, a, has_nb = g
    B, n = qkvs.shape[:2]
    we = conv.lin_edge.weight.view(H, C).to(qkvs.dtype)
    a = a.to(qkvs.dtype)

    def part(p, h):  # [B, n, C] of q (p 0), k (1) or v (2), head h
        return qkvs[..., (p * H + h) * C:(p * H + h + 1) * C]

    flat = qkvs.flatten(0, 1)  # [B n, F], a view
    qe = torch.stack([flat[:, h * C:(h + 1) * C] @ we[h] for h in range(H)], 1)  # [B n, H]
    if bias is None:
        logit = torch.stack([torch.bmm(part(0, h), part(1, h).transpose(1, 2))
                             for h in range(H)], 1)
    else:
        bq, bv = bias[:H * C].view(H, C), bias[2 * H * C:3 * H * C].view(H, C)
        logit = torch.stack([torch.baddbmm((part(1, h) @ bq[h])[:, None], part(0, h),
                                           part(1, h).transpose(1, 2)) for h in range(H)], 1)
        qe = qe + (bq * we).sum(-1)
    logit = torch.addcmul(logit, a, qe.view(B, n, H).transpose(1, 2)[..., None])
    logit = logit.mul_(1 / math.sqrt(C)).masked_fill_(no_edge, torch.finfo(logit.dtype).min)
    alpha = softmax(logit).mul_(has_nb.to(logit.dtype))
    ae = (alpha * a).sum(-1, keepdim=True)  # [B, H, n, 1]
    out = [torch.bmm(alpha[:, h], part(2, h)).addcmul_(ae[:, h], we[h]) for h in range(H)]
    if bias is not None:
        out = [o.addcmul_(has_nb[:, 0], bv[h]) for h, o in enumerate(out)]
    root = qkvs[..., 3 * H * C:]
    out = torch.add(root, torch.cat(out, -1) if conv.concat else torch.stack(out, 1).mean(1))
    return out if bias is None else out.add_(bias[3 * H * C:])


def gnn_pair(net, x_a, x_b, g_a, g_b, mask_a=None, mask_b=None, first=None, final=True,
             weights: str = "fp32"):
    """``AttentionalGNN._run`` of Ψ or Ψ₂ on both sides at once: g_a, g_b the sides'
    ``graph_blocks``, masks as ``project``'s; ``first`` the first layer's projections of both
    sides where the caller has them (then x_a, x_b are unused); ``final`` False stops before
    the final Linear (the caller folds it into what follows); ``weights`` as ``project``'s."""
    last = len(net.convs) - 1
    drop = net.training and net.dropout > 0  # F.dropout is a no-op in eval: skip its calls
    # batched fp32 inference: the projections without their bias, which attention adds
    late = not (weights == "int8" or net.training or tracing() or autocast_dtype()) \
        and g_a[0].shape[0] >= PER_HEAD_PAIRS
    for l, conv in enumerate(net.convs):  # noqa: E741
        b = fused_projection(conv)[1] if late and not (l == 0 and first is not None) else None
        qa, qb = first if l == 0 and first is not None else project(conv, x_a, x_b, mask_a,
                                                                    mask_b, weights, b is None)
        x_a, x_b = attend(conv, qa, g_a, b), attend(conv, qb, g_b, b)
        if net.final_linear or l < last:
            x_a, x_b = x_a.relu_(), x_b.relu_()
        if drop and not net.final_linear:
            x_a, x_b = (F.dropout(x, net.dropout, True) for x in (x_a, x_b))
    if net.final_linear and final:
        if drop:
            x_a, x_b = (F.dropout(x, net.dropout, True) for x in (x_a, x_b))
        w = "fp32" if weights == "int8" else weights  # int8 covers the attention layers only
        x_a, x_b = (weight_product(net.final, x, net.final.weight, net.final.bias, w)
                    for x in (x_a, x_b))
    return x_a, x_b


def distances(p_a: torch.Tensor, p_b: torch.Tensor) -> torch.Tensor:
    """[B, n, m] ‖p_i − p'_j‖: one batched ``cdist``; written out where traced (ONNX has no
    cdist), the same numbers on CoID's sizes (cdist takes the direct form below 25 rows)."""
    if tracing():
        return (p_a[:, :, None] - p_b[:, None]).square().sum(-1).sqrt()
    return torch.cdist(p_a, p_b)


def indicator_table(model, steps: int, n: int) -> torch.Tensor:
    """U [K, rows, r] of eval mode, rows ≥ n in whole chunks: row i of step k is
    ``ConsensusMixin.indicators``' row i, whatever n the table was built for."""
    rows = max(1, -(-n // INDICATOR_CHUNK)) * INDICATOR_CHUNK
    if not steps:
        return torch.zeros(0, rows, model.cfg.r)
    with torch.inference_mode(False), torch.no_grad():  # cached past an inference block
        return torch.stack([model.indicators(k, 1, rows)[0] for k in range(steps)])


def consensus_weights(model, U: torch.Tensor) -> tuple[torch.Tensor, ...]:
    """What eval-mode consensus steps read, derived from the weights once (``cached``):

    - P [K, rows, F₀] = U W₀ᵀ, Ψ₂'s first projections (query, key, value, root) of the
      indicators without their bias. They are linear in U, so side b's, of Yᵀ U, are Yᵀ P: the
      first layer's product leaves the loop.
    - W [r', r'] = W₁ W_f and b₁: φ's first Linear after Ψ₂'s final one, with no nonlinearity
      between, so W₁(W_f o + b_f) + b₁ − W₁(W_f o' + b_f) = W o − W o' + b₁ (the same numbers
      up to rounding).
    """
    conv0, lin1 = model.psi2.convs[0], model.phi[0]
    sources = [U, lin1.weight, lin1.bias, *(p for p in conv0.parameters())]
    if model.psi2.final_linear:
        sources += [model.psi2.final.weight]

    def build():
        w0, _ = fused_projection(conv0)
        W = lin1.weight @ model.psi2.final.weight if model.psi2.final_linear else lin1.weight
        return F.linear(U, w0), W, lin1.bias

    # under autocast P comes out in its dtype: a table kept from an fp32 call must not serve it
    return cached(model, ("consensus", U.shape, autocast_dtype()), sources, build)


def cached(model, key, sources: list[torch.Tensor], build):
    """``build()``, kept on ``model`` while ``sources`` are unchanged (their version counters
    and storage). Built afresh where traced (the weights are symbols), where a gradient is
    needed, and for inference tensors (they keep no version counter)."""
    if tracing() or any(s.is_inference() for s in sources) or (
            torch.is_grad_enabled() and any(s.requires_grad for s in sources)):
        return build()
    version = tuple((s._version, s.data_ptr()) for s in sources)
    store = model.__dict__.setdefault("_derived", {})
    hit = store.get(key)
    if hit is None or hit[0] != version:
        with torch.inference_mode(False), torch.no_grad():  # usable past an inference block
            hit = store[key] = (version, build())
    return hit[1]


def infer(model, x_a, x_b, adj_a, adj_b, att_a, att_b, mask_a, mask_b, p_a, p_b,
          U: torch.Tensor, flat_a=None, flat_b=None, weights: str = "fp32") -> torch.Tensor:
    """Y [B, n, m] of DMGM (Eq. 5-10) on padded pairs, in eval mode (φ without its dropout,
    the consensus weights folded); U [K, ≥n, r] the indicators of the K
    steps (K = len(U)); ``flat_a``, ``flat_b`` the masks Ψ's projections skip padding by (None:
    no padding, as in the exported graph); ``weights`` those of the products with weights in
    the attention layers (``project``) and Ψ's final Linear: "fp32", "bf16" or "int8" (the
    attention layers' only)."""
    cfg = model.cfg
    valid = (mask_a[:, :, None] & mask_b[:, None, :]).to(x_a.dtype)
    g_a, g_b = graph_blocks(adj_a, att_a), graph_blocks(adj_b, att_b)
    H, Hp = gnn_pair(model.psi, x_a, x_b, g_a, g_b, flat_a, flat_b, weights=weights)
    S = (H @ Hp.transpose(1, 2)) * valid
    G = None
    if cfg.gnss:
        G = valid / distances(p_a, p_b).clamp_min(cfg.gnss_eps)
        if cfg.gnss_in_consensus:
            S = S + G
    n = x_a.shape[1]
    row = mask_a[:, :, None].to(S.dtype)
    if U.shape[0]:
        P, W, b1 = consensus_weights(model, U)
        b0 = fused_projection(model.psi2.convs[0])[1]
        lin2 = model.phi[3]
    for k in range(U.shape[0]):
        # side a's first projections are the table's, one block for every pair (a padding row
        # carries junk no valid row attends to); side b's are Yᵀ P over a's valid rows
        Yt = (column_softmax(S, mask_b) * row).transpose(1, 2)  # [B, m, n]
        Pb = torch.addmm(b0, Yt.reshape(-1, n), P[k, :n]).view(batch(Yt), -1, P.shape[-1])
        o, op = gnn_pair(model.psi2, None, None, g_a, g_b, first=((P[k, :n] + b0)[None], Pb),
                         final=False, weights=weights)
        h = F.linear(torch.cat([o, op], 1), W)  # φ's first layer on both sides, one product
        d = torch.sub((h[:, :n] + b1)[:, :, None], h[:, None, n:])  # [B, n, m, r']
        S = S + F.linear(d.relu_(), lin2.weight, lin2.bias).squeeze(-1) * valid
    if G is not None and not cfg.gnss_in_consensus:
        S = S + G
    return column_softmax(S, mask_b) * row


def infer_pairs(model, pp: PaddedPairs, steps: int | None = None,
                precision: str = "fp32") -> torch.Tensor:
    """Y [B, n, m] of the padded pairs, in eval mode; ``precision`` "bf16" runs the products
    with weights in bf16 (``weight_product``; everything else fp32), "int8" the attention
    layers' projections with int8 weights (``int8_projection``; everything else fp32)."""
    K = model.cfg.steps if steps is None else steps
    U = model.padded_indicators(K, pp.x_a.shape[1])
    # Ψ skips padding rows only where there are many: gathering the valid rows and scattering
    # the projections back costs more than the products on a few (a batch sorted by size)
    flat = [mk if float(mk.float().mean()) < 1 - SKIP_PADDING else None
            for mk in (pp.mask_a, pp.mask_b)]
    args = (pp.x_a, pp.x_b, pp.adj_a, pp.adj_b, pp.att_a, pp.att_b, pp.mask_a, pp.mask_b,
            pp.p_a, pp.p_b, U, *flat)
    return infer(model, *args, weights=precision)
