"""DGMC's neighbourhood consensus (Fey et al., ICLR 2020), shared by DGMC and DMGM (Eq. 6-7).

Random indicators U ∈ R^{n×r} on G are carried to G' by the soft correspondence, o = Ψ₂(U, A),
o' = Ψ₂(Yᵀ U, A'); where neighbourhoods agree d_ij = o_i − o'_j is small, and φ(d_ij) updates
S_ij, for K steps. A mixin rather than a module so that the owners' parameters keep their names
(``psi2.*``, ``phi.*``) and existing checkpoints load.
"""

from __future__ import annotations

import torch

from coid.models.common import Batch, masked_softmax

INDICATOR_CHUNK = 32  # eval-mode indicator rows come in fixed chunks so padding never changes U


class ConsensusMixin:
    """Needs ``self.psi2`` (a GNN r -> r' called as ψ(x, edge_index, edge_attr)), ``self.phi``
    (R^{r'} -> R), ``self.cfg.r`` and ``self.cfg.indicator_seed``; set ``self._u_table = {}``."""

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
                with torch.inference_mode(False), torch.no_grad():  # cached past an inference block
                    self._u_table[key] = torch.randn(INDICATOR_CHUNK, r, generator=g)
            rows.append(self._u_table[key])
        return torch.cat(rows)[:n].to(device).expand(B, n, r)

    def psi2_flat(self, x: torch.Tensor, b: Batch) -> torch.Tensor:
        """Ψ₂ on the flat nodes of both sides at once, [N, r] -> [N, r'] (graphs exchange no
        messages, so one pass equals one per side)."""
        return self.psi2(x, b.edge_index, b.edge_attr)

    def consensus_embeddings(self, Y: torch.Tensor, b: Batch, step: int = 0):
        """(o [B, n, r'], o' [B, m, r']): o = Ψ₂(U, A), o' = Ψ₂(Yᵀ U, A')."""
        B, n, _ = Y.shape
        U = self.indicators(step, B, n, Y.device) * b.mask_a[:, :, None]
        Ut = Y.transpose(1, 2) @ U
        return b.dense_sides(self.psi2_flat(torch.cat([U[b.mask_a], Ut[b.mask_b]]), b))

    def consensus_difference(self, Y: torch.Tensor, b: Batch, step: int = 0) -> torch.Tensor:
        """D [B, n, m, r']: d_ij = o_i - o'_j."""
        o, op = self.consensus_embeddings(Y, b, step)
        return o[:, :, None, :] - op[:, None, :, :]

    def phi_of_difference(self, o: torch.Tensor, op: torch.Tensor) -> torch.Tensor:
        """φ(d_ij) [B, n, m] without the [B·n·m, r'] x [r', r'] product: φ starts with a linear
        layer, so W₁ d_ij + b₁ = W₁ o_i - W₁ o'_j + b₁ (the same numbers, r' times fewer flops)."""
        lin1, rest = self.phi[0], self.phi[1:]
        h = (torch.nn.functional.linear(o, lin1.weight, lin1.bias)[:, :, None, :]
             - torch.nn.functional.linear(op, lin1.weight)[:, None, :, :])
        return rest(h).squeeze(-1)

    def refine(self, S: torch.Tensor, b: Batch, steps: int) -> torch.Tensor:
        """K consensus steps: S_ij <- S_ij + φ(d_ij) on the valid block."""
        valid = b.valid()
        for k in range(steps):
            o, op = self.consensus_embeddings(masked_softmax(S, b.mask_b), b, k)
            S = S + self.phi_of_difference(o, op) * valid
        return S
