"""DMGM: masked deep graph matching for correspondence identification (paper §III).

Symbols follow the paper. For a pair of graphs G (n objects) and G' (n' objects):

- Ψ: attentional GNN, L PyG ``TransformerConv`` layers with the edge attribute A_ij (Eq. 3-4; the
  root weight is W_x); heads concatenated after inner layers, averaged after the last;
- S = H H'ᵀ (Eq. 5);
- consensus (Eq. 6-7) as DGMC defines it: random indicators U ∈ R^{n×r} on G,
  o = Ψ₂(U, A), o' = Ψ₂(softmax(S)ᵀ U, A'), d_ij = o_i − o'_j, S_ij ← S_ij + φ(d_ij), K steps;
- GNSS location consistency G_ij = 1 / max(‖p_i − p'_j‖, eps) on world positions (Eq. 8), added
  after the consensus steps (Eq. 9) or, as an option, before them;
- Y = row-wise SoftMax(S) over the valid columns (Eq. 10);
- non-covisible removal by the row std of Y and the Hungarian assignment are the matcher's
  (``coid.matchers.dmgm``: the paper's order or the authors').

The authors' code builds Ψ₁, Ψ₂ and φ differently from the text; each difference is a config key
whose default is the value coid's checkpoints were trained with (``attn_dropout``,
``final_linear``, ``psi2_heads``, ``psi2_dropout``, ``phi_out_dropout``; the authors' values are
in ``configs/dmgm-authors.yaml``). The model card tabulates them.

Pairs are batched (``common.py``): both graphs of every pair run through Ψ as one flat PyG
batch, then S, U, D, Y are dense [B, n_max, n'_max] tensors with masks, so a pair's result never
depends on its batch. The consensus steps are DGMC's (``consensus.py``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch
import torch.nn.functional as F
from torch import nn
from torch_geometric.nn import TransformerConv

from coid.data.types import FEATURE_DIM
from coid.models.common import Batch, ModelConfig, correspondence
from coid.models.consensus import ConsensusMixin
from coid.models.dense import DenseGraphs, dense_conv, dense_graphs
from coid.models.padded import PaddedPairs, indicator_table, infer_pairs


@dataclass
class DmgmConfig(ModelConfig):
    """Everything that changes DMGM's output; stored in every checkpoint."""

    in_dim: int = FEATURE_DIM
    hidden: int = 256  # per head
    heads: int = 4
    layers: int = 2  # L
    dropout: float = 0.5  # features: after each layer, or once before the final Linear
    attn_dropout: float = 0.0  # on the attention coefficients of every conv (authors: 0.5)
    final_linear: bool = False  # ReLU after every conv, dropout, then a Linear (authors: true)
    r: int = 128  # indicator width (authors' code)
    psi2_layers: int = 2
    psi2_heads: int = 1  # authors: 4, concatenated then averaged as Ψ₁'s
    psi2_dropout: float = 0.0  # Ψ₂'s feature dropout (authors: 0.5, as Ψ₁'s)
    steps: int = 10  # K; 0 = no consensus
    phi_dropout: float = 0.2
    phi_out_dropout: float = 0.0  # after φ's output layer too (authors: 0.2)
    gnss: bool = True  # the G term; False is the paper's "w/o GPS"
    gnss_eps: float = 0.1  # metres: guards G against zero distance
    gnss_in_consensus: bool = False  # add G before the consensus steps instead of after
    plane: str = "bev"  # Delaunay plane; "xy" is the authors' camera x-y
    # distance over the graph's longest edge; the paper's "sqdist" diverges on CAD
    edge_attr: str = "dist_norm"
    theta: float = 0.11  # row-std threshold (authors' code); refit on calibration data
    indicator_seed: int = 0  # eval-mode U, so inference is deterministic (authors: fresh draws)

    # what a checkpoint that lacks a key was trained with, where that differs from the default
    before: ClassVar[dict] = {"edge_attr": "sqdist"}


# --- network --------------------------------------------------------------------------------
class AttentionalGNN(nn.Module):
    """Ψ(X, A): TransformerConv layers with edge attributes; concat inner heads, mean the last.

    ``final_linear`` False: ReLU between layers, feature dropout after each (the text's "each
    layer followed by dropout"). True, as the authors' code: ReLU after every layer, the last
    included, feature dropout once, then a Linear hidden -> hidden. ``attn_dropout`` drops
    attention coefficients inside every conv (training only).
    """

    def __init__(self, in_dim: int, hidden: int, heads: int, layers: int, dropout: float,
                 attn_dropout: float = 0.0, final_linear: bool = False):
        super().__init__()
        self.dropout = dropout
        self.final_linear = final_linear
        self.convs = nn.ModuleList()
        for l in range(layers):  # noqa: E741
            last = l == layers - 1
            self.convs.append(TransformerConv(in_dim if l == 0 else hidden * heads, hidden,
                                              heads=heads, concat=not last, edge_dim=1,
                                              root_weight=True, dropout=attn_dropout))
        if final_linear:
            self.final = nn.Linear(hidden, hidden)

    def forward(self, x, edge_index, edge_attr):
        """[N, d] -> [N, hidden]."""
        return self._run(x, lambda conv, h: conv(h, edge_index, edge_attr))

    def forward_dense(self, x: torch.Tensor, g: DenseGraphs) -> torch.Tensor:
        """The same, attention evaluated on dense blocks: [N, d] -> [N, hidden]."""
        return self._run(x, lambda conv, h: dense_conv(conv, h, g))

    def _run(self, x: torch.Tensor, conv_step) -> torch.Tensor:
        for l, conv in enumerate(self.convs):  # noqa: E741
            x = conv_step(conv, x)
            if self.final_linear or l < len(self.convs) - 1:
                x = F.relu(x)
            if not self.final_linear:
                x = F.dropout(x, self.dropout, self.training)
        if self.final_linear:
            x = self.final(F.dropout(x, self.dropout, self.training))
        return x


