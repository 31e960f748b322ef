"""DMGM: masked deep graph matching for correspondence identification (paper §III).

Symbols follow the paper. For a pair of graphs G (n objects) and G' (n' objects):

- Ψ: attentional GNN, L PyG ``TransformerConv`` layers with the edge attribute A_ij (Eq. 3-4; the
  root weight is W_x); heads concatenated after inner layers, averaged after the last;
- S = H H'ᵀ (Eq. 5);
- consensus (Eq. 6-7) as DGMC defines it: random indicators U ∈ R^{n×r} on G,
  o = Ψ₂(U, A), o' = Ψ₂(softmax(S)ᵀ U, A'), d_ij = o_i − o'_j, S_ij ← S_ij + φ(d_ij), K steps;
- GNSS location consistency G_ij = 1 / max(‖p_i − p'_j‖, eps) on world positions (Eq. 9), added
  after the consensus steps (Eq. 10) or, as an option, before them;
- Y = row-wise SoftMax(S) over the valid columns (Eq. 11 of the text);
- non-covisible removal: row i is kept iff the population std of Y_i,: is ≥ θ; then Hungarian on
  the kept rows (``decide``).

Pairs are batched: both graphs of every pair run through Ψ as one flat PyG batch, then S, U, D, Y
are dense [B, n_max, n'_max] tensors with masks, so a pair's result never depends on its batch.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

import numpy as np
import torch
import torch.nn.functional as F
from scipy.optimize import linear_sum_assignment
from torch import nn
from torch_geometric.nn import TransformerConv
from torch_geometric.utils import to_dense_batch

from coid.data.types import FEATURE_DIM, DataError, Matches, Pair
from coid.graph import build_graph
from coid.models.dense import DenseGraphs, dense_conv, dense_graphs

INDICATOR_CHUNK = 32  # eval-mode indicator rows come in fixed chunks so padding never changes U


@dataclass
class DmgmConfig:
    """Everything that changes DMGM's output; stored in every checkpoint."""

    in_dim: int = FEATURE_DIM
    hidden: int = 256  # per head
    heads: int = 4
    layers: int = 2  # L
    dropout: float = 0.5  # after each attentional layer
    r: int = 128  # indicator width (authors' code)
    psi2_layers: int = 2
    steps: int = 10  # K; 0 = no consensus
    phi_dropout: float = 0.2
    gnss: bool = True  # the G term; False is the paper's "w/o GPS"
    gnss_eps: float = 0.1  # metres: guards G against zero distance
    gnss_in_consensus: bool = False  # add G before the consensus steps instead of after
    plane: str = "bev"  # Delaunay plane
    edge_attr: str = "sqdist"  # A_ij = |v_i - v_j|^2
    theta: float = 0.11  # row-std threshold (authors' code); refit on calibration data
    indicator_seed: int = 0  # eval-mode U, so inference is deterministic

    @classmethod
    def from_dict(cls, d: dict) -> DmgmConfig:
        known = {f.name for f in fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"unknown DMGM config keys {sorted(unknown)}")
        return cls(**d)

    def to_dict(self) -> dict:
        return asdict(self)


# --- data -----------------------------------------------------------------------------------
@dataclass
class PairItem:
    """One pair as tensors: graph a (n nodes) and graph b (m nodes)."""

    x_a: torch.Tensor  # [n, d]
    ei_a: torch.Tensor  # [2, E]
    ea_a: torch.Tensor  # [E, 1]
    x_b: torch.Tensor
    ei_b: torch.Tensor
    ea_b: torch.Tensor
    p_a: torch.Tensor | None  # [n, 3] world positions
    p_b: torch.Tensor | None
    y: torch.Tensor | None  # [n, m] ground truth Y*


def pair_item(pair: Pair, cfg: DmgmConfig, need_world: bool | None = None) -> PairItem:
    """Tensors of one pair: features, Delaunay graphs, world positions, ground truth if known."""
    need_world = cfg.gnss if need_world is None else need_world

    def graph(obs):
        ei, ea = build_graph(obs, cfg.plane, cfg.edge_attr)
        return (torch.as_tensor(np.asarray(obs.features, np.float32)),
                torch.as_tensor(ei), torch.as_tensor(ea))

    def world(obs):
        if not need_world:
            return None
        if obs.pos_world is None:
            raise DataError("DMGM with its GNSS term needs world positions (a GNSS pose) on both "
                            "sides; use dmgm-nognss without them")
        return torch.as_tensor(np.asarray(obs.pos_world, np.float32))

    y = None
    if pair.a.object_id is not None and pair.b.object_id is not None:
        y = torch.as_tensor(pair.gt_matrix())
    return PairItem(*graph(pair.a), *graph(pair.b), world(pair.a), world(pair.b), y)


