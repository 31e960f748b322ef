"""What every graph-matching network here shares: configs, padded batching, masks, losses.

A pair's two graphs run through a GNN as one flat PyG batch (all a's, then all b's); scores, Y
and ground truth are dense [B, n_max, m_max] tensors with row and column masks, so a pair's
result never depends on the pairs it is batched with.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import ClassVar

import numpy as np
import torch
from torch_geometric.utils import to_dense_batch

from coid.data.types import DataError, Pair
from coid.graph import build_graph


class ModelConfig:
    """Mixin of the networks' config dataclasses: strict from_dict, plain to_dict.

    ``threshold_key`` names the field that holds the decision threshold, refit on calibration
    data at export (θ for DMGM, a confidence or an uncertainty bound for the baselines).
    """

    threshold_key: ClassVar[str] = "theta"

    @classmethod
    def from_dict(cls, d: dict):
        known = {f.name for f in fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"unknown {cls.__name__} keys {sorted(unknown)}")
        return cls(**d)

    @classmethod
    def from_checkpoint(cls, d: dict):
        """``from_dict`` of a stored config: a key it lacks takes the value the checkpoint was
        trained with (``before``, where the default has changed since), not today's default."""
        return cls.from_dict({**getattr(cls, "before", {}), **d})

    def to_dict(self) -> dict:
        return asdict(self)


# --- data -----------------------------------------------------------------------------------
@dataclass
class PairItem:
    """One pair as tensors: graph a (n nodes) and graph b (m nodes)."""

    x_a: torch.Tensor  # [n, d]
    ei_a: torch.Tensor  # [2, E]
    ea_a: torch.Tensor  # [E, 1], or [E, 2] pseudo-coordinates
    x_b: torch.Tensor
    ei_b: torch.Tensor
    ea_b: torch.Tensor
    p_a: torch.Tensor | None  # [n, 3] world positions
    p_b: torch.Tensor | None
    y: torch.Tensor | None  # [n, m] ground truth Y*


WORLD_NEEDED = ("DMGM with its GNSS term needs world positions (a GNSS pose) on both sides; "
                "use dmgm-nognss without them")


def pair_item(pair: Pair, cfg, need_world: bool | None = None) -> PairItem:
    """Tensors of one pair: features, Delaunay graphs (cfg.plane, cfg.edge_attr), world positions
    where the config uses GNSS (cfg.gnss), ground truth if known."""
    need_world = getattr(cfg, "gnss", False) if need_world is None else need_world

    def graph(obs):
        ei, ea = build_graph(obs, cfg.plane, cfg.edge_attr)
        return (torch.as_tensor(np.asarray(obs.features, np.float32)),
                torch.as_tensor(ei), torch.as_tensor(ea))

    def world(obs):
        if not need_world:
            return None
        if obs.pos_world is None:
            raise DataError(WORLD_NEEDED)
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
    edge_attr: torch.Tensor  # [E, 1] or [E, 2]
    batch: torch.Tensor  # [N_a + N_b] graph index: pair k's a is k, its b is B + k
    n_a: int  # N_a, flat nodes of the a side
    mask_a: torch.Tensor  # [B, n_max] valid rows
    mask_b: torch.Tensor  # [B, m_max] valid columns
    p_a: torch.Tensor | None  # [B, n_max, 3]
    p_b: torch.Tensor | None  # [B, m_max, 3]
    y: torch.Tensor | None  # [B, n_max, m_max]
    sizes: list[tuple[int, int]]
    dense: object | None = None  # the graphs as dense blocks (models.dense), built on first use

    @property
    def size(self) -> int:
        return len(self.sizes)

    def valid(self) -> torch.Tensor:
        """[B, n_max, m_max] 1.0 on each pair's n x m block, 0 on the padding."""
        return (self.mask_a[:, :, None] & self.mask_b[:, None, :]).to(torch.float32)

    def dense_sides(self, h: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Flat node rows [N_a + N_b, c] -> (H [B, n_max, c], H' [B, m_max, c])."""
        B = self.size
        H, _ = to_dense_batch(h[:self.n_a], self.batch[:self.n_a],
                              max_num_nodes=self.mask_a.shape[1], batch_size=B)
        Hp, _ = to_dense_batch(h[self.n_a:], self.batch[self.n_a:] - B,
                               max_num_nodes=self.mask_b.shape[1], batch_size=B)
        return H, Hp

    def position_in_graph(self) -> torch.Tensor:
        """[N_a + N_b] each flat node's row within its own graph (0 .. n-1)."""
        counts = torch.bincount(self.batch, minlength=2 * self.size)
        starts = torch.cumsum(counts, 0) - counts
        return torch.arange(len(self.batch)) - starts[self.batch]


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


def unpad(out: torch.Tensor, b: Batch) -> list[np.ndarray]:
    """Per-pair [n, m] numpy blocks of a dense [B, n_max, m_max] output."""
    arr = out.detach().float().cpu().numpy()
    return [arr[k, :n, :m] for k, (n, m) in enumerate(b.sizes)]


# --- scores -> correspondence ---------------------------------------------------------------
def masked_softmax(s: torch.Tensor, mask_b: torch.Tensor) -> torch.Tensor:
    """Row SoftMax of [B, n, m] over the valid columns; invalid columns get exactly 0."""
    m = mask_b[:, None, :]
    s = s.masked_fill(~m, torch.finfo(s.dtype).min)
    return torch.softmax(s, dim=-1) * m


def correspondence(S: torch.Tensor, b: Batch) -> torch.Tensor:
    """Y [B, n, m]: row SoftMax of S over valid columns, padding rows zero."""
    return masked_softmax(S, b.mask_b) * b.mask_a[:, :, None]


# --- losses ---------------------------------------------------------------------------------
def loss_mse(Y: torch.Tensor, b: Batch) -> torch.Tensor:
    """DMGM's Eq. 11: mean over each pair's n·n' entries of (Y - Y*)², averaged over pairs."""
    valid = b.valid()
    per_pair = (((Y - b.y) ** 2) * valid).sum((1, 2)) / valid.sum((1, 2)).clamp_min(1)
    return per_pair.mean()


def loss_nll(Y: torch.Tensor, b: Batch) -> torch.Tensor:
    """DGMC's loss: -log Y_ij over the ground-truth pairs."""
    n = b.y.sum().clamp_min(1)
    return -(torch.log(Y.clamp_min(1e-12)) * b.y).sum() / n


LOSSES = {"mse": loss_mse, "nll": loss_nll}


# --- decision -------------------------------------------------------------------------------

