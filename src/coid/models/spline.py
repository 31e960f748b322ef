"""Spline-kernel graph convolution (SplineCNN, Fey et al., CVPR 2018) in plain PyTorch.

x'_i = 1/|N(i)| Σ_{j∈N(i)} x_j · h_Θ(u_ij) + W_root x_i + b, where the kernel h_Θ(u) is a
degree-1 open B-spline over the pseudo-coordinates u ∈ [0, 1]^D with k knots a dimension:
K = k^D weight matrices Θ_κ ∈ R^{in×out}, and h_Θ(u) = Σ_s B_s(u) Θ_{κ_s(u)} over the 2^D knot
corners around u (products of the 1-D hat functions 1 − frac and frac).

``SplineConv`` is PyG's where pyg-lib's spline ops import, else ``BSplineConv`` below, which keeps
PyG's parameter and buffer names and shapes (weight [K, in, out], lin.weight [out, in], bias
[out], kernel_size, is_open_spline), so a state dict loads into either.
"""

from __future__ import annotations

import math
import warnings

import torch
import torch.nn.functional as F
from torch import nn

try:
    import torch_geometric.typing as _pyg_typing

    HAVE_PYG_SPLINE = bool(getattr(_pyg_typing, "WITH_SPLINE", False))
except ImportError:  # pragma: no cover - torch_geometric is a dependency of the nn extra
    HAVE_PYG_SPLINE = False


def spline_basis(pseudo: torch.Tensor, kernel_size: torch.Tensor, is_open_spline: torch.Tensor,
                 degree: int = 1) -> tuple[torch.Tensor, torch.Tensor]:
    """(basis [E, 2^D], weight_index [E, 2^D]) of degree-1 B-splines, as pyg-lib's op.

    Per dimension d, v = u_d (k_d − 1) for an open spline (u_d k_d for a closed one); the two
    knots around v are ⌊v⌋ and ⌊v⌋ + 1 (mod k_d, so u = 1 of an open spline wraps to knot 0 with
    basis 0), with the hat weights 1 − frac(v) and frac(v). Corner s takes knot offset
    (s >> d) & 1 in dimension d; dimension 0 is the fastest-varying digit of the kernel index.
    """
    if degree != 1:
        raise NotImplementedError("only degree-1 B-splines are implemented")
    E, D = pseudo.shape
    ks = kernel_size.to(pseudo.device).long()
    v = pseudo * (ks - is_open_spline.to(pseudo.device).long()).to(pseudo.dtype)
    lo = v.floor()
    frac = v - lo
    corners = torch.arange(2 ** D, device=pseudo.device)
    bits = (corners[:, None] >> torch.arange(D, device=pseudo.device)[None]) & 1  # [S, D]
    basis = torch.where(bits.bool()[None], frac[:, None, :], 1 - frac[:, None, :]).prod(-1)
    knot = (lo.long()[:, None, :] + bits[None]) % ks  # [E, S, D]
    stride = torch.cumprod(torch.cat([ks.new_ones(1), ks[:-1]]), 0)  # [D]
    return basis, (knot * stride).sum(-1)


def spline_weighting(x: torch.Tensor, weight: torch.Tensor, basis: torch.Tensor,
                     weight_index: torch.Tensor) -> torch.Tensor:
    """[E, out] messages Σ_s basis[e, s] · x[e] Θ_{weight_index[e, s]}, x [E, in]."""
    K, cin, cout = weight.shape
    # x Θ_κ for every κ at once ([E, K, out]) is cheaper than gathering [E, S, in, out] kernels
    xw = (x @ weight.permute(1, 0, 2).reshape(cin, K * cout)).view(-1, K, cout)
    picked = xw.gather(1, weight_index[:, :, None].expand(-1, -1, cout))  # [E, S, out]
    return (basis[:, :, None] * picked).sum(1)


