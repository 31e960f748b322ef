"""DGMC: deep graph matching consensus (Fey et al., ICLR 2020), the paper's second baseline.

For a pair of graphs G (n objects) and G' (n' objects), as DGMC's dense (k = -1) variant:

- ψ₁: SplineCNN over the Delaunay graph with Cartesian pseudo-coordinates -> H, H';
- S⁰ = H H'ᵀ, Y⁰ = row SoftMax(S⁰);
- K consensus steps (``consensus.py``): indicators U ~ N(0, 1)^{n×r} on G, o = ψ₂(U),
  o' = ψ₂(Yᵀ U), S ← S + φ(o_i − o'_j), with ψ₂ a SplineCNN that concatenates its layers and
  φ = Lin-ReLU-Lin; Y = row SoftMax(S);
- loss = NLL of the true pairs under Y⁰ plus NLL under Y (DGMC's ``loss(S_0) + loss(S_L)``);
- no GNSS and no covisibility handling: Hungarian on every row, with a confidence τ on the kept
  Y_ij as the one threshold fit on calibration runs (τ = 0 keeps every assignment).

DGMC draws fresh indicators at test time too; here eval uses a fixed table (as DMGM's), so that
inference is deterministic and independent of batching.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from coid.data.types import FEATURE_DIM
from coid.models.common import Batch, ModelConfig, correspondence
from coid.models.consensus import ConsensusMixin
from coid.models.spline import SplineCNN


@dataclass
class DgmcConfig(ModelConfig):
    """Everything that changes DGMC's output; stored in every checkpoint."""

    threshold_key = "tau"

    in_dim: int = FEATURE_DIM
    hidden: int = 64  # ψ₁'s width
    layers: int = 2
    kernel_size: int = 5
    dropout: float = 0.5  # before ψ₁'s final linear layer
    r: int = 32  # indicator width (DGMC's PascalVOC setting)
    psi2_layers: int = 2
    steps: int = 10  # K
    plane: str = "bev"
    edge_attr: str = "cartesian"
    tau: float = 0.0  # minimum Y_ij of a kept match; refit on calibration data
    indicator_seed: int = 0  # eval-mode U


class DGMC(ConsensusMixin, nn.Module):
    """ψ₁, S⁰ = H H'ᵀ, K consensus steps with ψ₂ and φ, row SoftMax."""

    Config = DgmcConfig
    loss_keys = ("Y0", "Y")

    def __init__(self, cfg: DgmcConfig | None = None):
        super().__init__()
        self.cfg = cfg = cfg or DgmcConfig()
        self.psi1 = SplineCNN(cfg.in_dim, cfg.hidden, 2, cfg.layers, cfg.kernel_size,
                              cat=False, dropout=cfg.dropout)
        self.psi2 = SplineCNN(cfg.r, cfg.r, 2, cfg.psi2_layers, cfg.kernel_size, cat=True)
        self.phi = nn.Sequential(nn.Linear(cfg.r, cfg.r), nn.ReLU(), nn.Linear(cfg.r, 1))
        self._u_table: dict[int, torch.Tensor] = {}

    def forward(self, b: Batch, steps: int | None = None) -> dict[str, torch.Tensor]:
        """{"S0", "Y0", "S", "Y"} each [B, n_max, m_max]."""
        H, Hp = b.dense_sides(self.psi1(b.x, b.edge_index, b.edge_attr))
        S0 = (H @ Hp.transpose(1, 2)) * b.valid()
        S = self.refine(S0, b, self.cfg.steps if steps is None else steps)
        return {"S0": S0, "Y0": correspondence(S0, b), "S": S, "Y": correspondence(S, b)}
