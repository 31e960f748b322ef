"""``--save-predictions``: every pair's matches with confidences, one JSON object a line."""

from __future__ import annotations

from coid.data.jsonio import dumps


def save_predictions(path, outcomes) -> None:
    with open(path, "w") as f:
        for o in outcomes:
            f.write(dumps({
                "pair_id": o.pair_id, "run": o.run,
                "matches": [[int(i), int(j), round(float(c), 6), bool(ok)]
                            for (i, j), c, ok in zip(o.pred, o.confidence, o.correct)],
                "ground_truth": o.gt.tolist(),
                **({"extra": o.extra} if o.extra else {}),
            }) + "\n")
