"""Fault injection, part 1: malformed data files, options and JSON, fed to the command line.

The rule every case checks (``fault_rules.refused``): no traceback, exit status 2, one line on
standard error that names the problem. ``coid.cli.main`` runs in-process, so an exception other
than the ones the command line turns into that line fails the test with its traceback. A new
command inherits the rule by adding its cases here.
"""

from __future__ import annotations

import json
import math
import zipfile

import numpy as np
import pytest
from fault_rules import refused, strict_json

import coid
from coid.cli import main
from coid.data.npz import from_pairs, load, save
from coid.data.types import DataError
from coid.matchers.registry import METHODS, available_methods, shipped_weights
from conftest import make_pair


@pytest.fixture(scope="module")
def arrays():
    return from_pairs([make_pair(seed=s) for s in range(6)])  # runs 000..005, one pair each


def write(tmp_path, arrays, name="p.npz", **change):
    a = dict(arrays)
    a.update(change)
    path = tmp_path / name
    with open(path, "wb") as f:  # bypasses save()'s own check, as a foreign writer would
        np.savez(f, **a)
    return path


@pytest.fixture
def good(tmp_path, arrays):
    path = tmp_path / "good.npz"
    save(path, arrays)
    return path


# -- malformed files -------------------------------------------------------------------------
def test_a_file_with_zero_pairs_is_refused_by_every_reader(tmp_path, arrays, capsys):
    empty = {k: v[:0] for k, v in arrays.items()}
    empty["graph_ptr"] = np.zeros(1, np.int64)
    path = write(tmp_path, empty)
    for argv in (("evaluate", path, "--method", "gnss"), ("info", path),
                 ("view", path, "--pair", 0), ("bench", "--method", "gnss", "--data", path),
                 ("report", path, "--out", tmp_path / "r")):
        refused(capsys, *argv, match="holds no pair")


def test_a_repeated_actor_id_is_refused_with_its_graph_named(tmp_path, arrays, capsys):
    ids = arrays["actor_id"].copy()
    ids[1] = ids[0]
    path = write(tmp_path, arrays, actor_id=ids)
    line = refused(capsys, "evaluate", path, "--method", "gnss", match="repeats actor id")
    assert "graph 0" in line and "000_0000" in line


@pytest.mark.parametrize("what", ["float graph_ptr", "unknown class", "NaN actor id",
                                  "fractional actor id"])
def test_silently_accepted_arrays_are_refused(tmp_path, arrays, capsys, what):
    change = {}
    if what == "float graph_ptr":
        change["graph_ptr"] = arrays["graph_ptr"].astype(np.float64)
    elif what == "unknown class":
        lab = arrays["label"].copy()
        lab[3] = 9
        change["label"] = lab
    else:
        ids = arrays["actor_id"].astype(np.float64)
        ids[2] = np.nan if what == "NaN actor id" else 0.5
        change["actor_id"] = ids
    refused(capsys, "info", write(tmp_path, arrays, **change))


def test_a_corrupted_compressed_array_is_one_line(tmp_path, good, capsys):
    raw = bytearray(good.read_bytes())
    with zipfile.ZipFile(good) as zf:
        info = zf.getinfo("x.npy")
    start = info.header_offset + 30 + len(info.filename) + len(info.extra) + 100
    raw[start:start + 64] = bytes(b ^ 0xFF for b in raw[start:start + 64])
    bad = tmp_path / "bad.npz"
    bad.write_bytes(bytes(raw))
    refused(capsys, "evaluate", bad, "--method", "hog", match=str(bad))


@pytest.mark.parametrize("manifest", ["duplicate", "mismatched", "not a list"])
def test_bad_manifests_are_refused(tmp_path, arrays, capsys, manifest):
    d = tmp_path / "shards"
    d.mkdir()
    save(d / "a.npz", arrays)
    other = {k: v for k, v in arrays.items() if k != "label"}
    save(d / "b.npz", other if manifest == "mismatched" else arrays)
    shards = {"duplicate": ["a.npz", "a.npz"], "mismatched": ["a.npz", "b.npz"],
              "not a list": "a.npz"}[manifest]
    (d / "manifest.json").write_text(json.dumps({"shards": shards}))
    refused(capsys, "info", d, match="manifest.json")


def test_a_copied_file_cannot_calibrate_on_the_report_runs(tmp_path, good, capsys):
    copy = tmp_path / "copy.npz"
    copy.write_bytes(good.read_bytes())
    refused(capsys, "evaluate", good, "--method", "gnss", "--runs", "000-002",
            "--calibrate", copy, "--calibrate-runs", "000-005", match="share runs")


def test_calibration_without_true_pairs_is_refused(tmp_path, arrays, capsys):
    ids = arrays["actor_id"].copy()
    ptr = arrays["graph_ptr"]
    for g in range(1, len(ptr) - 1, 2):  # every b side: ids nobody on a's side has
        ids[ptr[g]:ptr[g + 1]] += 10_000
    nocov = write(tmp_path, arrays, "nocov.npz", actor_id=ids)
    refused(capsys, "evaluate", write(tmp_path, arrays), "--method", "gnss", "--runs", "003-005",
            "--calibrate", nocov, "--calibrate-runs", "000-002", match="no true correspondence")


