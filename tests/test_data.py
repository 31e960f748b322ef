import json

import numpy as np
import pytest

from coid.cli import main
from coid.data import DataError, load, save
from coid.data.npz import from_pairs, write_manifest
from coid.data.runs import parse_runs, select_runs
from conftest import make_pair


@pytest.fixture
def pairs():
    return [make_pair(seed=s) for s in range(6)]


@pytest.fixture
def npz(tmp_path, pairs):
    path = tmp_path / "pairs.npz"
    save(path, from_pairs(pairs))
    return path


def test_round_trip(npz, pairs):
    ps = load(npz)
    assert len(ps) == 6
    for got, want in zip(ps.pairs(), pairs):
        assert got.run == want.run and got.pair_id == want.pair_id
        np.testing.assert_array_equal(got.a.pos, want.a.pos)
        np.testing.assert_array_equal(got.b.object_id, want.b.object_id)
        np.testing.assert_array_equal(got.ground_truth(), want.ground_truth())
    assert not list(npz.parent.glob("*.partial"))


def test_run_specs():
    assert parse_runs("069-083,085") == [("069", "083"), ("085", "085")]
    runs = ["069", "070", "083", "084", "087"]
    assert select_runs(runs, "069-083") == {"069", "070", "083"}
    assert select_runs(runs, "84-087") == {"084", "087"}
    with pytest.raises(DataError):
        parse_runs("069-")


def test_selection_never_splits_a_run(npz):
    ps = load(npz).select("001-003")
    assert ps.runs() == ["001", "002", "003"]
    assert len(ps) == 3
    with pytest.raises(DataError, match="select no pair"):
        load(npz).select("500-600")


def test_shard_directory(tmp_path, pairs):
    save(tmp_path / "s0.npz", from_pairs(pairs[:2]))
    save(tmp_path / "s1.npz", from_pairs(pairs[2:]))
    write_manifest(tmp_path, ["s0.npz", "s1.npz"])
    ps = load(tmp_path)
    assert len(ps) == 6
    got = list(ps.pairs())
    np.testing.assert_array_equal(got[4].a.pos, pairs[4].a.pos)


def bad_file(tmp_path, pairs, **change):
    arrays = from_pairs(pairs)
    for k, v in change.items():
        if v is None:
            del arrays[k]
        else:
            arrays[k] = v(arrays[k])
    path = tmp_path / "bad.npz"
    np.savez(path, **arrays)
    return path


def run_cli(capsys, *argv):
    code = main(list(map(str, argv)))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_bad_inputs_give_one_line_and_status_2(tmp_path, pairs, npz, capsys):
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(npz.read_bytes()[: npz.stat().st_size // 2])
    other = tmp_path / "notes.npz"
    other.write_text("this is not an npz file\n")

    def nan_pos(a):
        a = a.copy()
        a[3, 0] = np.nan
        return a

    cases = {
        truncated: "not a readable",
        other: "not a readable",
        bad_file(tmp_path, pairs, pos=None): "missing array 'pos'",
        tmp_path / "missing.npz": "no such file",
    }
    for path, problem in cases.items():
        code, out, err = run_cli(capsys, "evaluate", path, "--method", "gnss")
        assert code == 2, path
        assert err.count("\n") == 1 and str(path) in err and problem in err, err
        assert "Traceback" not in err
    p = bad_file(tmp_path, pairs, x=lambda a: a[:, :899])
    code, _, err = run_cli(capsys, "evaluate", p, "--method", "hog")
    assert code == 2 and "899 wide, expected 900" in err
    p = bad_file(tmp_path, pairs, pos_world=nan_pos)
    code, _, err = run_cli(capsys, "info", p)
    assert code == 2 and "NaN or infinite" in err and "pos_world" in err
    p = bad_file(tmp_path, pairs, pos=lambda a: np.where(a > 1e9, a, np.inf))
    code, _, err = run_cli(capsys, "evaluate", p, "--method", "gnss")
    assert code == 2 and "NaN or infinite" in err
    code, _, err = run_cli(capsys, "evaluate", npz, "--method", "gnss", "--runs", "700-710")
    assert code == 2 and "select no pair" in err and str(npz) in err
    code, _, err = run_cli(capsys, "evaluate", npz, "--method", "nope")
    assert code == 2 and "unknown method" in err


def test_overlapping_calibration_is_refused(npz, capsys):
    code, _, err = run_cli(capsys, "evaluate", npz, "--method", "gnss", "--runs", "000-003",
                           "--calibrate-runs", "003-005")
    assert code == 2 and "share runs" in err


def test_evaluate_json(npz, capsys, tmp_path):
    preds = tmp_path / "pred.jsonl"
    code, out, _ = run_cli(capsys, "evaluate", npz, "--method", "gnss-consensus", "--runs",
                           "003-005", "--calibrate-runs", "000-002", "--json",
                           "--save-predictions", preds)
    assert code == 0
    s = json.loads(out)
    for key in ("method", "n_pairs", "precision", "recall", "f1", "auc", "threshold",
                "pairs_per_s", "threshold_source"):
        assert key in s
    assert s["n_pairs"] == 3 and s["f1"] == 1.0
    assert s["threshold_source"].startswith("calibrated on runs 000,001,002")
    lines = preds.read_text().splitlines()
    assert len(lines) == 3 and all(m["correct"] for m in json.loads(lines[0])["matches"])
    code, out, _ = run_cli(capsys, "evaluate", npz, "--method", "gnss", "--json")
    assert json.loads(out)["threshold_source"] == "stored default"


def test_info_and_table(npz, capsys):
    code, out, _ = run_cli(capsys, "info", npz, "--json")
    info = json.loads(out)
    assert code == 0 and info["n_pairs"] == 6
    assert info["covisible_per_pair"]["mean"] == 6
    code, out, _ = run_cli(capsys, "table", npz, "--runs", "003-005", "--calibrate-runs",
                           "000-002")
    assert code == 0
    rows = [r for r in out.splitlines() if r.startswith("| ") and "method" not in r]
    assert {r.split("|")[1].strip() for r in rows} >= {"gnss", "hog", "gnss-consensus",
                                                        "geometric-nognss"}


def test_pair_with_an_empty_side_evaluates(tmp_path, pairs, capsys):
    from coid.data.types import Observation, Pair

    empty = Observation(features=np.zeros((0, 900), np.float16), pos=np.zeros((0, 3), np.float32),
                        pos_world=np.zeros((0, 3), np.float32), pix=np.zeros((0, 2), np.float32),
                        label=np.zeros(0, np.int16), object_id=np.zeros(0, np.int64))
    p = pairs[0]
    odd = [Pair(p.a, empty, 90, "009", "0001"), Pair(empty, p.b, 91, "009", "0002"), *pairs[1:]]
    path = tmp_path / "empty.npz"
    save(path, from_pairs(odd))
    for method in ("gnss", "gnss-consensus", "geometric-nognss", "hog"):
        code, out, err = run_cli(capsys, "evaluate", path, "--method", method, "--json")
        assert code == 0, err
        assert json.loads(out)["n_pairs"] == 7


def test_light_layers_import_no_torch():
    import subprocess
    import sys

    code = ("import sys, coid.data, coid.graph, coid.matchers, coid.eval.protocol, coid.cli, "
            "coid.sim.synthetic; sys.exit('torch' in sys.modules)")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0
