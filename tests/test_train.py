"""DMGM training: overfitting a tiny set, resuming after a kill, export and the matcher."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("torch_geometric")

from tiny_pairs import TINY_MODEL, tiny_pair  # noqa: E402

from coid.data.cpu import cpu_flags  # noqa: E402
from coid.eval.protocol import evaluate  # noqa: E402
from coid.matchers.dmgm import DmgmMatcher, DmgmNoGnssMatcher  # noqa: E402
from coid.models.checkpoint import load_checkpoint  # noqa: E402
from coid.train.cli import load_config  # noqa: E402
from coid.train.export import export  # noqa: E402
from coid.train.loop import train  # noqa: E402


def config(data, out, **over):
    cfg = {"data": str(data), "train_runs": "001", "dev_runs": "002", "epochs": 3,
           "batch_size": 2, "lr": 1e-2, "out": str(out), "threads": 1, "progress": False,
           "tensorboard": False, "model": dict(TINY_MODEL)}
    cfg.update(over)
    return cfg


def test_overfits_a_tiny_training_set(tiny_npz, tmp_path):
    out = tmp_path / "fit"
    train(config(tiny_npz, out, epochs=300, dev_runs="", batch_size=4, lr=1e-3))
    export(out / "last.pt", tmp_path / "fit.pt", show=False)
    m = DmgmMatcher(checkpoint=tmp_path / "fit.pt")
    from coid.data.npz import load

    summary = evaluate(m, load(tiny_npz).select("001"), threshold=m.threshold, n_boot=0,
                       show=False).summary
    assert summary["f1"] == 1.0, summary


def test_killed_then_resumed_equals_uninterrupted(tiny_npz, tmp_path):
    over = {"model": {**TINY_MODEL, "dropout": 0.5, "phi_dropout": 0.2}}
    full = train(config(tiny_npz, tmp_path / "full", **over))
    train(config(tiny_npz, tmp_path / "cut", **over), stop_after=1)  # the "kill"
    resumed = train(config(tiny_npz, tmp_path / "cut", **over))
    a = load_checkpoint(full["checkpoint"])["state_dict"]
    b = load_checkpoint(resumed["checkpoint"])["state_dict"]
    for k in a:
        assert torch.equal(a[k], b[k]), k
    strip = lambda h: [{k: v for k, v in r.items() if k != "seconds"} for r in h]  # noqa: E731
    assert strip(full["history"]) == strip(resumed["history"])


def test_killed_mid_epoch_then_resumed_equals_uninterrupted(tiny_npz, tmp_path):
    over = {"model": {**TINY_MODEL, "dropout": 0.5, "phi_dropout": 0.2}, "batch_size": 1,
            "epochs": 2, "checkpoint_minutes": 1e-9}  # a checkpoint after every batch
    full = train(config(tiny_npz, tmp_path / "full", **over))
    train(config(tiny_npz, tmp_path / "cut", **over), stop_after_batches=2)  # mid epoch 1
    assert load_checkpoint(tmp_path / "cut" / "last.pt")["batch"] == 2
    resumed = train(config(tiny_npz, tmp_path / "cut", **over))
    a = load_checkpoint(full["checkpoint"])["state_dict"]
    b = load_checkpoint(resumed["checkpoint"])["state_dict"]
    for k in a:
        assert torch.equal(a[k], b[k]), k
    assert [r["loss"] for r in full["history"]] == [r["loss"] for r in resumed["history"]]


def test_export_and_matchers(tiny_npz, tmp_path):
    train(config(tiny_npz, tmp_path / "g", epochs=1))
    ck = export(tmp_path / "g" / "last.pt", tmp_path / "g.pt", show=False)
    stored = load_checkpoint(tmp_path / "g.pt")
    assert stored["model"]["theta"] == ck["theta"]
    assert all(v.dtype == torch.float16 for v in stored["state_dict"].values()
               if v.is_floating_point())
    m = DmgmMatcher(checkpoint=tmp_path / "g.pt")
    assert m.threshold == ck["theta"] and m.needs_world
    pair = tiny_pair(3)
    res = m.match(pair)
    assert res.scores.shape == (len(pair.a), len(pair.b))
    assert np.all((res.confidence >= 0) & (res.confidence <= 1))
    # a nognss checkpoint needs no world positions
    cfg = config(tiny_npz, tmp_path / "n", epochs=1, model={**TINY_MODEL, "gnss": False})
    train(cfg)
    export(tmp_path / "n" / "last.pt", tmp_path / "n.pt", show=False)
    assert not DmgmNoGnssMatcher(checkpoint=tmp_path / "n.pt").needs_world


def test_checkpoint_config_records_out_without_this_machines_path(tiny_npz, tmp_path,
                                                                   monkeypatch, capsys):
    """``coid train``'s checkpoint records ``out`` relative to the working directory where it
    lies below it, else by its last part only: never an absolute path."""
    import yaml

    from coid.cli import main

    monkeypatch.chdir(tmp_path)
    for out, stored in ((tmp_path / "runs" / "t", "runs/t"),
                        (tmp_path.parent / "elsewhere", "elsewhere")):
        path = tmp_path / "t.yaml"
        path.write_text(yaml.safe_dump(config(tiny_npz, out, epochs=1, dev_runs="")))
        assert main(["train", str(path), "--export", str(tmp_path / "t.pt")]) == 0
        for ck in (out / "last.pt", tmp_path / "t.pt"):
            assert load_checkpoint(ck)["train"]["out"] == stored, ck


def test_set_overrides(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("epochs: 5\nmodel:\n  steps: 3\n")
    cfg = load_config(str(path), ["model.steps=0", "train_runs=069-071", "lr=1e-4"])
    assert cfg["epochs"] == 5 and cfg["model"]["steps"] == 0 and cfg["lr"] == 1e-4
    assert cfg["train_runs"] == "069-071"
    with pytest.raises(ValueError, match="unknown"):
        load_config(None, ["epochz=3"])


def test_train_and_bench_commands(tiny_npz, tmp_path, capsys, monkeypatch):
    import importlib.util
    import json

    import yaml

    from coid.cli import main

    monkeypatch.setenv("COID_CACHE_DIR", str(tmp_path / "cache"))  # bench's ONNX export

    cfg = config(tiny_npz, tmp_path / "cli", epochs=1)
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(cfg))
    assert main(["train", str(path), "--set", "epochs=2",
                 "--export", str(tmp_path / "cli.pt")]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert json.loads(lines[0])["last"]["epoch"] == 2
    assert main(["bench", "--method", "dmgm", "--checkpoint", str(tmp_path / "cli.pt"),
                 "--batch", "8", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert {"single_ms_median", "single_ms_p95", "batched_pairs_per_s", "floor_pairs_per_s",
            "ratio_to_floor", "gnss_pairs_per_s", "torch_threads", "cpu_flags"} <= set(out)
    assert out["gnss_pairs_per_s"] > 0 and out["torch_threads"] >= 1
    assert 0 < out["single_ms_median"] <= out["single_ms_p95"]
    assert out["floor_pairs_per_s"] > 0
    assert out["ratio_to_floor"] == pytest.approx(out["batched_pairs_per_s"]
                                                  / out["floor_pairs_per_s"])
    assert {"onnx_single_pair_ms", "onnx_batched_pairs_per_s", "bf16_single_pair_ms",
            "bf16_batched_pairs_per_s"} <= set(out)
    if "amx_bf16" in cpu_flags():  # bf16 weight products timed beside fp32 where AMX runs them
        assert out["bf16_single_pair_ms"] > 0 and out["bf16_single_cpu_ms_median"] > 0
        assert out["bf16_batched_pairs_per_s"] > 0
    if importlib.util.find_spec("onnxruntime"):  # the deploy extra: ONNX timed beside torch
        assert out["onnx_single_pair_ms"] > 0 and out["onnx_batched_pairs_per_s"] > 0
        assert out["onnx_single_cpu_ms_median"] > 0
        if importlib.util.find_spec("onnxruntime.quantization"):  # int8 beside fp32
            assert out["onnx_int8_single_pair_ms"] > 0
            assert out["onnx_int8_batched_pairs_per_s"] > 0


def test_shipped_checkpoints_load_and_record_their_config():
    from coid.matchers.registry import shipped_weights as packaged

    for cls, world in ((DmgmMatcher, True), (DmgmNoGnssMatcher, False)):
        if not packaged(cls.name).exists():
            pytest.skip(f"no shipped checkpoint at {packaged(cls.name)}")
        stored = load_checkpoint(packaged(cls.name))
        for key in ("plane", "edge_attr", "theta", "steps", "gnss"):
            assert key in stored["model"]
        m = cls()
        assert m.needs_world is world and m.threshold == stored["model"]["theta"]
        pair = tiny_pair(4)
        assert m.match(pair).scores.shape == (len(pair.a), len(pair.b))


def test_bench_train_and_bf16_autocast(tiny_npz, tmp_path, capsys):
    import json

    from coid.cli import main
    from coid.train.loop import use_bf16

    assert use_bf16("bf16") and not use_bf16("off")
    with pytest.raises(ValueError, match="autocast"):
        use_bf16("fp16")
    # a bf16 epoch trains (the loss is finite) and its checkpoint serves the matcher
    res = train(config(tiny_npz, tmp_path / "bf", epochs=1, autocast="bf16"))
    assert np.isfinite(res["history"][-1]["loss"])
    export(tmp_path / "bf" / "last.pt", tmp_path / "bf.pt", show=False)
    assert main(["bench", "--method", "dmgm", "--checkpoint", str(tmp_path / "bf.pt"),
                 "--train", "--batch", "4", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["train_pairs_per_s"] > 0 and out["train_batch"] == 4
    assert (out["train_pairs_per_s_bf16"] is None) == ("amx_bf16" not in out["cpu_flags"])


def test_every_shipped_config_names_the_data_beside_the_checkout():
    from pathlib import Path

    configs = sorted((Path(__file__).parents[1] / "src" / "coid" / "configs").glob("*.yaml"))
    assert configs
    shared = Path(__file__).parents[1].parent / "shared" / "data" / "cad" / "cad-val.npz"
    for path in configs:
        data = Path(load_config(str(path))["data"]).resolve()
        assert data == shared.resolve(), (path.name, data)