# -- options ---------------------------------------------------------------------------------
def _usable(name):
    if METHODS[name].network is not None:
        pytest.importorskip("torch_geometric")
    if name not in available_methods():
        pytest.skip(f"{name}: no shipped weights installed")


@pytest.mark.parametrize("name", list(METHODS))
def test_every_method_refuses_a_typo_option_from_the_cli_and_the_api(name, good, capsys):
    _usable(name)
    line = refused(capsys, "evaluate", good, "--method", name, "--option", "candidate_radus=0",
                   match="'candidate_radus'")
    assert name in line
    pair = make_pair()
    with pytest.raises(DataError, match="candidate_radus"):
        coid.match(pair.a, pair.b, name, candidate_radus=0)


@pytest.mark.parametrize("name", ["gnss", "hog", "gnss-consensus", "geometric-nognss", "coid",
                                  "dmgm"])
@pytest.mark.parametrize("value", ["nan", "inf", "-inf"])
def test_non_finite_thresholds_are_refused(name, value, good, capsys):
    _usable(name)
    refused(capsys, "evaluate", good, "--method", name, f"--threshold={value}", "--json",
            match="finite")


@pytest.mark.parametrize("option", ["candidate_radius=far", "rotate=1", "rotate=NaN",
                                    "candidate_radius=Infinity", "assignment=greedy"])
def test_wrong_typed_option_values_are_refused(option, good, capsys):
    refused(capsys, "evaluate", good, "--method", "gnss-consensus", "--option", option,
            match="option")


def test_a_nan_prior_pose_is_refused(good, capsys):
    _usable("coid-nognss")
    refused(capsys, "evaluate", good, "--method", "coid-nognss", "--option",
            'prior_pose={"yaw_deg": NaN, "t": [0, 0]}', match="NaN")
    pair = make_pair()
    with pytest.raises(DataError, match="prior_pose"):
        coid.match(pair.a, pair.b, "coid-nognss", prior_pose={"yaw_deg": float("nan"),
                                                               "t": [0, 0]})


def test_checkpoints_given_where_they_do_not_belong(tmp_path, good, capsys):
    refused(capsys, "evaluate", good, "--method", "gnss", "--checkpoint", good,
            match="learning-free")
    refused(capsys, "evaluate", good, "--method", "coid", "--checkpoint", good,
            match="not a coid weights file")
    shipped = np.load(shipped_weights("coid"))
    unfinished = tmp_path / "unfinished.npz"
    np.savez(unfinished, **{k: shipped[k] for k in shipped.files if k != "meta"})
    refused(capsys, "evaluate", good, "--method", "coid", "--checkpoint", unfinished,
            match="unfinished")


def test_pose_errors_and_demo_say_what_they_need(good, capsys):
    refused(capsys, "pose-errors", good, "--method", "gnss", match="no relative pose")
    refused(capsys, "demo", "--pairs", 1, match="2 runs")
    refused(capsys, "demo", "--pairs", 0)
    refused(capsys, "demo", "--pairs", "many", match="--pairs")  # argparse, in one line too


@pytest.mark.parametrize("argv", [
    ["simulate", "--out", "x", "--pairs-per-run", "0"], ["simulate", "--out", "x", "--pairs", "-1"],
    ["simulate", "--out", "x", "--width", "0"], ["simulate", "--out", "x", "--fov", "180"],
    ["simulate", "--out", "x", "--gnss-xy", "nan"], ["bench", "--method", "gnss", "--batch", "0"],
    ["bench", "--method", "gnss", "--threads", "-1"], ["report", "d", "--out", "x", "--n-boot",
                                                        "-1"],
    ["report", "d", "--out", "x", "--sweep-max-pairs", "-1"], ["pose-errors", "d", "--method",
                                                               "coid", "--tol", "nan"],
])
def test_out_of_range_counts_and_sizes_are_refused(argv, capsys, tmp_path):
    argv = [str(tmp_path / a) if a in ("x", "d") else a for a in argv]  # nothing in the checkout
    refused(capsys, *argv, match="argument --")


# -- JSON in and out -------------------------------------------------------------------------
OBS = {"pos": [[0, 1.5, 10], [2, 1.5, 12], [5, 1.5, 20]],
       "pos_world": [[0, 0, 0], [2, 0, 0], [5, 3, 0]], "label": [2, 2, 0]}


