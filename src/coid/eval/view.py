"""``coid view``: one pair drawn as the report's qualitative figures draw it (``plots.qualitative``:
both views with filled matched and hollow unmatched objects, right, wrong and missed
correspondences, and a bird's-eye plot of both vehicles' objects and cameras)."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from coid.data import npz
from coid.data.types import Matches

log = logging.getLogger("coid")


def draw_pair(data, pair_id: int, out, method: str | None = None,
              threshold: float | None = None) -> Path:
    from coid.eval import plots
    from coid.eval.draw import camera_centres
    from coid.eval.protocol import outcome
    from coid.eval.tables import threshold_text

    plots.require_matplotlib()
    ps = npz.load(data)
    k = ps.position_of(pair_id)
    pair = ps.pair(k)
    images = ps.pair_images(k)
    if images == (None, None):
        log.warning("warning: %s stores no rendered frames for pair %d (coid simulate keeps them "
                    "with --save-images): the views are drawn on blank canvases at the objects' "
                    "pixel positions, beside the bird's-eye plot", ps.source, pair_id)
    gt = pair.ground_truth()
    if method is None:
        m = Matches(gt, np.ones(len(gt)), np.zeros((len(pair.a), len(pair.b))))
        title = "ground truth"
    else:
        from coid.matchers.registry import get_matcher

        matcher = get_matcher(method, threshold=threshold)
        m = matcher.match(pair)
        source = "given" if threshold is not None else "the method's stored default"
        title = (f"{method}, {threshold_text(matcher.threshold_label, matcher.threshold)} "
                 f"({source}; coid evaluate fits one on calibration runs)")
    return plots.qualitative(pair, outcome(pair, m, with_encounter=False), title, Path(out),
                             images, camera_centres(pair))
