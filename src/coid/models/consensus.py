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
                self._u_table[key] = torch.randn(INDICATOR_CHUNK, r, generator=g)
            rows.append(self._u_table[key])
        return torch.cat(rows)[:n].to(device).expand(B, n, r)

    def psi2_dense(self, u: torch.Tensor, mask: torch.Tensor, b: Batch, side: str):
        """Ψ₂ of dense [B, k, r] node features on side 'a' or 'b'; returns dense [B, k, r']."""
        from torch_geometric.utils import to_dense_batch

        B = b.size
        sl = slice(0, b.n_a) if side == "a" else slice(b.n_a, None)
        lo, hi = (0, b.n_a) if side == "a" else (b.n_a, len(b.x))
        keep = (b.edge_index[0] >= lo) & (b.edge_index[0] < hi)
        o = self.psi2(u[mask], b.edge_index[:, keep] - lo, b.edge_attr[keep])
        batch = b.batch[sl] - (0 if side == "a" else B)
        out, _ = to_dense_batch(o, batch, max_num_nodes=mask.shape[1], batch_size=B)
        return out

    def consensus_difference(self, Y: torch.Tensor, b: Batch, step: int = 0) -> torch.Tensor:
        """D [B, n, m, r']: d_ij = o_i - o'_j, o = Ψ₂(U, A), o' = Ψ₂(Yᵀ U, A')."""
        B, n, _ = Y.shape
        U = self.indicators(step, B, n, Y.device) * b.mask_a[:, :, None]
        Ut = Y.transpose(1, 2) @ U
        o = self.psi2_dense(U, b.mask_a, b, "a")
        op = self.psi2_dense(Ut, b.mask_b, b, "b")
        return o[:, :, None, :] - op[:, None, :, :]

    def refine(self, S: torch.Tensor, b: Batch, steps: int) -> torch.Tensor:
        """K consensus steps: S_ij <- S_ij + φ(d_ij) on the valid block."""
        valid = b.valid()
        for k in range(steps):
            D = self.consensus_difference(masked_softmax(S, b.mask_b), b, k)
            S = S + self.phi(D).squeeze(-1) * valid
        return S
