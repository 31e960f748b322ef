"""A pair drawn: both views side by side (the rendered frames where the data has them), each
detection a cross, each correspondence a line between the views."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from coid.data import npz
from coid.data.types import CLASS_NAMES, DataError


def _find(ps, pair_id: int) -> int:
    ids = ps.array("pair_id") if ps.has("pair_id") else np.arange(ps.n_pairs_total)
    hit = np.flatnonzero(ids == pair_id)
    if len(hit) == 0:
        raise DataError(f"{ps.source}: no pair with id {pair_id} (ids {ids.min()}..{ids.max()})")
    return int(hit[0])


def _image_path(ps, data: Path, g: int) -> Path | None:
    if not ps.has("image_ref"):
        return None
    ref = str(ps.array("image_ref")[g])
    # image_ref is relative to the shard file; the shard of a directory is named in graph order
    base = data if data.is_file() else _shard_of(data, g)
    return (base.parent / ref).resolve()


def _shard_of(directory: Path, g: int) -> Path:
    import json

    shards = json.loads((directory / npz.MANIFEST).read_text())["shards"]
    counts = [npz.load(directory / s).n_pairs_total * 2 for s in shards]
    k = int(np.searchsorted(np.cumsum(counts), g, side="right"))
    return directory / shards[k]


def draw_pair(data, pair_id: int, out, method: str | None = None, width: int = 1920,
              height: int = 1080) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import ConnectionPatch

    data = Path(data)
    ps = npz.load(data)
    k = _find(ps, pair_id)
    pair = ps.pair(k)
    fig, axes = plt.subplots(1, 2, figsize=(16, 4.8), dpi=110)
    for ax, obs, g, side in ((axes[0], pair.a, 2 * k, "a"), (axes[1], pair.b, 2 * k + 1, "b")):
        path = _image_path(ps, data, g)
        if path is not None and path.exists():
            img = plt.imread(path)
            ax.imshow(img)
            height, width = img.shape[:2]
        else:  # no rendered frame stored: a blank canvas of the camera's size
            ax.imshow(np.full((height, width, 3), 0.85))
        ax.set_xlim(0, width)
        ax.set_ylim(height, 0)
        ax.axis("off")
        if obs.pix is not None:
            ax.plot(obs.pix[:, 0], obs.pix[:, 1], "x", color="red", ms=8, mew=2)
            for (u, v), lab in zip(obs.pix, obs.labels_or_zeros(), strict=False):
                ax.text(u + 8, v - 8, CLASS_NAMES.get(int(lab), "?"), color="yellow", fontsize=6)
        ax.set_title(f"pair {pair.pair_id} run {pair.run} frame {pair.frame}: vehicle {side}, "
                     f"{len(obs)} objects", fontsize=9)
    gt = pair.ground_truth()
    if method is None:
        lines = [(i, j, "lime") for i, j in gt]
        what = f"{len(gt)} ground-truth correspondences"
    else:
        from coid.match import get_matcher

        m = get_matcher(method).match(pair)
        truth = {(int(i), int(j)) for i, j in gt}
        lines = [(i, j, "lime" if (int(i), int(j)) in truth else "red") for i, j in m.pairs]
        ok = sum(c == "lime" for *_, c in lines)
        what = f"{method}: {ok} of {len(lines)} right, {len(gt)} true"
    for i, j, colour in lines:
        fig.add_artist(ConnectionPatch(xyA=tuple(pair.a.pix[i]), xyB=tuple(pair.b.pix[j]),
                                       coordsA="data", coordsB="data", axesA=axes[0],
                                       axesB=axes[1], color=colour, lw=1.2))
    fig.suptitle(what, fontsize=10)
    fig.tight_layout()
    out = Path(out)
    fig.savefig(out)
    plt.close(fig)
    return out
