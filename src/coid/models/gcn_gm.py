"""GCN-GM: the paper's first baseline, graph matching with a spline-kernel GNN (SplineCNN).

For a pair of graphs G (n objects) and G' (n' objects):

- Ψ: SplineCNN over the Delaunay graph, pseudo-coordinates u_ij the normalised Cartesian offset
  of the edge in the bird's-eye plane (``graph.cartesian_pseudo``), L layers, then dropout and a
  linear layer, shared by both graphs;
- S = H H'ᵀ, Y = row SoftMax over the valid columns;
- no covisibility handling: every row is assigned by Hungarian; the only threshold the method
  can have is a confidence τ on the assigned Y_ij (τ = 0 keeps every assignment), fit on
  calibration runs like every other threshold.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from coid.data.types import FEATURE_DIM
from coid.models.common import Batch, ModelConfig, correspondence
from coid.models.spline import SplineCNN


@dataclass
class GcnGmConfig(ModelConfig):
    """Everything that changes GCN-GM's output; stored in every checkpoint."""

    threshold_key = "tau"

    in_dim: int = FEATURE_DIM
    hidden: int = 64  # width of Ψ's layers and of H
    layers: int = 2
    kernel_size: int = 5  # knots per pseudo-coordinate dimension (SplineCNN's default)
    dropout: float = 0.5  # before Ψ's final linear layer
    plane: str = "bev"
    edge_attr: str = "cartesian"  # u_ij ∈ [0, 1]²
    tau: float = 0.0  # minimum Y_ij of a kept match; refit on calibration data


class GcnGm(nn.Module):
    """Ψ, S = H H'ᵀ, row SoftMax."""

    Config = GcnGmConfig
    loss_keys = ("Y",)

    def __init__(self, cfg: GcnGmConfig | None = None):
        super().__init__()
        self.cfg = cfg = cfg or GcnGmConfig()
        self.psi = SplineCNN(cfg.in_dim, cfg.hidden, 2, cfg.layers, cfg.kernel_size,
                             cat=False, dropout=cfg.dropout)

    def forward(self, b: Batch) -> dict[str, torch.Tensor]:
        """{"S": H H'ᵀ, "Y": row SoftMax} each [B, n_max, m_max]."""
        H, Hp = b.dense_sides(self.psi(b.x, b.edge_index, b.edge_attr))
        S = (H @ Hp.transpose(1, 2)) * b.valid()
        return {"S": S, "Y": correspondence(S, b)}
