"""Import the DMGM authors' on-disk format into coid's pair file.

The authors store each pair as ``proc_s/<id>/data.pt`` and ``proc_t/<id>/data.pt``, each
``torch.save((torch_geometric.data.Data, None))`` with fields ``x, y (actor ids, float), pos,
norm (pixels), pos_world, label, name``. They are pickles: they are read with torch's safe loader
and only the PyG classes they need allowed, never ``weights_only=False``. Needs torch and
torch_geometric (the ``nn`` extra).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from coid.data.extras import install_hint
from coid.data.types import DataError


def _safe_classes():
    try:
        from torch_geometric.data.data import Data, DataEdgeAttr, DataTensorAttr
        from torch_geometric.data.storage import GlobalStorage
    except ImportError as e:  # before any `import torch`, so that this line is what one sees
        raise DataError(f"import-dmgm needs the 'nn' extra (torch, torch_geometric; no module "
                        f"{e.name!r}): {install_hint('nn')}") from None
    return [Data, DataEdgeAttr, DataTensorAttr, GlobalStorage]


def read_graph(path: Path) -> dict[str, np.ndarray]:
    """One authors' ``data.pt`` as arrays in coid's per-object layout."""
    classes = _safe_classes()
    import torch

    try:
        with torch.serialization.safe_globals(classes):
            obj = torch.load(path, weights_only=True, map_location="cpu")
    except Exception as e:  # the loader raises many types on a foreign or broken file
        why = f"{type(e).__name__}: {str(e)[:200]}"
        raise DataError(f"{path}: not a DMGM data.pt ({why})") from None
    data = obj[0] if isinstance(obj, tuple) else obj
    missing = [k for k in ("x", "y", "pos", "pos_world") if getattr(data, k, None) is None]
    if missing:
        raise DataError(f"{path}: DMGM graph lacks fields {missing}")
    n = data.pos.shape[0]

    def arr(t, dtype):
        return np.ascontiguousarray(t.detach().cpu().numpy()).astype(dtype)

    ids = arr(data.y, np.float64).reshape(-1)
    if not np.isfinite(ids).all() or (ids != np.round(ids)).any():
        raise DataError(f"{path}: actor ids (y) hold NaN, infinite or fractional values")
    out = {"x": arr(data.x, np.float16), "pos": arr(data.pos, np.float32),
           "pos_world": arr(data.pos_world, np.float32), "actor_id": arr(data.y, np.int64),
           "name": str(getattr(data, "name", path.parent.name))}
    norm = getattr(data, "norm", None)
    out["pix"] = arr(norm, np.float32) if norm is not None else np.full((n, 2), np.nan, np.float32)
    label = getattr(data, "label", None)
    out["label"] = arr(label, np.int16) if label is not None else np.full(n, -1, np.int16)
    if out["x"].shape[0] != n:
        raise DataError(f"{path}: x has {out['x'].shape[0]} rows for {n} objects")
    return out


def import_dmgm(src: str | Path, progress=None) -> dict[str, np.ndarray]:
    """Flat pair arrays of every pair id present in both ``src/proc_s`` and ``src/proc_t``."""
    src = Path(src)
    ds, dt = src / "proc_s", src / "proc_t"
    if not ds.is_dir() or not dt.is_dir():
        raise DataError(f"{src}: expected folders proc_s/ and proc_t/ (the authors' format)")
    ids = sorted({p.name for p in ds.iterdir()} & {p.name for p in dt.iterdir()},
                 key=lambda s: (not s.isdigit(), int(s) if s.isdigit() else 0, s))
    if not ids:
        raise DataError(f"{src}: proc_s/ and proc_t/ share no pair id")
    graphs, pair_ids = [], []
    for pid in progress(ids) if progress else ids:
        graphs += [read_graph(ds / pid / "data.pt"), read_graph(dt / pid / "data.pt")]
        pair_ids.append(int(pid) if pid.isdigit() else len(pair_ids))
    out = {"graph_ptr": np.concatenate([[0], np.cumsum([len(g["pos"]) for g in graphs])]),
           "graph_name": np.array([g["name"] for g in graphs]),
           "pair_id": np.array(pair_ids, np.int64)}
    for k in ("x", "pos", "pos_world", "pix", "label", "actor_id"):
        out[k] = np.concatenate([g[k] for g in graphs])
    out["graph_ptr"] = out["graph_ptr"].astype(np.int64)
    out["source"] = np.array(f"dmgm-format:{src.name}")
    return out
