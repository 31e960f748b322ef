"""``coid view``: a pair drawn, both views side by side (the rendered frames where the data has
them), each detection a cross with its class, each correspondence a line between the views."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from coid.data import npz
from coid.data.types import DataError
from coid.eval.draw import RIGHT, WRONG, two_views


def _find(ps, pair_id: int) -> int:
    ids = ps.array("pair_id") if ps.has("pair_id") else np.arange(ps.n_pairs_total)
    hit = np.flatnonzero(ids == pair_id)
    if len(hit) == 0:
        raise DataError(f"{ps.source}: no pair with id {pair_id} (ids {ids.min()}..{ids.max()})")
    return int(hit[0])


def draw_pair(data, pair_id: int, out, method: str | None = None) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ps = npz.load(data)
    k = _find(ps, pair_id)
    pair = ps.pair(k)
    gt = pair.ground_truth()
    if method is None:
        lines = [(i, j, RIGHT, "-") for i, j in gt]
        what = f"{len(gt)} ground-truth correspondences"
    else:
        from coid.matchers.registry import get_matcher

        m = get_matcher(method).match(pair)
        truth = {(int(i), int(j)) for i, j in gt}
        lines = [(i, j, RIGHT if (int(i), int(j)) in truth else WRONG, "-") for i, j in m.pairs]
        ok = sum(c == RIGHT for _, _, c, _ in lines)
        what = f"{method}: {ok} of {len(lines)} right, {len(gt)} true"
    images = [ps.image_path(g) for g in (2 * k, 2 * k + 1)]
    images = [p if p is not None and p.exists() else None for p in images]
    fig, axes = plt.subplots(1, 2, figsize=(16, 4.8), dpi=110)
    two_views(fig, axes, pair, images, lines, labels="class")
    for ax, obs, side in zip(axes, (pair.a, pair.b), "ab"):
        ax.set_title(f"pair {pair.pair_id} run {pair.run} frame {pair.frame}: vehicle {side}, "
                     f"{len(obs)} objects", fontsize=9)
    fig.suptitle(what, fontsize=10)
    fig.tight_layout()
    out = Path(out)
    fig.savefig(out)
    plt.close(fig)
    return out
