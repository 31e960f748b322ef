"""ONNX export (``coid export-onnx``) and ``runtime=onnx``: the exported DMGM gives torch's Y
within 1e-4 on pairs of 3, 9 and 20 objects; coid's scorer MLP its probabilities; the baselines
are refused in one line."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("onnxruntime")
pytest.importorskip("onnxscript")

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
from tiny_pairs import TINY_MODEL  # noqa: E402

from coid.cli import main  # noqa: E402
from coid.data.types import DataError  # noqa: E402
from coid.matchers.registry import get_matcher, shipped_weights  # noqa: E402
from coid.models.checkpoint import FORMAT, save_atomic  # noqa: E402
from coid.models.dmgm import DMGM, DmgmConfig  # noqa: E402

_spec = importlib.util.spec_from_file_location("write_reference_outputs",
                                               ROOT / "scripts" / "write_reference_outputs.py")
ref = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(ref)
PAIRS = ref.reference_pairs()  # 3, 9 and 20 objects on side a


def tiny_checkpoint(path: Path, **over) -> Path:
    torch.manual_seed(0)
    model = DMGM(DmgmConfig(**{**TINY_MODEL, "steps": 3, **over}))
    save_atomic({"format": FORMAT, "arch": "dmgm", "model": model.cfg.to_dict(),
                 "state_dict": model.state_dict()}, path)
    return path


def assert_same(got, want):
    assert len(got) == len(want)
    for g, w in zip(got, want):
        assert g.shape == w.shape
        np.testing.assert_allclose(g, w, rtol=0, atol=1e-4)


@pytest.mark.slow
def test_shipped_dmgm_onnx_matches_torch(tmp_path):
    if not shipped_weights("dmgm").exists():
        pytest.skip("the dmgm weights are not installed")
    out = tmp_path / "dmgm.onnx"
    assert main(["export-onnx", "dmgm", str(out)]) == 0
    want = ref.network_outputs("dmgm", PAIRS)
    assert_same(ref.network_outputs("dmgm", PAIRS, checkpoint=str(out)), want)
    # the decision is the torch matcher's, on the same Y: the same matches
    torch_m, onnx_m = get_matcher("dmgm"), get_matcher("dmgm", checkpoint=str(out))
    assert onnx_m.threshold == pytest.approx(torch_m.threshold)
    for p in PAIRS[::10]:
        a = torch_m.decide(torch_m.prepare(p), torch_m.threshold).pairs
        b = onnx_m.decide(onnx_m.prepare(p), onnx_m.threshold).pairs
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("over", [{"gnss": False}, {"gnss": True, "final_linear": True,
                                                    "psi2_heads": 2}])
def test_runtime_onnx_exports_to_the_cache_once(tmp_path, monkeypatch, over):
    monkeypatch.setenv("COID_CACHE_DIR", str(tmp_path / "cache"))
    ck = tiny_checkpoint(tmp_path / "tiny.pt", **over)
    name = "dmgm" if over["gnss"] else "dmgm-nognss"
    pairs = PAIRS[::3]  # 3, 9 and 20 objects
    want = ref.network_outputs(name, pairs, checkpoint=str(ck))
    assert_same(ref.network_outputs(name, pairs, checkpoint=str(ck), runtime="onnx"), want)
    cached = list((tmp_path / "cache" / "onnx").glob("*.onnx"))
    assert len(cached) == 1
    stamp = cached[0].stat().st_mtime_ns
    ref.network_outputs(name, PAIRS[:2], checkpoint=str(ck), runtime="onnx")
    assert cached[0].stat().st_mtime_ns == stamp  # reused, not exported again


def test_runtime_onnx_answers_a_pair_with_an_empty_side(tmp_path, monkeypatch):
    """A side with no detections: an empty Y and no matches, as the torch path gives (the
    graph's reshapes need a row, which torch's padding supplies)."""
    import dataclasses

    from tiny_pairs import tiny_pair

    monkeypatch.setenv("COID_CACHE_DIR", str(tmp_path / "cache"))
    ck = str(tiny_checkpoint(tmp_path / "tiny.pt", gnss=False))
    pair = tiny_pair(0)
    none = dataclasses.replace(pair.a, features=pair.a.features[:0], pos=pair.a.pos[:0],
                               pos_world=pair.a.pos_world[:0], label=pair.a.label[:0],
                               object_id=pair.a.object_id[:0])
    for a, b in ((none, pair.b), (pair.a, none)):
        empty = dataclasses.replace(pair, a=a, b=b)
        for runtime in ("torch", "onnx"):
            m = get_matcher("dmgm-nognss", checkpoint=ck, runtime=runtime)
            prepared = m.prepare(empty)
            assert prepared.Y.size == 0
            assert len(m.decide(prepared, m.threshold).pairs) == 0


def test_onnx_refuses_more_objects_than_its_table(tmp_path):
    from coid.matchers.network import load_network
    from coid.matchers.onnx_export import export_dmgm

    model, _ = load_network(tiny_checkpoint(tmp_path / "tiny.pt", gnss=False))
    out = export_dmgm(model, tmp_path / "small.onnx", "dmgm-nognss", 0.1, n_max=8)
    m = get_matcher("dmgm-nognss", checkpoint=str(out))
    m.prepare(PAIRS[0])  # 3 objects: fine
    with pytest.raises(DataError, match="at most 8 objects"):
        m.prepare(PAIRS[-1])  # 20


def test_exported_graph_reads_few_sizes(tmp_path):
    """The exported pair reads its sizes a handful of times, not once per layer and step: each
    traced size is a Shape and a Gather that ONNX Runtime runs on every call (before, 3
    consensus steps of the tiny network exported 77 Shape nodes, now 8)."""
    import onnx

    from coid.matchers.network import load_network
    from coid.matchers.onnx_export import export_dmgm

    model, _ = load_network(tiny_checkpoint(tmp_path / "tiny.pt"))
    out = export_dmgm(model, tmp_path / "tiny.onnx", "dmgm", 0.1)
    ops = [n.op_type for n in onnx.load(str(out)).graph.node]
    assert ops.count("Shape") <= 12


def test_scorer_mlp_onnx_matches_numpy(tmp_path):
    import onnxruntime as ort

    from coid.matchers.scorer import PairScorer

    for name, variant in (("coid", "gnss"), ("coid-nognss", "nognss")):
        out = tmp_path / f"{name}.onnx"
        assert main(["export-onnx", name, str(out)]) == 0
        scorer = PairScorer(variant, shipped_weights(name))
        feats = np.random.default_rng(0).normal(size=(50, len(scorer.features)))
        feats = feats.astype(np.float32)
        got = ort.InferenceSession(str(out)).run(None, {"feats": feats})[0]
        np.testing.assert_allclose(got, scorer.probability(feats), atol=1e-5)


@pytest.mark.parametrize("name", ["gcn-gm", "dgmc", "bdgm", "gnss"])
def test_export_refused_in_one_line(tmp_path, capsys, name):
    if name != "gnss" and not shipped_weights(name).exists():
        pytest.skip(f"the {name} weights are not installed")
    assert main(["export-onnx", name, str(tmp_path / "x.onnx")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert ("spline convolution" in err) if name != "gnss" else ("learning-free" in err)
    assert not (tmp_path / "x.onnx").exists()


def test_onnx_session_is_opened_once_and_shared_by_copies(tmp_path, monkeypatch):
    """One session a graph file and thread count: repeated calls and ``with_options`` copies
    (``coid.api.match`` makes one a call) reuse it rather than reopen the file."""
    import onnxruntime as ort

    from coid.matchers import onnx_runtime

    monkeypatch.setenv("COID_CACHE_DIR", str(tmp_path / "cache"))
    opened = []

    class Counting(ort.InferenceSession):
        def __init__(self, *args, **kwargs):
            opened.append(args[0])
            super().__init__(*args, **kwargs)

    monkeypatch.setattr(ort, "InferenceSession", Counting)
    ck = tiny_checkpoint(tmp_path / "tiny.pt", gnss=False)
    m = get_matcher("dmgm-nognss", checkpoint=str(ck), runtime="onnx", threads=1)
    first = [m.prepare(p).Y for p in PAIRS[:3]]
    copy = m.with_options(decision="paper")
    again = [copy.prepare(p).Y for p in PAIRS[:3]]
    assert len(opened) == 1
    assert onnx_runtime.session(copy) is onnx_runtime.session(m)
    assert_same(again, first)
    m.with_options(threads=2).prepare(PAIRS[0])  # another thread count is another session
    assert len(opened) == 2


def test_onnx_int8_is_opt_in_and_close_to_fp32(tmp_path, monkeypatch):
    """``precision=int8`` under ``runtime=onnx`` runs a quantized copy of the export, cached;
    Y moves a little, the default stays fp32."""
    from coid.matchers.onnx_runtime import quantization_available

    if not quantization_available():
        pytest.skip("this onnxruntime has no quantization")
    monkeypatch.setenv("COID_CACHE_DIR", str(tmp_path / "cache"))
    ck = tiny_checkpoint(tmp_path / "tiny.pt", gnss=False)
    fp32 = get_matcher("dmgm-nognss", checkpoint=str(ck), runtime="onnx")
    assert fp32.options["precision"] == "fp32"
    int8 = fp32.with_options(precision="int8")
    pairs = PAIRS[::3]
    want = ref.network_outputs("dmgm-nognss", pairs, checkpoint=str(ck))
    assert_same([fp32.prepare(p).Y for p in pairs], want)
    got = [int8.prepare(p).Y for p in pairs]
    gaps = [np.abs(g - w).max() for g, w in zip(got, want)]
    assert 0 < max(gaps) < 0.05
    names = sorted(f.name for f in (tmp_path / "cache" / "onnx").glob("*.onnx"))
    assert len(names) == 2 and sum(n.endswith("-int8.onnx") for n in names) == 1


def test_onnx_int8_refused_in_one_line_without_quantization(tmp_path, monkeypatch):
    from coid.matchers import onnx_runtime
    from coid.matchers.base import OptionError

    monkeypatch.setattr(onnx_runtime, "quantization_available", lambda: False)
    m = get_matcher("dmgm-nognss", checkpoint=str(tiny_checkpoint(tmp_path / "t.pt", gnss=False)))
    with pytest.raises(OptionError) as e:
        m.with_options(runtime="onnx", precision="int8")
    assert "onnxruntime.quantization" in str(e.value) and "\n" not in str(e.value)
    assert m.with_options(runtime="onnx").options["precision"] == "fp32"  # fp32 still runs