@pytest.mark.parametrize("bad", [
    {"pos": [[True, 1, 10], [2, 1, 12], [5, 1, 20]]},
    {"pos": [["0", 1, 10], [2, 1, 12], [5, 1, 20]]},
    {"pos": [[None, 1, 10], [2, 1, 12], [5, 1, 20]]},
    {"label": [2, 2, 9]},
    {"label": [2, 2, 0.5]},
    {"label": [2, 2, 40000]},  # beyond int16: once an OverflowError's traceback
    {"object_id": [4, 4, 5]},
    {"pos": [[0, 1], [2, 1, 12], [5, 1, 20]]},
    {"pos": {"x": 1}},
    {"colour": "red"},
])
def test_malformed_match_input_is_refused(tmp_path, capsys, bad):
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    a.write_text(json.dumps(OBS))
    b.write_text(json.dumps({**OBS, **bad}))
    refused(capsys, "match", a, b, match=str(b))


def test_match_output_and_saved_predictions_follow_the_answer_schema(tmp_path, good, capsys):
    jsonschema = pytest.importorskip("jsonschema")
    from coid.data.jsonio import SCHEMAS

    answer = json.loads((SCHEMAS / "answer.schema.json").read_text())
    observation = json.loads((SCHEMAS / "observation.schema.json").read_text())
    jsonschema.Draft202012Validator.check_schema(answer)
    pair = make_pair()
    as_json = {"pos": pair.a.pos.tolist(), "pos_world": pair.a.pos_world.tolist(),
               "label": pair.a.label.tolist(), "features": pair.a.features.tolist()}
    jsonschema.validate(as_json, observation)
    for bad in ({"pos": [[True, 1, 2]]}, {"pos": [[1, 2]]}, {"pos": [[1, 2, 3]], "label": [9]},
                {"pos": [[1, 2, 3]], "colour": 1}):
        with pytest.raises(jsonschema.ValidationError):
            jsonschema.validate(bad, observation)
        with pytest.raises(DataError):
            coid.observation_from_dict(bad)
    for method in ("gnss-consensus", "coid"):
        out = coid.match(pair.a, pair.b, method)
        jsonschema.validate(strict_json(json.dumps(out)), answer)
    methods = ["gnss", "coid"] + [m for m in ("dmgm", "dmgm-nognss", "bdgm")
                                  if m in available_methods()]
    for method in methods:
        preds = tmp_path / f"{method}.jsonl"
        assert main(["evaluate", str(good), "--method", method, "--save-predictions",
                     str(preds), "--no-progress"]) == 0
        lines = preds.read_text().splitlines()
        assert len(lines) == 6
        for line in lines:
            row = strict_json(line)
            jsonschema.validate(row, answer)
            assert row["method"] == method and "ground_truth" in row


def test_one_run_has_no_interval_and_says_so(good, capsys):
    capsys.readouterr()
    assert main(["evaluate", str(good), "--method", "gnss", "--runs", "002", "--json"]) == 0
    cap = capsys.readouterr()
    s = strict_json(cap.out)
    assert s["ci95"] is None and s["ci95_note"] == "n/a (1 run)"
    assert "n/a (1 run)" in cap.err  # the warning
    assert main(["evaluate", str(good), "--method", "gnss", "--runs", "002"]) == 0
    f1_line = next(ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("F1 "))
    assert f1_line.endswith("n/a (1 run)") and "[" not in f1_line
    assert main(["table", str(good), "--method", "gnss", "--runs", "001-004",
                 "--no-progress"]) == 0
    cap = capsys.readouterr()
    assert "4 runs: only 35 distinct resamples" in cap.err
    assert "| gate 7.75 m |" in cap.out  # the threshold with its unit


def test_json_output_is_plain():
    from coid.data.jsonio import dumps

    text = dumps({"t": 0.1 + 0.25, "n": np.int64(3), "x": np.float32(0.5), "bad": float("nan"),
                  "inf": np.inf, "a": np.arange(2), "name": np.str_("085")})
    assert strict_json(text) == {"t": 0.35, "n": 3, "x": 0.5, "bad": None, "inf": None,
                                 "a": [0, 1], "name": "085"}
    assert not math.isnan(strict_json(dumps([1.0]))[0])


def test_method_is_positional_in_the_api():
    pair = make_pair()
    assert coid.match(pair.a, pair.b, "gnss")["method"] == "gnss"
    assert coid.match(pair.a, pair.b, "gnss", 2.0)["threshold"] == 2.0


def test_messages_go_through_the_coid_logger(good, caplog):
    from coid.eval.protocol import evaluate
    from coid.eval.tables import warn_intervals
    from coid.matchers import get_matcher

    s = evaluate(get_matcher("gnss"), load(good).select("003"), show=False).summary
    with caplog.at_level("WARNING", logger="coid"):
        warn_intervals(s)
    assert [r.name for r in caplog.records] == ["coid"] and "n/a (1 run)" in caplog.text


def test_tqdm_disable_is_honoured(monkeypatch):
    from coid.data.progress import progress

    monkeypatch.setenv("TQDM_DISABLE", "1")
    assert progress(range(500), 500, "x").disable
    monkeypatch.setenv("TQDM_DISABLE", "")
    assert not progress(range(500), 500, "x").disable
