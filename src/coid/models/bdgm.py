"""BDGM: Bayesian deep graph matching (Gao et al., RSS 2021), the paper's third baseline.

**Re-implemented from the paper's description**, not from the authors' code (not available to
this project): a deep graph-matching network made Bayesian by Monte-Carlo dropout, whose
correspondence uncertainty removes non-covisible objects. The choices the description leaves
open are ours and are marked below.

For a pair of graphs G (n objects) and G' (n' objects):

- Ψ: a SplineCNN over the Delaunay graph with Cartesian pseudo-coordinates (the same encoder as
  GCN-GM), dropout p before its final layer; S = H H'ᵀ, Y = row SoftMax(S); trained with NLL;
- test time: T dropout samples Y⁽ᵗ⁾ (dropout kept on), the mean correspondence
  Ȳ = 1/T Σ_t Y⁽ᵗ⁾;
- predictive uncertainty of row i (ours: the normalised entropy of Ȳ_i, H(Ȳ_i) / log n', in
  [0, 1]; ``uncertainty: mutual_info`` takes its epistemic part H(Ȳ_i) − 1/T Σ_t H(Y⁽ᵗ⁾_i)
  instead); rows with uncertainty above u_max are removed as non-covisible, u_max fit on
  calibration runs; Hungarian on the remaining rows of Ȳ.

Only the head after the dropout is resampled (the convolutions before it are deterministic), and
the dropout masks come from a fixed table indexed by each node's row in its own graph, so that
inference is deterministic and a pair's result never depends on its batch.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from coid.data.types import FEATURE_DIM
from coid.models.common import Batch, ModelConfig, correspondence
from coid.models.spline import SplineCNN

MASK_CHUNK = 32  # dropout-mask rows come in fixed chunks, as DMGM's indicators


@dataclass
class BdgmConfig(ModelConfig):
    """Everything that changes BDGM's output; stored in every checkpoint."""

    threshold_key = "u_max"

    in_dim: int = FEATURE_DIM
    hidden: int = 64
    layers: int = 2
    kernel_size: int = 5
    dropout: float = 0.3  # MC dropout p (ours)
    samples: int = 20  # T (ours)
    uncertainty: str = "entropy"  # or "mutual_info" (ours)
    plane: str = "bev"
    edge_attr: str = "cartesian"
    u_max: float = 1.0  # rows above it are removed; refit on calibration data
    mask_seed: int = 0  # eval-mode dropout masks


def row_entropy(Y: torch.Tensor) -> torch.Tensor:
    """[..., n] Shannon entropy of each row of [..., n, m] (zeros contribute 0)."""
    return -(Y * torch.log(Y.clamp_min(1e-12))).sum(-1)


class BDGM(nn.Module):
    """Ψ, S = H H'ᵀ, SoftMax; T Monte-Carlo dropout samples in eval, Ȳ and row uncertainty."""

    Config = BdgmConfig
    loss_keys = ("Y",)

    def __init__(self, cfg: BdgmConfig | None = None):
        super().__init__()
        self.cfg = cfg = cfg or BdgmConfig()
        if cfg.uncertainty not in ("entropy", "mutual_info"):
            raise ValueError(f"unknown uncertainty {cfg.uncertainty!r}")
        self.psi = SplineCNN(cfg.in_dim, cfg.hidden, 2, cfg.layers, cfg.kernel_size,
                             cat=False, dropout=cfg.dropout)
        self._masks: dict[tuple[int, int, int], torch.Tensor] = {}

    def dropout_mask(self, t: int, b: Batch, c: int) -> torch.Tensor:
        """[N, c] keep-mask of sample t: node k of a graph on side a (or b) always gets row k of
        that side's table for sample t."""
        pos = b.position_in_graph()
        side = (b.batch >= b.size).long()
        chunks = int(pos.max()) // MASK_CHUNK + 1 if len(pos) else 1
        table = []
        for s in (0, 1):
            rows = []
            for ch in range(chunks):
                key = (t, s, ch)
                if key not in self._masks:
                    g = torch.Generator().manual_seed(
                        self.cfg.mask_seed * 1_000_003 + t * 1009 + s * 101 + ch)
                    keep = torch.full((MASK_CHUNK, c), 1 - self.cfg.dropout)
                    self._masks[key] = torch.bernoulli(keep, generator=g)
                rows.append(self._masks[key])
            table.append(torch.cat(rows))
        return torch.stack(table)[side, pos]

    def forward(self, b: Batch, samples: int | None = None) -> dict[str, torch.Tensor]:
        """Training: one dropout sample, {"S", "Y"}. Eval: T samples, {"Y": Ȳ, "U": [B, n_max]
        row uncertainty}."""
        z = self.psi.encode(b.x, b.edge_index, b.edge_attr)
        valid = b.valid()
        if self.training:
            H, Hp = b.dense_sides(self.psi.head(z))
            S = (H @ Hp.transpose(1, 2)) * valid
            return {"S": S, "Y": correspondence(S, b)}
        T = self.cfg.samples if samples is None else samples
        Ys = []
        for t in range(T):
            H, Hp = b.dense_sides(self.psi.head(z, self.dropout_mask(t, b, z.shape[1])))
            Ys.append(correspondence((H @ Hp.transpose(1, 2)) * valid, b))
        Ys = torch.stack(Ys)  # [T, B, n, m]
        Y = Ys.mean(0)
        U = row_entropy(Y)
        if self.cfg.uncertainty == "mutual_info":
            U = U - row_entropy(Ys).mean(0)
        m = b.mask_b.sum(1).to(Y.dtype)  # n' of each pair
        norm = torch.where(m > 1, torch.log(m.clamp_min(2)), torch.ones_like(m))
        U = torch.where(m[:, None] > 1, U / norm[:, None], torch.zeros_like(U))
        return {"Y": Y, "U": U * b.mask_a}