@dataclass
class Batch:
    """B pairs: flat PyG graphs (all a's, then all b's) and the dense masks of S."""

    x: torch.Tensor  # [N_a + N_b, d]
    edge_index: torch.Tensor  # [2, E]
    edge_attr: torch.Tensor  # [E, 1]
    batch: torch.Tensor  # [N_a + N_b] graph index: pair k's a is k, its b is B + k
    n_a: int  # N_a, flat nodes of the a side
    mask_a: torch.Tensor  # [B, n_max] valid rows
    mask_b: torch.Tensor  # [B, m_max] valid columns
    p_a: torch.Tensor | None  # [B, n_max, 3]
    p_b: torch.Tensor | None  # [B, m_max, 3]
    y: torch.Tensor | None  # [B, n_max, m_max]
    sizes: list[tuple[int, int]]
    dense: DenseGraphs | None = None  # all graphs dense, built on first use

    @property
    def size(self) -> int:
        return len(self.sizes)


def collate(items: list[PairItem]) -> Batch:
    """One padded batch of pairs of unequal sizes."""
    B = len(items)
    graphs = [(it.x_a, it.ei_a, it.ea_a) for it in items] + [(it.x_b, it.ei_b, it.ea_b)
                                                             for it in items]
    xs, eis, eas, bs, off = [], [], [], [], 0
    for g, (x, ei, ea) in enumerate(graphs):
        xs.append(x)
        eis.append(ei + off)
        eas.append(ea)
        bs.append(torch.full((len(x),), g, dtype=torch.long))
        off += len(x)
    sizes = [(len(it.x_a), len(it.x_b)) for it in items]
    n_max = max([s[0] for s in sizes] + [1])
    m_max = max([s[1] for s in sizes] + [1])
    mask_a = torch.arange(n_max)[None] < torch.tensor([s[0] for s in sizes])[:, None]
    mask_b = torch.arange(m_max)[None] < torch.tensor([s[1] for s in sizes])[:, None]

    def pad(ts, rows, cols=None):
        shape = (B, rows) + ((cols,) if cols is not None else tuple(ts[0].shape[1:]))
        out = torch.zeros(shape)
        for k, t in enumerate(ts):
            out[k, :t.shape[0], :t.shape[1]] = t
        return out

    p_a = p_b = y = None
    if all(it.p_a is not None and it.p_b is not None for it in items):
        p_a, p_b = pad([it.p_a for it in items], n_max), pad([it.p_b for it in items], m_max)
    if all(it.y is not None for it in items):
        y = pad([it.y for it in items], n_max, m_max)
    return Batch(torch.cat(xs), torch.cat(eis, 1), torch.cat(eas), torch.cat(bs),
                 sum(s[0] for s in sizes), mask_a, mask_b, p_a, p_b, y, sizes)


# --- network --------------------------------------------------------------------------------
class AttentionalGNN(nn.Module):
    """Ψ(X, A): TransformerConv layers with edge attributes; concat inner heads, mean the last."""

    def __init__(self, in_dim: int, hidden: int, heads: int, layers: int, dropout: float):
        super().__init__()
        self.dropout = dropout
        self.convs = nn.ModuleList()
        for l in range(layers):  # noqa: E741
            last = l == layers - 1
            self.convs.append(TransformerConv(in_dim if l == 0 else hidden * heads, hidden,
                                              heads=heads, concat=not last, edge_dim=1,
                                              root_weight=True))

    def forward(self, x, edge_index, edge_attr):
        """[N, d] -> [N, hidden]."""
        for l, conv in enumerate(self.convs):  # noqa: E741
            x = conv(x, edge_index, edge_attr)
            if l < len(self.convs) - 1:
                x = F.relu(x)
            x = F.dropout(x, self.dropout, self.training)  # "each layer followed by dropout"
        return x

    def forward_dense(self, x: torch.Tensor, g: DenseGraphs) -> torch.Tensor:
        """The same, attention evaluated on dense blocks: [N, d] -> [N, hidden]."""
        for l, conv in enumerate(self.convs):  # noqa: E741
            x = dense_conv(conv, x, g)
            if l < len(self.convs) - 1:
                x = F.relu(x)
            x = F.dropout(x, self.dropout, self.training)
        return x


def masked_softmax(s: torch.Tensor, mask_b: torch.Tensor) -> torch.Tensor:
    """Row SoftMax of [B, n, m] over the valid columns; invalid columns get exactly 0."""
    m = mask_b[:, None, :]
    s = s.masked_fill(~m, torch.finfo(s.dtype).min)
    return torch.softmax(s, dim=-1) * m


