"""Fault injection, part 2: training configs, interrupted fits and kills during simulate, and the
commands that draw (view, report), by the rule of ``fault_rules.refused``: no traceback, exit
status 2, one line."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from fault_rules import refused, strict_json
from tiny_pairs import tiny_pair

from coid.cli import main
from coid.data.npz import from_pairs, save

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def one_run(tmp_path_factory):
    path = tmp_path_factory.mktemp("one") / "one.npz"
    save(path, from_pairs([tiny_pair(s, run="084") for s in range(3)]))
    return path


# -- training configs ------------------------------------------------------------------------
@pytest.mark.parametrize("text,sets,match", [
    ("epochz: 3\n", [], "unknown training config keys ['epochz']"),
    ("epochs: [1\n", [], "not YAML"),
    ("- 1\n- 2\n", [], "a mapping"),
    ("epochs: 2\n", ["=3"], "expected key=value"),
    ("epochs: 2\n", ["epochs"], "expected key=value"),
    ("epochs: 2\n", ["epochs=[1"], "not a YAML scalar"),
    ("epochs: 2\n", ["epochs=abc"], "'epochs' takes int"),
    ("epochs: 2\n", ["lr=fast"], "'lr' takes float"),
    ("epochs: 2\n", ["batch_size=0"], "'batch_size' must be >= 1"),
    ("epochs: 2\n", ["loss=hinge"], "loss 'hinge'"),
    ("epochs: 2\n", ["arch=transformer"], "unknown arch"),
    ("epochs: 2\n", ["model.stepz=1"], "stepz"),
    ("epochs: 2\nmodel: 3\n", [], "'model' is a mapping"),
    ("epochs: 0\n", [], "epochs 0"),
])
def test_bad_training_configs_are_one_line(tmp_path, capsys, text, sets, match):
    pytest.importorskip("torch_geometric")
    cfg = tmp_path / "c.yaml"
    cfg.write_text(text)
    argv = ["train", cfg] + [a for s in sets for a in ("--set", s)]
    refused(capsys, *argv, match=match)


def test_a_missing_config_and_a_corrupt_resume_checkpoint(tmp_path, tiny_npz, capsys):
    pytest.importorskip("torch_geometric")
    refused(capsys, "train", tmp_path / "nope.yaml", match="cannot be read")
    out = tmp_path / "run"
    out.mkdir()
    (out / "last.pt").write_bytes(b"not a checkpoint")
    cfg = tmp_path / "c.yaml"
    cfg.write_text(f"data: {tiny_npz}\ntrain_runs: '001'\ndev_runs: ''\nepochs: 1\n"
                   f"out: {out}\ntensorboard: false\nprogress: false\n")
    refused(capsys, "train", cfg, match="last.pt")


def test_the_config_data_path_is_relative_to_the_config_file(tmp_path, monkeypatch):
    pytest.importorskip("yaml")
    pytest.importorskip("torch_geometric")
    from coid.train.cli import load_config

    (tmp_path / "configs").mkdir()
    cfg = tmp_path / "configs" / "c.yaml"
    cfg.write_text("data: ../data/pairs.npz\n")
    monkeypatch.chdir(ROOT)
    assert Path(load_config(str(cfg))["data"]) == tmp_path / "data" / "pairs.npz"
    # --set data=... is the caller's path, relative to where it runs
    assert load_config(str(cfg), ["data=x.npz"])["data"] == "x.npz"
    shipped = load_config(str(ROOT / "src/coid/configs/dmgm.yaml"))["data"]
    assert Path(shipped).resolve() == (ROOT.parent / "shared/data/cad/cad-val.npz").resolve()


# -- fit-coid --------------------------------------------------------------------------------
def test_fit_coid_refuses_what_it_cannot_fit(one_run, tiny_npz, tmp_path, capsys):
    pytest.importorskip("torch")
    refused(capsys, "fit-coid", one_run, "--out", tmp_path / "w.npz", match="at least 2 runs")
    refused(capsys, "fit-coid", tiny_npz, "--out", tmp_path / "w.npz", "--drop-feature",
            "s_ap", match="--drop-feature s_ap")
    assert not list(tmp_path.iterdir())


def test_an_interrupted_fit_leaves_no_weights_file(tiny_npz, tmp_path, monkeypatch, capsys):
    pytest.importorskip("torch")
    from coid.train import coid_fit

    def killed(*a, **k):
        raise KeyboardInterrupt  # as a kill in the last stage would stop it

    monkeypatch.setattr(coid_fit, "fit_threshold", killed)
    out = tmp_path / "w.npz"
    assert main(["fit-coid", str(tiny_npz), "--out", str(out)]) == 130
    assert not out.exists()  # nothing half-fitted for --checkpoint to take as whole


def test_fit_coid_writes_any_name_into_a_new_folder(tiny_npz, tmp_path, capsys):
    pytest.importorskip("torch")
    out = tmp_path / "new" / "folder" / "weights"  # no .npz, folder missing
    assert main(["fit-coid", str(tiny_npz), "--out", str(out)]) == 0
    assert out.is_file() and not list(out.parent.glob("*.partial"))
    assert "meta" in np.load(out).files  # the completeness marker
    capsys.readouterr()
    assert main(["evaluate", str(tiny_npz), "--method", "coid", "--checkpoint", str(out),
                 "--json"]) == 0
    assert strict_json(capsys.readouterr().out)["method"] == "coid"


# -- simulate --------------------------------------------------------------------------------
SIM = ["simulate", "--scenarios", "tee", "--width", "320", "--height", "180",
       "--no-progress"]


def test_simulate_into_a_folder_of_other_settings(tmp_path, capsys):
    pytest.importorskip("libsumo")
    (tmp_path / "config.json").write_text(json.dumps({"pairs": 3}))
    refused(capsys, *SIM, "--pairs", 2, "--out", tmp_path, match="other settings")


@pytest.fixture(scope="module")
def small_sim(tmp_path_factory):
    pytest.importorskip("libsumo")
    pytest.importorskip("open3d")
    out = tmp_path_factory.mktemp("sim")
    return out


def test_a_small_simulation_says_what_it_wrote(small_sim, capsys):
    capsys.readouterr()
    assert main([*SIM, "--pairs", "4", "--pairs-per-run", "2", "--out", str(small_sim)]) == 0
    cap = capsys.readouterr()
    res = strict_json(cap.out)
    assert res["splits"] == {"train": 4, "val": 0, "test": 0}
    assert "no val/ or test/" in cap.err and "at least 3 runs" in cap.err


def test_view_after_simulate_without_frames(small_sim, tmp_path, capsys):
    pytest.importorskip("matplotlib")
    if not (small_sim / "manifest.json").exists():
        pytest.skip("needs test_a_small_simulation_says_what_it_wrote's data")
    from coid.data.npz import load

    pair_id = int(load(small_sim).array("pair_id")[0])
    out = tmp_path / "v.png"
    capsys.readouterr()
    assert main(["view", str(small_sim), "--pair", str(pair_id), "--out", str(out),
                 "--method", "gnss"]) == 0
    err = capsys.readouterr().err
    assert out.stat().st_size > 10_000
    assert "stores no rendered frames" in err and "bird's-eye" in err


def _children(pid: int) -> list[int]:
    kids = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                kids.append(int(d.name))
    return kids


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.skipif(not Path("/proc").exists(), reason="reads the process table in /proc")
def test_simulate_workers_exit_when_the_parent_is_killed(tmp_path):
    pytest.importorskip("libsumo")
    pytest.importorskip("open3d")
    import coid

    env = {**os.environ, "PYTHONPATH": str(Path(coid.__file__).parents[1])}  # this coid
    proc = subprocess.Popen([sys.executable, "-m", "coid.cli", *SIM, "--pairs", "40",
                             "--pairs-per-run", "2", "--workers", "2", "--out", str(tmp_path)],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.time() + 60
        while time.time() < deadline and not list((tmp_path / "train").glob("*.npz")):
            time.sleep(0.2)  # the workers are running once a shard is written
        kids = _children(proc.pid)
        assert len(kids) >= 2, "no worker processes seen"
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    deadline = time.time() + 20
    while time.time() < deadline and any(_alive(k) for k in kids):
        time.sleep(0.2)
    left = [k for k in kids if _alive(k)]
    for k in left:  # leave no orphan behind, even when the test fails
        os.kill(k, signal.SIGKILL)
    assert not left, "workers outlived their parent"
    written = len(list(tmp_path.glob("*/*.npz")))
    time.sleep(2)
    assert len(list(tmp_path.glob("*/*.npz"))) == written  # no shard written after


# -- report ----------------------------------------------------------------------------------
def test_a_report_on_one_run_prints_no_interval_of_zero_width(one_run, tmp_path):
    pytest.importorskip("matplotlib")
    out = tmp_path / "r"
    assert main(["report", str(one_run), "--method", "gnss", "--out", str(out),
                 "--no-progress", "--qualitative", "1"]) == 0
    md = (out / "report.md").read_text()
    table = next(ln for ln in md.splitlines() if ln.startswith("| `gnss`"))
    assert "n/a (1 run)" in table
    numbers = strict_json((out / "report.json").read_text())
    s = numbers["methods"]["gnss"]["summary"]
    assert s["ci95"] is None and s["ci95_note"] == "n/a (1 run)"


def test_import_dmgm_refuses_nan_actor_ids(tmp_path, capsys):
    torch = pytest.importorskip("torch")
    data = pytest.importorskip("torch_geometric.data")
    for side in ("proc_s", "proc_t"):
        d = tmp_path / "release" / side / "7"
        d.mkdir(parents=True)
        g = data.Data(x=torch.rand(3, 900), y=torch.tensor([1.0, 2.0, float("nan")]),
                      pos=torch.rand(3, 3), pos_world=torch.rand(3, 3), norm=torch.rand(3, 2),
                      label=torch.tensor([2, 2, 2]))
        torch.save((g, None), d / "data.pt")
    refused(capsys, "import-dmgm", tmp_path / "release", tmp_path / "out.npz",
            match="actor ids (y) hold NaN")
    assert not (tmp_path / "out.npz").exists()
