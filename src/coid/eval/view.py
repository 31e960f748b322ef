"""``coid view``: a pair drawn, both views side by side (the rendered frames where the data has
them), each detection a cross with its class, each correspondence a line between the views."""

from __future__ import annotations

from pathlib import Path

from coid.data import npz
from coid.eval.draw import RIGHT, match_lines, two_views


def draw_pair(data, pair_id: int, out, method: str | None = None) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ps = npz.load(data)
    k = ps.position_of(pair_id)
    pair = ps.pair(k)
    gt = pair.ground_truth()
    if method is None:
        lines = match_lines(gt, gt)
        what = f"{len(gt)} ground-truth correspondences"
    else:
        from coid.matchers.registry import get_matcher

        lines = match_lines(get_matcher(method).match(pair).pairs, gt, missed=False)
        ok = sum(c == RIGHT for _, _, c, _ in lines)
        what = f"{method}: {ok} of {len(lines)} right, {len(gt)} true"
    fig, axes = plt.subplots(1, 2, figsize=(16, 4.8), dpi=110)
    two_views(fig, axes, pair, ps.pair_images(k), lines, labels="class")
    for ax, obs, side in zip(axes, (pair.a, pair.b), "ab"):
        ax.set_title(f"pair {pair.pair_id} run {pair.run} frame {pair.frame}: vehicle {side}, "
                     f"{len(obs)} objects", fontsize=9)
    fig.suptitle(what, fontsize=10)
    fig.tight_layout()
    out = Path(out)
    fig.savefig(out)
    plt.close(fig)
    return out