class DMGM(ConsensusMixin, nn.Module):
    """The network: embeddings, similarity, consensus, GNSS term, SoftMax correspondence.

    ``dense`` evaluates the same TransformerConv layers on dense per-graph blocks
    (``coid.models.dense``): equal up to float rounding and faster on CoID-sized graphs; False
    runs PyG's message passing.
    """

    Config = DmgmConfig
    loss_keys = ("Y",)  # outputs the training loss is taken on

    def __init__(self, cfg: DmgmConfig | None = None, dense: bool = True):
        super().__init__()
        self.cfg = cfg = cfg or DmgmConfig()
        self.dense = dense
        self.psi = AttentionalGNN(cfg.in_dim, cfg.hidden, cfg.heads, cfg.layers, cfg.dropout,
                                  cfg.attn_dropout, cfg.final_linear)
        if cfg.steps > 0:
            self.psi2 = AttentionalGNN(cfg.r, cfg.r, cfg.psi2_heads, cfg.psi2_layers,
                                       cfg.psi2_dropout, cfg.attn_dropout, cfg.final_linear)
            phi = [nn.Linear(cfg.r, cfg.r), nn.ReLU(), nn.Dropout(cfg.phi_dropout),
                   nn.Linear(cfg.r, 1)]
            if cfg.phi_out_dropout:  # a module only where used, so old state dicts still load
                phi.append(nn.Dropout(cfg.phi_out_dropout))
            self.phi = nn.Sequential(*phi)
        self._u_table: dict[int, torch.Tensor] = {}
        self._u_padded: dict[int, torch.Tensor] = {}  # K -> U [K, rows, r], padded.infer's

    # S = H H'ᵀ (Eq. 5)
    def gnn(self, net: AttentionalGNN, x: torch.Tensor, b: Batch) -> torch.Tensor:
        """Ψ or Ψ₂ on the flat nodes of the batch, [N, d] -> [N, c]."""
        if not self.dense:
            return net(x, b.edge_index, b.edge_attr)
        if b.dense is None:
            b.dense = dense_graphs(b.edge_index, b.edge_attr, b.batch, 2 * b.size)
        return net.forward_dense(x, b.dense)

    def padded_indicators(self, steps: int, n: int) -> torch.Tensor:
        """U [K, ≥n, r] of the K eval-mode steps: a table built once per K and grown by whole
        chunks (``padded.indicator_table``), itself, not a slice, so that what is derived from
        it stays cached past an inference block."""
        U = self._u_padded.get(steps)
        if U is None or U.shape[1] < n:
            U = self._u_padded[steps] = indicator_table(self, steps, n)
        return U

    def infer(self, pp: PaddedPairs, steps: int | None = None, precision: str = "fp32"):
        """Y [B, n, m] of padded pairs in eval mode: ``forward``'s Y up to float rounding, by
        ``coid.models.padded``'s path (no flat batch)."""
        return infer_pairs(self, pp, steps, precision)

    def psi2_flat(self, x: torch.Tensor, b: Batch) -> torch.Tensor:
        return self.gnn(self.psi2, x, b)

    def embed(self, b: Batch) -> tuple[torch.Tensor, torch.Tensor]:
        """(H [B, n_max, c], H' [B, m_max, c]) from the flat batch."""
        return b.dense_sides(self.gnn(self.psi, b.x, b))

    def similarity(self, b: Batch) -> torch.Tensor:
        H, Hp = self.embed(b)
        return (H @ Hp.transpose(1, 2)) * b.valid()


    def gnss_term(self, b: Batch) -> torch.Tensor:
        """G [B, n, m] = 1 / max(|p_i - p'_j|, eps) (Eq. 8), 0 outside the valid block."""
        if b.p_a is None or b.p_b is None:
            raise ValueError("the GNSS term needs world positions on both sides")
        d = torch.cdist(b.p_a, b.p_b)
        return b.valid() / d.clamp_min(self.cfg.gnss_eps)

    def forward(self, b: Batch, steps: int | None = None) -> dict[str, torch.Tensor]:
        """{"S0": H H'ᵀ, "S": final scores, "Y": row SoftMax} each [B, n_max, m_max]."""
        cfg = self.cfg
        K = cfg.steps if steps is None else steps
        S0 = self.similarity(b)
        S = S0
        G = self.gnss_term(b) if cfg.gnss else None
        if G is not None and cfg.gnss_in_consensus:
            S = S + G
        S = self.refine(S, b, K)  # consensus (Eq. 6-7), DGMC's reading
        if G is not None and not cfg.gnss_in_consensus:
            S = S + G
        return {"S0": S0, "S": S, "Y": correspondence(S, b)}  # Y: the SoftMax of Eq. 10