class DMGM(nn.Module):
    """The network: embeddings, similarity, consensus, GNSS term, SoftMax correspondence.

    ``dense`` evaluates the same TransformerConv layers on dense per-graph blocks
    (``coid.models.dense``), equal up to float rounding and several times faster on CoID-sized
    graphs; False runs PyG's message passing.
    """

    def __init__(self, cfg: DmgmConfig | None = None, dense: bool = True):
        super().__init__()
        self.cfg = cfg = cfg or DmgmConfig()
        self.dense = dense
        self.psi = AttentionalGNN(cfg.in_dim, cfg.hidden, cfg.heads, cfg.layers, cfg.dropout)
        if cfg.steps > 0:
            self.psi2 = AttentionalGNN(cfg.r, cfg.r, 1, cfg.psi2_layers, 0.0)
            self.phi = nn.Sequential(nn.Linear(cfg.r, cfg.r), nn.ReLU(),
                                     nn.Dropout(cfg.phi_dropout), nn.Linear(cfg.r, 1))
        self._u_table: dict[int, torch.Tensor] = {}

    # S = H H'ᵀ (Eq. 5)
    def dense_graphs(self, b: Batch) -> DenseGraphs:
        """All 2B graphs of the batch (a's, then b's) as dense blocks, built once per batch."""
        if b.dense is None:
            b.dense = dense_graphs(b.edge_index, b.edge_attr, b.batch, 2 * b.size)
        return b.dense

    def gnn(self, net: AttentionalGNN, x: torch.Tensor, b: Batch) -> torch.Tensor:
        """Ψ or Ψ₂ on the flat nodes of the batch, [N, d] -> [N, c]."""
        if self.dense:
            return net.forward_dense(x, self.dense_graphs(b))
        return net(x, b.edge_index, b.edge_attr)

    def embed(self, b: Batch) -> tuple[torch.Tensor, torch.Tensor]:
        """(H [B, n_max, c], H' [B, m_max, c]) from the flat batch."""
        h = self.gnn(self.psi, b.x, b)
        B = b.size
        H, _ = to_dense_batch(h[:b.n_a], b.batch[:b.n_a], max_num_nodes=b.mask_a.shape[1],
                              batch_size=B)
        Hp, _ = to_dense_batch(h[b.n_a:], b.batch[b.n_a:] - B, max_num_nodes=b.mask_b.shape[1],
                               batch_size=B)
        return H, Hp

    def similarity(self, b: Batch) -> torch.Tensor:
        H, Hp = self.embed(b)
        return (H @ Hp.transpose(1, 2)) * self.valid(b)

    @staticmethod
    def valid(b: Batch) -> torch.Tensor:
        return (b.mask_a[:, :, None] & b.mask_b[:, None, :]).to(torch.float32)

    def gnss_term(self, b: Batch) -> torch.Tensor:
        """G [B, n, m] = 1 / max(|p_i - p'_j|, eps) (Eq. 9), 0 outside the valid block."""
        if b.p_a is None or b.p_b is None:
            raise ValueError("the GNSS term needs world positions on both sides")
        d = torch.cdist(b.p_a, b.p_b)
        return self.valid(b) / d.clamp_min(self.cfg.gnss_eps)

    # consensus (Eq. 6-7), DGMC's reading
    def indicators(self, step: int, B: int, n: int, device=None) -> torch.Tensor:
        """U [B, n, r]: fresh noise in training; in eval a fixed table whose row i never depends
        on n or B, so that padding and batching leave a pair's result unchanged."""
        r = self.cfg.r
        if self.training:
            return torch.randn(B, n, r, device=device)
        chunks = -(-n // INDICATOR_CHUNK)
        rows = []
        for c in range(chunks):
            key = step * 100_003 + c
            if key not in self._u_table:
                g = torch.Generator().manual_seed(self.cfg.indicator_seed * 1_000_003 + key)
                self._u_table[key] = torch.randn(INDICATOR_CHUNK, r, generator=g)
            rows.append(self._u_table[key])
        return torch.cat(rows)[:n].to(device).expand(B, n, r)

    def consensus_embeddings(self, Y: torch.Tensor, b: Batch, step: int = 0):
        """(o [B, n, r], o' [B, m, r]): o = Ψ₂(U, A), o' = Ψ₂(Yᵀ U, A')."""
        B, n, _ = Y.shape
        U = self.indicators(step, B, n, Y.device) * b.mask_a[:, :, None]
        Ut = Y.transpose(1, 2) @ U
        # both sides in one pass over the flat batch (graphs never exchange messages)
        o_flat = self.gnn(self.psi2, torch.cat([U[b.mask_a], Ut[b.mask_b]]), b)
        o, _ = to_dense_batch(o_flat[:b.n_a], b.batch[:b.n_a], max_num_nodes=n, batch_size=B)
        op, _ = to_dense_batch(o_flat[b.n_a:], b.batch[b.n_a:] - B,
                               max_num_nodes=b.mask_b.shape[1], batch_size=B)
        return o, op

    def consensus_difference(self, Y: torch.Tensor, b: Batch, step: int = 0) -> torch.Tensor:
        """D [B, n, m, r]: d_ij = o_i - o'_j."""
        o, op = self.consensus_embeddings(Y, b, step)
        return o[:, :, None, :] - op[:, None, :, :]

    def phi_of_difference(self, o: torch.Tensor, op: torch.Tensor) -> torch.Tensor:
        """φ(d_ij) [B, n, m] without the [B·n·m, r] x [r, r] product: φ's first layer is linear,
        so W₁ d_ij + b₁ = W₁ o_i - W₁ o'_j + b₁ (the same numbers, r times fewer flops)."""
        lin1, relu, drop, lin2 = self.phi
        h = relu(F.linear(o, lin1.weight, lin1.bias)[:, :, None, :]
                 - F.linear(op, lin1.weight)[:, None, :, :])
        return lin2(drop(h)).squeeze(-1)

    def forward(self, b: Batch, steps: int | None = None) -> dict[str, torch.Tensor]:
        """{"S0": H H'ᵀ, "S": final scores, "Y": row SoftMax} each [B, n_max, m_max]."""
        cfg = self.cfg
        K = cfg.steps if steps is None else steps
        valid = self.valid(b)
        S0 = self.similarity(b)
        S = S0
        G = self.gnss_term(b) if cfg.gnss else None
        if G is not None and cfg.gnss_in_consensus:
            S = S + G
        for k in range(K):
            o, op = self.consensus_embeddings(masked_softmax(S, b.mask_b), b, k)
            S = S + self.phi_of_difference(o, op) * valid
        if G is not None and not cfg.gnss_in_consensus:
            S = S + G
        return {"S0": S0, "S": S, "Y": masked_softmax(S, b.mask_b) * b.mask_a[:, :, None]}


# --- loss -----------------------------------------------------------------------------------
def loss_mse(Y: torch.Tensor, b: Batch) -> torch.Tensor:
    """Eq. 11: mean over each pair's n·n' entries of (Y - Y*)², averaged over pairs."""
    valid = DMGM.valid(b)
    per_pair = (((Y - b.y) ** 2) * valid).sum((1, 2)) / valid.sum((1, 2)).clamp_min(1)
    return per_pair.mean()


def loss_nll(Y: torch.Tensor, b: Batch) -> torch.Tensor:
    """DGMC's loss: -log Y_ij over the ground-truth pairs."""
    n = b.y.sum().clamp_min(1)
    return -(torch.log(Y.clamp_min(1e-12)) * b.y).sum() / n


LOSSES = {"mse": loss_mse, "nll": loss_nll}


# --- decision -------------------------------------------------------------------------------
def row_std(Y: np.ndarray) -> np.ndarray:
    """[n] population standard deviation of each SoftMax row (over the valid columns)."""
    return Y.std(axis=1) if Y.shape[1] else np.zeros(len(Y))


def decide(Y: np.ndarray, theta: float) -> Matches:
    """Non-covisible removal (row std ≥ θ keeps the row), then Hungarian on the kept rows.

    Y is one pair's [n, m] SoftMax correspondence; confidence is Y_ij of each match.
    """
    n, m = Y.shape
    s = row_std(Y)
    keep = np.flatnonzero(s >= theta) if m else np.zeros(0, np.int64)
    extra = {"row_std": s, "kept_rows": keep}
    if len(keep) == 0:
        return Matches(np.zeros((0, 2), np.int64), np.zeros(0), Y, extra)
    r, c = linear_sum_assignment(-Y[keep].astype(np.float64))
    pairs = np.stack([keep[r], c], 1).astype(np.int64)
    return Matches(pairs, Y[pairs[:, 0], pairs[:, 1]].astype(np.float64), Y, extra)


def unpad(out: torch.Tensor, b: Batch) -> list[np.ndarray]:
    """Per-pair [n, m] numpy blocks of a dense [B, n_max, m_max] output."""
    arr = out.detach().float().cpu().numpy()
    return [arr[k, :n, :m] for k, (n, m) in enumerate(b.sizes)]
