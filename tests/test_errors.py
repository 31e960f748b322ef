"""``coid errors``: false positives and negatives by kind, and by groups that add up."""

from __future__ import annotations

import json

import numpy as np
import pytest

from coid.cli import main
from coid.data.npz import from_pairs, save
from coid.data.types import Matches
from coid.eval import errors
from coid.eval.protocol import outcome
from conftest import make_pair


def answer(pair, pred):
    pred = np.asarray(pred, np.int64).reshape(-1, 2)
    return Matches(pred, np.ones(len(pred)), np.zeros((len(pair.a), len(pair.b))), {})


def test_each_error_has_its_kind():
    pair = make_pair(n_common=4, n_only_a=2, n_only_b=2)
    gt = pair.ground_truth()
    lone_b = int(np.flatnonzero(pair.b.object_id >= 200)[0])
    # right; gt[1]'s a with gt[2]'s b (a wrong partner); two non-covisible objects; gt[3] none
    pred = [gt[0], (gt[1][0], gt[2][1]), (4, lone_b)]
    o = outcome(pair, answer(pair, pred), with_encounter=False)
    got = sorted(errors.errors_of(o))
    assert got == sorted([("fp", int(gt[1][0]), "swap"), ("fp", 4, "spurious"),
                          ("fn", int(gt[1][0]), "swapped"), ("fn", int(gt[2][0]), "swapped"),
                          ("fn", int(gt[3][0]), "missed")])
    kind = errors.breakdown([o], "kind")
    assert kind["swap"]["fp"] == 1 and kind["spurious"]["fp"] == 1
    assert kind["swapped"]["fn"] == 2 and kind["missed"]["fn"] == 1
    assert kind["all"] == {"fp": 2, "fn": 3, "true": 4, "pairs": 1,
                           "f1_lost": pytest.approx(1 - 2 / 7)}
    # removing the one spurious match: F1 2/6 instead of 2/7
    assert kind["spurious"]["f1_lost"] == pytest.approx(2 / 6 - 2 / 7)


def test_a_perfect_answer_has_no_errors_and_a_right_pose():
    pair = make_pair()
    o = outcome(pair, answer(pair, pair.ground_truth()), with_encounter=False)
    assert errors.errors_of(o) == []
    o.pose_error = type("E", (), {"object_m": np.full(len(o.gt), 0.5)})()
    assert errors.pose_state(o, 2.0) == "right" and errors.pose_state(o, 0.4) == "wrong"
    o.pose_error = None
    assert errors.pose_state(o, 2.0) == "undefined"


def test_errors_command_groups_add_up(tmp_path, capsys):
    pairs = [make_pair(seed=s, n_common=3 + s % 3, offset=(2.5 * (s % 2), 0.0))
             for s in range(6)]
    path = tmp_path / "p.npz"
    save(path, from_pairs(pairs))
    assert main(["errors", str(path), "--method", "gnss", "--threshold", "1.0", "--by",
                 "class,range,covisible,pose,kind,run", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    total = out["by"]["kind"]["all"]
    assert total["fp"] + total["fn"] > 0  # the shifted pairs' GNSS error is past the 1 m gate
    assert total["true"] == sum(3 + s % 3 for s in range(6))
    for by, rows in out["by"].items():
        assert rows["all"] == total
        for what in ("fp", "fn"):
            assert sum(r[what] for k, r in rows.items() if k != "all") == total[what], by
        if by != "kind":
            assert sum(r["true"] for k, r in rows.items() if k != "all") == total["true"], by
    assert set(out["by"]["covisible"]) == {"3", "4", "5", "all"}
    assert round(1 - total["f1_lost"], 6) == round(out["f1"], 6)
    with pytest.raises(SystemExit):
        main(["errors", str(path), "--method", "gnss", "--by", "colour"])