class BSplineConv(nn.Module):
    """PyG ``SplineConv`` (degree 1, mean aggregation, flow source → target) in PyTorch alone.

    Args:
        in_channels, out_channels: feature sizes.
        dim: D, the pseudo-coordinate dimension.
        kernel_size: k, knots per dimension (K = k^D kernels).
        is_open_spline: open (the default) or closed B-splines, in every dimension.
    """

    def __init__(self, in_channels: int, out_channels: int, dim: int, kernel_size: int,
                 is_open_spline: bool = True, degree: int = 1, root_weight: bool = True,
                 bias: bool = True):
        super().__init__()
        if degree != 1:
            raise NotImplementedError("only degree-1 B-splines are implemented")
        self.in_channels, self.out_channels, self.dim, self.degree = (in_channels, out_channels,
                                                                      dim, degree)
        self.register_buffer("kernel_size", torch.full((dim,), kernel_size, dtype=torch.long))
        self.register_buffer("is_open_spline",
                             torch.full((dim,), int(is_open_spline), dtype=torch.uint8))
        K = kernel_size ** dim
        self.weight = nn.Parameter(torch.empty(K, in_channels, out_channels))
        self.lin = nn.Linear(in_channels, out_channels, bias=False) if root_weight else None
        self.bias = nn.Parameter(torch.empty(out_channels)) if bias else None
        self.reset_parameters()

    def reset_parameters(self) -> None:
        # PyG's initialisation: U(±1/√(K·in)) for Θ, U(±1/√in) for the root weight, zero bias
        bound = 1.0 / math.sqrt(self.weight.shape[0] * self.weight.shape[1])
        nn.init.uniform_(self.weight, -bound, bound)
        if self.lin is not None:
            nn.init.uniform_(self.lin.weight, -1 / math.sqrt(self.in_channels),
                             1 / math.sqrt(self.in_channels))
        if self.bias is not None:
            nn.init.zeros_(self.bias)

    def forward(self, x: torch.Tensor, edge_index: torch.Tensor, edge_attr: torch.Tensor):
        """x [N, in], edge_index [2, E] (row j → i), edge_attr [E, D] in [0, 1] -> [N, out]."""
        src, dst = edge_index
        basis, wi = spline_basis(edge_attr, self.kernel_size, self.is_open_spline, self.degree)
        # spline_weighting(x[src], ...) with x Θ_κ taken once a node rather than once an edge
        K, cin, cout = self.weight.shape
        xw = (x @ self.weight.permute(1, 0, 2).reshape(cin, K * cout)).view(-1, K, cout)
        picked = xw[src].gather(1, wi[:, :, None].expand(-1, -1, cout))  # [E, S, out]
        msg = (basis[:, :, None] * picked).sum(1)
        out = x.new_zeros(len(x), self.out_channels).index_add_(0, dst, msg)
        deg = torch.bincount(dst, minlength=len(x)).clamp_min(1).to(x.dtype)
        out = out / deg[:, None]  # mean over the neighbours; a node without any gets 0
        if self.lin is not None:
            out = out + self.lin(x)
        if self.bias is not None:
            out = out + self.bias
        return out


if HAVE_PYG_SPLINE:  # pragma: no cover - pyg-lib does not install on this project's machines
    from torch_geometric.nn import SplineConv as _PygSplineConv

    class SplineConv(_PygSplineConv):
        """PyG's SplineConv, without its per-call warning about the CPU kernels."""

        def forward(self, x, edge_index, edge_attr):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                return super().forward(x, edge_index, edge_attr)
else:
    SplineConv = BSplineConv


class SplineCNN(nn.Module):
    """DGMC's ``SplineCNN``: L spline convolutions with ReLU, then dropout and a linear layer.

    ``cat`` concatenates the input and every layer's output before the final layer (DGMC's Ψ₂);
    ``encode`` and ``head`` split the forward pass at the dropout, so that Monte-Carlo dropout
    can resample the head alone.
    """

    def __init__(self, in_channels: int, out_channels: int, dim: int, layers: int,
                 kernel_size: int = 5, cat: bool = False, dropout: float = 0.0):
        super().__init__()
        self.cat, self.dropout = cat, dropout
        self.convs = nn.ModuleList()
        c = in_channels
        for _ in range(layers):
            self.convs.append(SplineConv(c, out_channels, dim, kernel_size))
            c = out_channels
        self.final = nn.Linear(in_channels + layers * out_channels if cat else out_channels,
                               out_channels)

    def encode(self, x, edge_index, edge_attr) -> torch.Tensor:
        """[N, in] -> [N, c] features before the dropout."""
        xs = [x]
        for conv in self.convs:
            xs.append(F.relu(conv(xs[-1], edge_index, edge_attr)))
        return torch.cat(xs, -1) if self.cat else xs[-1]

    def head(self, z: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        """Dropout (a given keep-mask scaled by 1/(1-p), or the module's) and the final layer."""
        if mask is not None:
            z = z * mask / (1 - self.dropout)
        else:
            z = F.dropout(z, self.dropout, self.training)
        return self.final(z)

    def forward(self, x, edge_index, edge_attr) -> torch.Tensor:
        return self.head(self.encode(x, edge_index, edge_attr))
