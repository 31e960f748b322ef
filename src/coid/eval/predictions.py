"""``--save-predictions``: every pair's answer (``coid/data/schema/answer.schema.json``, the
form ``coid match`` prints), with its id, run, ground truth and each match's correctness, one JSON
object a line, written atomically."""

from __future__ import annotations

import os
from pathlib import Path

from coid.data.jsonio import answer, dumps


def save_predictions(path, outcomes, method: str, threshold: float) -> None:
    path = Path(path)
    tmp = path.with_name(path.name + ".partial")
    with open(tmp, "w") as f:
        for o in outcomes:
            extra = dict(o.extra)
            row = {"pair_id": o.pair_id, "run": o.run,
                   **answer(method, threshold, o.pred, o.confidence, *o.gt_matrix.shape,
                            extra.pop("relative_pose", None), o.correct),
                   "ground_truth": o.gt.tolist()}
            if extra:
                row["extra"] = extra
            f.write(dumps(row) + "\n")
    os.replace(tmp, path)
